"""wbc.constraints."""
