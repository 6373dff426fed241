"""FMI layer: variable declarations and FMU models (bundled into the FMUs), build and
modelDescription completion (build time only)."""
