"""Experiments: grid files, the runner, reports and evaluation of saved models (README, Command line)."""
