"""Solvers: one module per method of the papers, plus the shared bundle adjustment."""
