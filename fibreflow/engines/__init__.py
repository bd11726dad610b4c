"""Engines take a validated Scene and a run directory and leave a run directory behind."""
