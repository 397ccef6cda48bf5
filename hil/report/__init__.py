"""What a run or trial shows afterwards: quality indices, trial reports, plots."""
