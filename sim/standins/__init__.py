"""Protocol-speaking stand-ins for the boat's devices that need nothing of the gateway: the MAVLink
vehicle."""
