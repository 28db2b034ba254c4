"""The one progress display: plain lines away from a terminal (a tenth of the total or 30 s apart), a bar on one."""

from __future__ import annotations

import io
from typing import Any

import pytest

from sb3_pcdqn import PCDQN, make_minefield_vec_env
from sb3_pcdqn import progress as progress_module
from sb3_pcdqn.progress import Progress

SMALL: dict[str, Any] = {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20}


class _Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> _Clock:
    fake = _Clock()
    monkeypatch.setattr(progress_module.time, "monotonic", fake)
    return fake


def test_plain_lines_each_tenth_of_the_total(clock: _Clock) -> None:
    out = io.StringIO()
    bar = Progress(1000, "trial", desc="train x", stream=out, terminal=False)
    for done in range(1, 1001):
        bar.update(done, status=f"success {done / 1000:.1%}")
    bar.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert [line.split(":")[1].split()[0] for line in lines] == [f"{k}/1000" for k in range(100, 1001, 100)]
    assert lines[0] == "train x: 100/1000 trials (10%), 0 s, success 10.0%"
    assert lines[-1] == "train x: 1000/1000 trials (100%), 0 s, success 100.0%"


def test_plain_line_after_30_seconds_if_anything_was_done(clock: _Clock) -> None:
    out = io.StringIO()
    bar = Progress(1000, "run", stream=out, terminal=False)
    bar.update(1)
    clock.now += 29.0
    bar.update(2)
    assert out.getvalue() == ""  # neither a tenth nor 30 s yet
    clock.now += 1.0
    bar.update(3)
    assert out.getvalue() == "3/1000 runs (0%), 30 s\n"
    clock.now += 100.0
    bar.update(3)  # nothing done since: no line however long it has been
    assert out.getvalue().count("\n") == 1
    bar.close()  # the count has not moved since the last line either
    assert out.getvalue().count("\n") == 1


def test_the_last_line_comes_at_close(clock: _Clock) -> None:
    out = io.StringIO()
    bar = Progress(1000, "step", initial=0, stream=out, terminal=False)
    bar.update(150)
    bar.update(170)
    bar.close()
    assert out.getvalue().splitlines() == ["150/1000 steps (15%), 0 s", "170/1000 steps (17%), 0 s"]


def test_a_terminal_gets_a_bar_with_the_status() -> None:
    out = io.StringIO()
    bar = Progress(50, "trial", desc="train x", stream=out, terminal=True)
    for done in range(1, 51):
        bar.update(done, status="success 12.0% (last 50 trials)")
    bar.close()
    text = out.getvalue()
    assert "\r" in text and "50/50" in text and "success 12.0%" in text and "train x" in text


def test_disabled_shows_nothing() -> None:
    out = io.StringIO()
    bar = Progress(10, "trial", stream=out, terminal=False, enabled=False)
    for done in range(11):
        bar.update(done)
    bar.write("a note")
    bar.close()
    assert out.getvalue() == ""


@pytest.mark.parametrize(("budget", "unit"), [({"total_trials": 30}, "trials"), ({"total_timesteps": 400}, "steps")])
def test_learn_shows_the_same_display_for_both_budgets(capfd: pytest.CaptureFixture[str], budget: dict[str, int],
                                                       unit: str) -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(progress_bar=True, **budget)
    err = capfd.readouterr().err
    lines = err.splitlines()
    total = next(iter(budget.values()))
    assert "\r" not in err and 1 <= len(lines) <= 11, err  # stderr is not a terminal here: plain lines
    assert all(line.startswith("PCDQN: ") and f"/{total} {unit} (" in line for line in lines), err
    assert lines[-1].startswith(f"PCDQN: {total}/{total} {unit} (100%)"), err
    assert "success " in lines[-1] and "(last " in lines[-1], err
