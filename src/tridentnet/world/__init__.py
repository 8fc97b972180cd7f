"""Worlds: the world folder format, drive dynamics, the synthetic campus and the real-data importers."""
