"""Telemetry of a run, all of it at the edge: run directory, per-cycle CSV, CAN log,
summary, plots and the live status line."""
