"""stewart-study: tolerance and design studies of the simulated rig at scale (docs/study.md)."""
