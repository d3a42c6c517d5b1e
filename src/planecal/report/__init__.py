"""Reports: text summaries (and, later, HTML reports) of calibration results."""
