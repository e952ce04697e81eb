"""wbc.visualization."""
