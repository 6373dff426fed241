"""The FMI-facing models (variables, modes, refusals, state) behind both backends, and the
pythonfmu base slave; bundled into the pythonfmu FMUs (standard library and core only)."""
