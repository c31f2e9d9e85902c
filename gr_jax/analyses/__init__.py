"""Analyses: each reads parameters and returns arrays (linear stability, Floquet, harmonic balance, time integration)."""
