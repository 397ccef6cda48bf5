"""The gateway step and what it is made of: estimator, guidance, controllers, trials, records.
No I/O, no threads, no clocks: lockstep, the real-time loop and replay call it the same way."""
