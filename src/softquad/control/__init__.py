"""softquad.control."""
