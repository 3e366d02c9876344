"""softquad.model."""
