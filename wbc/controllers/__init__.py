"""wbc.controllers."""
