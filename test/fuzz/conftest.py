"""Loads the fuzz suite's hypothesis profile (fuzzing.py) before any of its test modules is collected."""
import fuzzing

PROFILE = fuzzing.PROFILE  # registered and loaded on import
