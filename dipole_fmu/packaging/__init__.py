"""Build time: code generation, the pythonfmu and native builds, modelDescription writing."""
