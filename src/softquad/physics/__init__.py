"""softquad.physics."""
