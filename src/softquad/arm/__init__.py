"""softquad.arm."""
