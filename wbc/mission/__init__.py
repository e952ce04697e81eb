"""wbc.mission."""
