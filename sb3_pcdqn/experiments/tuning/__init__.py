"""Tuning: tune files, the Optuna study over processes or a shared storage, and its outputs."""
