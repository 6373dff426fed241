"""Control laws, one module per system: :mod:`.unicycle` (12)/(13) and :mod:`.brockett` (17)."""
