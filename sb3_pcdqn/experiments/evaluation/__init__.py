"""Evaluating a saved policy zip: reading it safely (nothing unpickled) and playing it greedily."""
