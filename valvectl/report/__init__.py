"""Reproduction report (REPRODUCTION.md) from the build artifacts."""
