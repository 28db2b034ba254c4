"""Damaged model zips: every truncation or flipped byte either evaluates or is refused with one clear line.

A real model zip (``runner.save_model`` of a small PCDQN) is cut at random lengths and has random bytes
flipped, both in the file as a whole and inside its members (rewritten with a valid CRC, so that the
damage reaches the YAML and torch readers). Each case must either evaluate, with four valid rates,
or raise what ``sb3-pcdqn evaluate`` reports as a one-line error (``ValueError``, of which
``ConfigError`` is one, or ``FileNotFoundError``); any other exception, or a case running past its
time limit, fails. A few cases also go through the command line.
"""

from __future__ import annotations

import io
import math
import pathlib
import subprocess
import zipfile
from datetime import timedelta
from typing import Any

import pytest
import yaml
from cli_helpers import CLI, run_cases, time_limit
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.experiments.evaluation.evaluate import evaluate
from sb3_pcdqn.experiments.folders.run_folder import CONFIG_MEMBER
from sb3_pcdqn.experiments.running.runner import build_model, save_model
from sb3_pcdqn.experiments.schema.config import RunSpec, resolve_run

ENV: dict[str, Any] = {"size": 6, "n_agents": 2, "n_mines": 2, "max_steps": 10}
FUZZ = settings(max_examples=200, derandomize=True, database=None, deadline=timedelta(seconds=5),
                suppress_health_check=[HealthCheck.too_slow])
LIMIT_S = 20  # one case past this is a hang


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A small trained PCDQN saved as the runner saves it: its bytes, its members, a folder to write cases in."""
    spec = RunSpec("pcdqn", dict(ENV), {"net_arch": [16], "learning_starts": 20, "buffer_size": 500, "batch_size": 8},
                   {"trials": 5, "interval": 5, "n_worlds": 1})
    run = resolve_run(spec, name="fuzz", run_id="pcdqn__seed=0", cell={"variant": "pcdqn"}, seed=0)
    pcdqn = build_model(run, make_minefield_vec_env(n_worlds=1, seed=0, **ENV))
    pcdqn.learn(60)
    folder = tmp_path_factory.mktemp("fuzz")
    save_model(pcdqn, run, folder / "model.zip")
    raw = (folder / "model.zip").read_bytes()
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    assert {CONFIG_MEMBER, "policy.pth", "data"} <= set(members)
    assert _outcome(folder / "model.zip", raw) == "evaluated"
    return {"raw": raw, "members": members, "path": folder / "case" / "model.zip"}


def _outcome(path: pathlib.Path, raw: bytes) -> str:
    """Write ``raw`` to ``path`` and evaluate it: "evaluated" (rates checked) or "refused" (message checked)."""
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(raw)
    try:
        with time_limit(LIMIT_S):
            rates = evaluate(path, trials=2, seed=0)["rates"]
    except (ValueError, FileNotFoundError) as error:
        message = str(error)
        assert str(path) in message and "\n" not in message and len(message) < 700, message
        return "refused"
    assert set(rates) == set(OUTCOMES)
    assert all(math.isfinite(v) and 0 <= v <= 1 for v in rates.values()), rates
    assert sum(rates.values()) == pytest.approx(1.0)
    return "evaluated"


def _flip(raw: bytes, flips: list[tuple[int, int]]) -> bytes:
    out = bytearray(raw)
    for at, mask in flips:
        out[at % len(out)] ^= mask
    return bytes(out)


def _rezip(members: dict[str, bytes], name: str, raw: bytes) -> bytes:
    """The zip of ``members`` with ``name`` replaced by ``raw`` (its CRC is right: the damage reaches the reader)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for member, data in members.items():
            archive.writestr(member, raw if member == name else data)
    return buffer.getvalue()


_FLIPS = st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(1, 255)), min_size=1, max_size=4)
_MEMBERS = st.sampled_from(["policy.pth", CONFIG_MEMBER])


@FUZZ
@given(cut=st.floats(0.0, 1.0, exclude_max=True))
def test_truncated_zip(model: dict[str, Any], cut: float) -> None:
    raw = model["raw"]
    assert _outcome(model["path"], raw[: int(cut * len(raw))]) == "refused"


@FUZZ
@given(flips=_FLIPS)
def test_flipped_bytes_in_the_zip(model: dict[str, Any], flips: list[tuple[int, int]]) -> None:
    _outcome(model["path"], _flip(model["raw"], flips))


@FUZZ
@given(name=_MEMBERS, flips=_FLIPS)
def test_flipped_bytes_in_a_member(model: dict[str, Any], name: str, flips: list[tuple[int, int]]) -> None:
    members = model["members"]
    _outcome(model["path"], _rezip(members, name, _flip(members[name], flips)))


@FUZZ
@given(name=_MEMBERS, cut=st.floats(0.0, 1.0, exclude_max=True))
def test_truncated_member(model: dict[str, Any], name: str, cut: float) -> None:
    members = model["members"]
    _outcome(model["path"], _rezip(members, name, members[name][: int(cut * len(members[name]))]))


# ---------------------------------------------------------------------------- through the command line
class _Touch:
    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (pathlib.Path.touch, (self.marker,))


def _cli_case(case: str, root: pathlib.Path, model: dict[str, Any]) -> tuple[subprocess.CompletedProcess[str], bool]:
    import torch

    cwd = root / case
    cwd.mkdir()
    members, raw = model["members"], model["raw"]
    if case == "truncated":
        data = raw[: len(raw) // 3]
    elif case == "damaged_policy":
        data = _rezip(members, "policy.pth", _flip(members["policy.pth"], [(0, 0xFF)]))
    elif case == "pickle_in_policy":
        buffer = io.BytesIO()
        torch.save({"w": _Touch(cwd / "pwned")}, buffer)
        data = _rezip(members, "policy.pth", buffer.getvalue())
    elif case == "max_steps_beyond_the_bound":  # evaluated for ever before max_steps had a bound
        config = yaml.safe_load(members[CONFIG_MEMBER])
        config["env"]["max_steps"] = 10**9
        data = _rezip(members, CONFIG_MEMBER, yaml.safe_dump(config).encode())
    else:  # config_not_a_mapping
        data = _rezip(members, CONFIG_MEMBER, yaml.safe_dump(["pcdqn", ENV]).encode())
    (cwd / "model.zip").write_bytes(data)
    proc = subprocess.run(CLI + ["evaluate", "model.zip", "--trials", "2"], cwd=cwd, capture_output=True, text=True,
                          timeout=180)
    return proc, (cwd / "pwned").exists()


CLI_CASES = {
    "truncated": "model.zip: not a zip file, or a corrupted one",
    "damaged_policy": "model.zip: 'policy.pth' is not a PyTorch file, or a damaged one",
    "pickle_in_policy": "model.zip: 'policy.pth' is not a plain tensor file",
    "config_not_a_mapping": "model.zip:sb3_pcdqn.yaml: the run config must be a mapping, got list",
    "max_steps_beyond_the_bound": "model.zip:sb3_pcdqn.yaml: env: not a valid minefield: max_steps must be an integer "
                                  "in [1, 10000], got 1000000000",
}


@pytest.fixture(scope="module")
def cli_results(model: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return run_cases(CLI_CASES, lambda case, root: _cli_case(case, root, model), tmp_path_factory.mktemp("cli"))


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_cli_refuses_a_damaged_zip_in_one_line(cli_results: dict[str, Any], case: str) -> None:
    proc, pwned = cli_results[case]
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sb3-pcdqn evaluate: error: "), proc.stderr
    assert CLI_CASES[case] in lines[0], lines[0]
    assert not pwned
