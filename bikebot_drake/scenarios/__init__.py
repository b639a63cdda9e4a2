"""Runnable studies built on the plant (later: the paper's scenarios)."""
