"""Replaying a log: through the gateway step (gateway), through a simulated plant (sim), or onto
the wire at recorded timing (wire)."""
