"""A grid folder is never silently mixed or emptied: stale finished runs, foreign runs, non-run folders."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from cli_helpers import run_cli

SMOKE_YAML = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids" / "smoke.yaml"


def _grid(path: Path, **changes: Any) -> Path:
    """grids/smoke.yaml with 20 trials, one variant and one seed, with section entries replaced."""
    data = yaml.safe_load(SMOKE_YAML.read_text())
    data["train"]["trials"] = 20
    data["grid"] = {"variant": ["pcdqn"], "seed": [0]}
    for section, values in changes.items():
        data[section] = {**(data.get(section) or {}), **values}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_an_edited_grid_refuses_to_reuse_finished_runs_made_with_another_config(tmp_path: Path) -> None:
    _grid(tmp_path / "grid.yaml")
    first = run_cli(["grid", "grid.yaml", "--out", "out", "--no-progress"], tmp_path)
    assert first.returncode == 0, first.stderr
    before = _snapshot(tmp_path / "out" / "runs")

    _grid(tmp_path / "grid.yaml", env={"max_steps": 25})  # same run ids, another config
    again = run_cli(["grid", "grid.yaml", "--out", "out", "--no-progress"], tmp_path)
    assert again.returncode == 2
    lines = again.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in again.stderr
    assert lines[0].startswith("sb3-pcdqn grid: error: pcdqn__seed=0: the finished run in ")
    assert "(env.max_steps: 20 on disk, 25 in the grid)" in lines[0] and "use another --out" in lines[0]
    assert _snapshot(tmp_path / "out" / "runs") == before  # nothing was run or removed

    _grid(tmp_path / "grid.yaml")  # back to the grid the runs were made with: they are reused
    back = run_cli(["grid", "grid.yaml", "--out", "out", "--no-progress"], tmp_path)
    assert back.returncode == 0, back.stderr
    assert "0 runs done, 1 already finished, 0 failed" in back.stdout


def test_grid_notes_finished_runs_it_does_not_list(tmp_path: Path) -> None:
    _grid(tmp_path / "two.yaml", grid={"seed": [0, 1]})
    assert run_cli(["grid", "two.yaml", "--out", "out", "--no-progress"], tmp_path).returncode == 0
    _grid(tmp_path / "one.yaml")  # the same grid with one seed fewer
    fewer = run_cli(["grid", "one.yaml", "--out", "out", "--no-progress"], tmp_path)
    assert fewer.returncode == 0, fewer.stderr
    assert "holds 1 finished runs that this grid does not list (e.g. pcdqn__seed=1)" in fewer.stderr
    again = run_cli(["grid", "two.yaml", "--out", "out", "--no-progress"], tmp_path)
    assert "does not list" not in again.stderr


def test_train_never_empties_a_folder_that_is_not_a_run_folder(tmp_path: Path) -> None:
    _grid(tmp_path / "grid.yaml")
    precious = tmp_path / "thesis"
    precious.mkdir()
    (precious / "chapter1.tex").write_text("months of work\n")
    refused = run_cli(["train", "grid.yaml", "--out", precious, "--no-progress", "--force"], tmp_path)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines()[-1] == (
        f"sb3-pcdqn train: error: {precious} is not a run folder (it holds 'chapter1.tex' and no config.yaml); "
        "pass a new or empty run folder")
    assert _snapshot(precious) == {"chapter1.tex": b"months of work\n"}
    empty = tmp_path / "empty"
    empty.mkdir()
    assert run_cli(["train", "grid.yaml", "--out", empty, "--no-progress"], tmp_path).returncode == 0
    assert (empty / "DONE").is_file()


def test_a_failed_run_leaves_no_folder(tmp_path: Path) -> None:
    _grid(tmp_path / "grid.yaml", algo={"learning_rate": 1.0e30})
    failed = run_cli(["train", "grid.yaml", "--out", "run", "--no-progress"], tmp_path)
    assert failed.returncode == 3 and "diverged" in failed.stderr  # DivergenceError's status
    assert not (tmp_path / "run").exists()


def test_report_refuses_a_folder_a_grid_is_working_on(tmp_path: Path) -> None:
    from sb3_pcdqn.experiments.folders.workers import folder_lock

    out = tmp_path / "out"
    assert run_cli(["grid", _grid(tmp_path / "g.yaml"), "--out", out, "--no-progress"], tmp_path).returncode == 0
    before = _snapshot(out)
    with folder_lock(out):  # as a running grid holds it
        proc = run_cli(["report", out], tmp_path)
    assert proc.returncode == 4, proc.stderr
    assert proc.stderr == f"sb3-pcdqn report: error: another sb3-pcdqn process (grid or tune) is working on {out}\n"
    assert _snapshot(out) == before
    assert run_cli(["report", out], tmp_path).returncode == 0


def test_a_written_file_s_folder_is_flushed_after_the_rename(tmp_path: Path, monkeypatch: Any) -> None:
    import os
    import stat

    from sb3_pcdqn.experiments.folders.files import write_atomic

    synced: list[tuple[str, bool]] = []
    fsync = os.fsync

    def spy(fd: int) -> None:
        synced.append(("folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file",
                       (tmp_path / "a.txt").exists()))
        fsync(fd)

    monkeypatch.setattr(os, "fsync", spy)
    write_atomic(tmp_path / "a.txt", "text")
    assert synced == [("file", False), ("folder", True)]  # the data before the rename, the folder after it
