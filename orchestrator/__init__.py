"""FMPy-based co-simulation master, scenarios, recorder, metrics, plots and the CLI."""
