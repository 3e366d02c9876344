"""softquad.materials."""
