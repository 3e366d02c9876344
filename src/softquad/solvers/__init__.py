"""softquad.solvers."""
