"""Task files, reproduction scripts and benchmarks (run as `python -m experiments.<name>`)."""
