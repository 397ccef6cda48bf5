"""The floor every layer stands on: the frame convention (frames) and the protocol-free samples
(samples) that drivers produce, the simulator emulates and the core consumes. Imports nothing of
the project."""
