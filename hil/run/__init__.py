"""The ways to run the step: lockstep with the simulated plant, the real-time loop on the boat, the
stand-in devices behind real endpoints, and the intake where arrived sentences become samples."""
