"""Controller node running bbh_core controllers on hardware state."""
