"""softquad.fem."""
