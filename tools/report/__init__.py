"""Metrics, plots and figures of a flown record."""
