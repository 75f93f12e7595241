"""Rider identification from lateral-perturbation runs (Schwab et al. 2013, "System identification")."""
