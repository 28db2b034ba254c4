"""``python -m benchmarks NAME [options]``: run one benchmark; ``python -m benchmarks NAME --help`` lists its options.

A benchmark is a module with:

- a docstring, whose first line is its ``--help`` description;
- ``add_arguments(parser)``, its options;
- ``run(args) -> dict``, which measures, prints its table and returns its JSON keys: this dispatcher
  prints the returned dict (plus ``benchmark`` and ``machine``) as the last line of stdout;
- ``DECLARATION``, a :class:`benchmarks._common.Declaration` of its place in the report of
  ``python -m benchmarks all`` (``benchmarks/report.py``, which runs every registered benchmark in a
  fresh process and writes ``reports/benchmarks.md``): ``order`` (benchmarks run and appear in
  increasing order), ``quick_args`` (its options under ``all --quick``), ``title`` and ``section``
  (the heading of its section and a function ``(result, results) -> lines`` rendering the section's
  Markdown from its JSON; ``results`` holds every finished benchmark's JSON by name), ``targets``
  (:class:`benchmarks._common.Target` rows of the headline table, each a key of its JSON with a bound
  and a note for a miss) and ``headline`` (an optional line under that table).

The module is imported for its declaration alone by ``all``, so heavy imports (torch, SB3, the
package itself) go inside its functions. Register a new benchmark with one line in :data:`BENCHMARKS`.
"""

from __future__ import annotations

import os

# Single-threaded numbers: pin the BLAS / OpenMP pools before numpy (or torch) is first imported.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import sys  # noqa: E402

#: benchmark name -> module implementing it (imported only when that benchmark runs).
BENCHMARKS: dict[str, str] = {
    "env": "benchmarks.env",
    "per": "benchmarks.per",
    "train": "benchmarks.train",
    "memory": "benchmarks.memory",
    "scaling": "benchmarks.scaling",
}
#: every command: the benchmarks, and ``all``, which runs each of them in turn and writes reports/benchmarks.md
COMMANDS: dict[str, str] = {**BENCHMARKS, "all": "benchmarks.report"}


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``argv`` (default ``sys.argv[1:]``) to one benchmark; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    known = ", ".join(COMMANDS)
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: python -m benchmarks NAME [options]  (NAME one of: {known}; NAME --help for options)")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"unknown benchmark {name!r}; known benchmarks: {known}", file=sys.stderr)
        return 2

    from benchmarks._common import emit_json, machine_info

    module = importlib.import_module(COMMANDS[name])
    summary = (module.__doc__ or "").strip().split("\n")[0]
    parser = argparse.ArgumentParser(prog=f"python -m benchmarks {name}", description=summary)
    module.add_arguments(parser)
    result = module.run(parser.parse_args(rest))
    emit_json({"benchmark": name, **result, "machine": machine_info()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
