"""The log: its contract (topics and schemas), the MCAP writer and its child process, run metadata,
and reading a log back (info, completeness)."""
