"""Reproducible measurements (speed, and long safety runs), not tests."""
