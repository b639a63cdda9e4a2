"""Analyses: linearization (and, later, regions of attraction and switching speeds)."""
