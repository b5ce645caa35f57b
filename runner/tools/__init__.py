"""Maintenance tools (not commands): regenerate committed data files."""
