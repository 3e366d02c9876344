"""softquad.viz."""
