"""Diagnostics: read the particle state, never change it."""
