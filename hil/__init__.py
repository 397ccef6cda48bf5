"""Blue Lady HIL gateway: estimation, guidance and track control with no I/O inside."""
__version__ = "0.1.0"
