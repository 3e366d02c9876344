"""softquad.experiments."""
