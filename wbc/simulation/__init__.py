"""wbc.simulation."""
