"""`hev bench NAME`: benchmarks that print the machine, the command, their figures and a ratio
against a baseline measured in the same run."""
