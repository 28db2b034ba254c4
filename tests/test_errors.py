"""The package's errors: one base class, and the command line's exit status for each kind (README, Command line)."""

from __future__ import annotations

import inspect

import pytest

from sb3_pcdqn import cli, errors
from sb3_pcdqn.errors import (
    ConfigError,
    DivergenceError,
    GridBusyError,
    PCDQNError,
    SettingError,
    StorageError,
    SurplusTrial,
    TuneError,
)


def test_every_error_of_the_package_has_the_one_base():
    classes = [c for _, c in inspect.getmembers(errors, inspect.isclass) if issubclass(c, BaseException)]
    assert set(classes) == {PCDQNError, ConfigError, SettingError, DivergenceError, GridBusyError, StorageError,
                            SurplusTrial, TuneError}
    assert all(issubclass(c, PCDQNError) for c in classes)
    # bad input stays a ValueError, as callers of 0.1 caught it
    assert issubclass(ConfigError, ValueError) and issubclass(DivergenceError, ValueError)


def test_the_error_classes_live_only_in_errors():
    """No other module of the package defines an exception class of its own."""
    import ast
    from pathlib import Path

    package = Path(cli.__file__).parent
    for path in package.rglob("*.py"):
        if path.name == "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                bases = {ast.unparse(b) for b in node.bases}
                assert not bases & {"Exception", "ValueError", "RuntimeError", "OSError"}, (path, node.name)


def test_config_error_names_file_line_and_key():
    err = ConfigError("must be an integer\nin 1..5", "grid.yaml", "algo.batch_size", 7)
    assert str(err) == "grid.yaml:7: algo.batch_size: must be an integer in 1..5"
    assert (err.source, err.key, err.line) == ("grid.yaml", "algo.batch_size", 7)
    assert err.reason == "must be an integer in 1..5"
    assert str(ConfigError("no such file", "a.yaml")) == "a.yaml: no such file"


def test_a_tune_error_carries_its_workers_status():
    assert TuneError("worker: bad").exit_status == 1
    assert TuneError("worker: diverged", DivergenceError.exit_status).exit_status == 3


CASES = [
    (ConfigError("bad value", "grid.yaml", "algo.gamma", 3), 2),
    (DivergenceError("non-finite loss at gradient step 4"), 3),
    (GridBusyError("another sb3-pcdqn process (grid or tune) is working on out"), 4),
    (StorageError("cannot open storage 'sqlite:///x.db': database or disk is full"), 1),
    (TuneError("a worker's usage error", 2), 2),
    (ValueError("a bad zip"), 2),
    (FileNotFoundError(2, "No such file or directory", "missing.yaml"), 2),
    (OSError(28, "No space left on device", "out/trials.csv"), 1),
    (MemoryError(), 1),
]


@pytest.mark.parametrize(("error", "status"), CASES, ids=[type(e).__name__ for e, _ in CASES])
def test_the_cli_maps_each_kind_to_its_status_with_one_line(monkeypatch, capsys, error, status):
    def fail(args):
        raise error

    monkeypatch.setattr(cli, "_train", fail)
    assert cli.main(["train", "smoke"]) == status
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sb3-pcdqn train: error: "), captured.err
    if isinstance(error, OSError):
        assert error.filename in lines[0] and error.strerror in lines[0]


def test_an_interrupt_exits_130(monkeypatch, capsys):
    def interrupt(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_train", interrupt)
    assert cli.main(["train", "smoke"]) == 130
    assert capsys.readouterr().err == "sb3-pcdqn train: interrupted\n"
