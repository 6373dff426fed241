"""Built-in scenarios (TOML), installed as ``dipole_fmu.scenarios``."""
