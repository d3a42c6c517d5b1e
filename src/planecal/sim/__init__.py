"""Simulation layer: synthetic scenes, Cramér-Rao bounds, Monte-Carlo runs and paper experiments."""
