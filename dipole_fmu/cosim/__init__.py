"""Co-simulation: systems of FMU instances (:mod:`.system`), fixed-step masters (:mod:`.master`)
and result files (:mod:`.results`)."""
