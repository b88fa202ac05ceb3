"""Independent reference solvers (optional dependencies) used to check swingup's own."""
