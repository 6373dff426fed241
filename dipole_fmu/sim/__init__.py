"""Host side: FMUs loaded once per process, instances through fmpy (one FMI error path),
systems and their order, the fixed-step masters, result files."""
