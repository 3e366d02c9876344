"""softquad.constraints."""
