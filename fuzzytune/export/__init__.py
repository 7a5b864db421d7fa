"""Frozen controller artifacts: writer (freeze) and numpy-only runtime."""
