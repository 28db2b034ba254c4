"""A grid shared by two worker processes through a real PostgreSQL database runs every run once."""

from __future__ import annotations

import os
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
import sqlalchemy as sa
from cli_helpers import CLI

from sb3_pcdqn.experiments.folders.run_folder import DONE

ROOT = Path(__file__).resolve().parents[1]
LOCAL_URL = "postgresql://sb3pcdqn:sb3pcdqn@127.0.0.1:5432/postgres"
GRID = """\
name: shared
env: {size: 8, n_agents: 2, n_mines: 3, max_steps: 20}
algo: {learning_starts: 200, buffer_size: 5000, batch_size: 32}
train: {trials: 30, interval: 10, n_worlds: 2}
grid:
  seed: [0, 1, 2, 3, 4]
"""


@pytest.fixture
def database() -> Iterator[str]:
    """A fresh PostgreSQL database (CI exports SB3_PCDQN_TEST_POSTGRES; it must be there in CI)."""
    url = os.environ.get("SB3_PCDQN_TEST_POSTGRES")
    if url is None:
        assert not os.environ.get("CI"), "CI must start PostgreSQL and export SB3_PCDQN_TEST_POSTGRES"
        url = LOCAL_URL
    admin = sa.create_engine(url, isolation_level="AUTOCOMMIT")
    name = f"grid_{uuid.uuid4().hex[:12]}"
    with admin.connect() as conn:
        conn.execute(sa.text(f"CREATE DATABASE {name}"))
    yield str(sa.engine.make_url(url).set(database=name).render_as_string(hide_password=False))
    with admin.connect() as conn:
        conn.execute(sa.text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
    admin.dispose()


def test_two_grid_workers_share_one_grid_and_run_every_run_once(tmp_path: Path, database: str) -> None:
    grid = tmp_path / "shared.yaml"
    grid.write_text(GRID)
    out = tmp_path / "out"
    command = [*CLI, "grid", str(grid), "--out", str(out), "--storage", database, "--no-progress"]
    workers = [subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
               for _ in range(2)]
    outputs = [w.communicate(timeout=300) for w in workers]
    assert [w.returncode for w in workers] == [0, 0], outputs
    done = [int(o[0].split("runs done")[0].split()[-1]) for o in outputs]
    assert sum(done) == 5  # every run done exactly once, between the two workers
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == [f"pcdqn__seed={s}" for s in range(5)]
    assert all((out / "runs" / r / DONE).is_file() for r in runs)
    for r in runs:
        rows = (out / "runs" / r / "trials.csv").read_text().splitlines()
        assert len(rows) == 31 and rows[1].startswith("0,")
    study = optuna.load_study(study_name="grid-shared", storage=database)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert sorted(t.user_attrs["run_id"] for t in complete) == runs  # each run handed out once
    assert (out / "summary.csv").is_file() and (out / "fig8_outcomes.png").is_file()

    # the report equals a local run's
    local = tmp_path / "local"
    proc = subprocess.run([*CLI, "grid", str(grid), "--out", str(local), "--jobs", "2", "--no-progress"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("intervals.csv", "summary.csv"):
        assert (out / name).read_bytes() == (local / name).read_bytes()
