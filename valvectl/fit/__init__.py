"""Fits: Fréchet waiting times (frechet), contraction coefficient, ..."""
