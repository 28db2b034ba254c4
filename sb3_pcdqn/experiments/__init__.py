"""Experiments: grid files, the runner, reports and evaluation of saved models (SPEC section 6)."""
