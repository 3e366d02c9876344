"""softquad.quad."""
