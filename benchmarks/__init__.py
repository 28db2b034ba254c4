"""Benchmarks of sb3_pcdqn, run with ``python -m benchmarks NAME [options]`` (see ``benchmarks/README.md``)."""
