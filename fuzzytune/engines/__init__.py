"""Evaluators of a rule base: the fast vectorized engine and the scikit-fuzzy bridge."""
