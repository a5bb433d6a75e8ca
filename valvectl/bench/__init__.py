"""Benchmark measurements (speed against error and against baselines); not tests."""
