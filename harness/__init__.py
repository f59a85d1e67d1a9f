"""The test and benchmark harness: a synchronous in-process CAN bus and rig, fault injectors,
the fault matrix's scenarios, the soak, the fuzzers and helpers to start the command-line
tools as processes. Tests and benchmarks both use it; nothing in the product does."""
