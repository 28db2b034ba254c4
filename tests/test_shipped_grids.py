"""The grid and tune files shipped in sb3_pcdqn/grids/ are valid and expand to the documented runs."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.experiments.reports.ceiling import LAYOUT_KNOBS
from sb3_pcdqn.experiments.schema.grid_file import load_grid
from sb3_pcdqn.experiments.tuning.tune_config import load_tune

GRIDS = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids"
REPORTS = Path(__file__).resolve().parents[1] / "reports"
SHAPED = ("paper_shaped", "tan2008_shaped", "scale_shaped")  # the reproduction grids under reward: shaped


@pytest.mark.parametrize(("name", "n_runs"), [("smoke", 4), ("paper", 90), ("tan2008", 30), ("scale", 360),
                                            ("findings", 40)])
def test_shipped_grid_expands(name: str, n_runs: int) -> None:
    runs = load_grid(GRIDS / f"{name}.yaml").runs()
    scripted = SCRIPTED_RUNS.get(name, 0)  # the same-information references beside the learners
    assert len(runs) == n_runs + scripted
    assert len({r.run_id for r in runs}) == n_runs + scripted


def test_paper_grid_is_the_papers_setup() -> None:
    runs = load_grid(GRIDS / "paper.yaml").runs()
    variants = sorted({r.cell["variant"] for r in runs})
    assert variants == sorted(["dqn", "ddqn", "dueling", "per", "d3qn_per", "pcdqn", "sb3_dqn", "qrdqn", "planner",
                               "scripted", "scripted_pcdqn"])
    runs = [r for r in runs if r.learner != "scripted"]
    assert {(r.env.n_agents, r.env.size, r.env.n_mines, r.train.trials) for r in runs} == {(4, 16, 15, 2000)}
    assert sorted({r.seed for r in runs}) == list(range(10))
    pheromone = {r.cell["variant"]: r.env.pheromone for r in runs}
    assert pheromone["pcdqn"] and not any(v for k, v in pheromone.items() if k != "pcdqn")
    learners = {r.cell["variant"]: r.learner for r in runs}
    assert learners["sb3_dqn"] == "sb3_dqn" and learners["qrdqn"] == "qrdqn" and learners["dqn"] == "pcdqn"
    assert learners["planner"] == "planner"


def test_every_reproduction_grid_has_its_planner_ceiling_on_the_same_layouts() -> None:
    for name in ("paper", "tan2008", "scale", "stigmergy") + SHAPED:
        runs = load_grid(GRIDS / f"{name}.yaml").runs()
        planned = {(tuple(getattr(r.env, k) for k in LAYOUT_KNOBS), r.seed) for r in runs if r.learner == "planner"}
        for run in runs:
            assert (tuple(getattr(run.env, k) for k in LAYOUT_KNOBS), run.seed) in planned, (name, run.run_id)


@pytest.mark.parametrize(("name", "n_runs"), [("paper_shaped", 100), ("tan2008_shaped", 40), ("scale_shaped", 270)])
def test_shaped_grid_expands_and_runs_the_shaped_form(name: str, n_runs: int) -> None:
    runs = load_grid(GRIDS / f"{name}.yaml").runs()
    assert len(runs) == n_runs + SCRIPTED_RUNS[name] and sorted({r.seed for r in runs}) == list(range(10))
    assert {(r.env.reward, r.env.observe_time) for r in runs} == {("shaped", True)}
    literal = {r.cell["variant"]: r for r in load_grid(GRIDS / f"{name.removesuffix('_shaped')}.yaml").runs()}
    if name != "scale_shaped":  # the same tasks as the literal grid, variant by variant
        for run in runs:
            if run.cell["variant"] == "pcdqn_off":  # not in the literal grid: pcdqn's values, the medium off
                assert not run.env.pheromone
                continue
            twin = literal[run.cell["variant"]]
            assert run.learner == twin.learner and run.env.pheromone == twin.env.pheromone
            assert {k: getattr(run.env, k) for k in LAYOUT_KNOBS + ("actions", "max_steps")} == \
                   {k: getattr(twin.env, k) for k in LAYOUT_KNOBS + ("actions", "max_steps")}


def _three_digits(value: float) -> float:
    return float(f"{value:.3g}")


def test_shaped_grids_use_each_learners_own_tuned_values() -> None:
    """pcdqn (and pcdqn_off, its values with the medium off) takes reports/tune/pcdqn/best.yaml, every other
    learner reports/tune/d3qn_per's, to 3 significant digits; the one exception is d3qn_per's lambda_ on
    scale_shaped's 64x64 field."""
    best = {}
    for study in ("pcdqn", "d3qn_per"):
        values = yaml.safe_load((REPORTS / "tune" / study / "best.yaml").read_text())
        best[study] = ({k: _three_digits(v) if isinstance(v, float) else v for k, v in values["algo"].items()},
                       {k: _three_digits(v) for k, v in values["env"].items()})
    for name in SHAPED:
        for run in load_grid(GRIDS / f"{name}.yaml").runs():
            if run.learner in ("planner", "scripted"):
                continue
            tuned_as = "pcdqn" if run.cell["variant"].startswith("pcdqn") else "d3qn_per"
            assert run.env.pheromone == (tuned_as == "pcdqn" and run.cell["variant"] != "pcdqn_off")
            algo, env = best[tuned_as]
            if run.cell["variant"] == "d3qn_per64":
                env = {**env, "lambda_": 1.0}
            assert {k: getattr(run.env, k) for k in env} == env, (name, run.run_id)
            shared = {k: v for k, v in algo.items() if k != "n_steps" or run.learner != "qrdqn"}  # qrdqn has none
            assert {k: run.algo.get(k) for k in shared} == shared, (name, run.run_id)
            assert run.env.potential_gamma == run.algo["gamma"]


def test_d3qn_per_64_needs_its_cut_lambda() -> None:
    with pytest.raises(ValueError, match=r"below 1 \+ timeout_penalty"):  # 0.14 + 0.013 * 119 * 1.34 = 2.21
        MinefieldConfig.from_kwargs(reward="shaped", size=64, n_mines=240, max_steps=120, lambda_=1.34,
                                    pheromone=False, potential_gamma=0.987)


def test_shipped_tune_file_searches_the_papers_knobs() -> None:
    tune = load_tune(GRIDS / "tune.yaml")
    names = {p.name for p in tune.params}
    assert {"env.sigma", "env.lambda_", "env.beta", "env.evaporation", "env.c"} <= names
    assert tune.seeds == (0, 1) and tune.objective_trials == 500 and tune.base.train.trials == 2000


def test_stigmergy_grid_runs_each_learner_with_its_own_tuned_values_on_both_tasks() -> None:
    """grids/stigmergy.yaml: per task, pcdqn (and pcdqn_off, its values with the medium off) takes
    reports/stigmergy/tune/<task>_pcdqn/best.yaml and d3qn_per <task>_d3qn_per's, to 3 significant digits;
    the hidden task hides the target beyond 3 cells and drops r_range; every learner has its planner."""
    runs = [r for r in load_grid(GRIDS / "stigmergy.yaml").runs() if r.learner != "scripted"]
    assert len(runs) == 80 and sorted({r.seed for r in runs}) == list(range(10))
    assert {(r.env.n_agents, r.env.size, r.env.n_mines, r.env.reward, r.train.trials) for r in runs} == \
           {(4, 16, 15, "paper", 2000)}
    for run in runs:
        task, _, learner = run.cell["variant"].partition("_")
        hidden = (run.env.target_visibility, run.env.target_radius, run.env.lambda_) == ("radius", 3, 0.0)
        assert hidden == (task == "hidden"), run.run_id
        assert run.env.pheromone == (learner == "pcdqn"), run.run_id
        if learner == "planner":
            assert run.learner == "planner"
            continue
        study = f"{task}_{'pcdqn' if learner.startswith('pcdqn') else 'd3qn_per'}"
        values = yaml.safe_load((REPORTS / "stigmergy" / "tune" / study / "best.yaml").read_text())
        for section, got in (("algo", run.algo), ("env", run.env.to_dict())):
            want = {k: _three_digits(v) if isinstance(v, float) else v for k, v in values.get(section, {}).items()}
            assert {k: got.get(k) for k in want} == want, (run.run_id, section)


def test_stigmergy_tune_files_give_both_learners_the_same_rl_box_budget_and_seeds() -> None:
    folder = REPORTS / "stigmergy" / "tune"
    for task in ("hidden", "paper"):
        on, off = (load_tune(folder / f"{task}_{learner}.yaml") for learner in ("pcdqn", "d3qn_per"))
        rl_on = {p for p in on.params if p.name.startswith("algo.")}
        assert rl_on == set(off.params) and len(rl_on) == 4
        assert {p.name.split(".")[0] for p in set(on.params) - rl_on} == {"env"}
        assert (on.seeds, on.objective_trials, on.base.train.trials) == (off.seeds, off.objective_trials,
                                                                         off.base.train.trials) == ((0, 1), 300, 1000)
        assert on.base.env.pheromone and not off.base.env.pheromone


#: each shipped file's runs but the scripted baseline's, pinned (count, first 16 hex digits of the SHA-256 of
#: their configs as JSON): a rewrite of a file (such as variants that extend others instead of copying their
#: blocks, or the scripted references added beside the planner) must expand to the very same runs
PINNED_RUNS = {
    "findings": (40, "0968e76f1f2a7381"), "paper": (90, "749fba7df20b5fee"), "paper_shaped": (100, "d32a7124546c7dbb"),
    "scale": (360, "229de71fa28c38b9"), "scale_shaped": (270, "03a8b9cbb3743704"), "smoke": (4, "c54558be4730d7b4"),
    "stigmergy": (80, "156f0cda11561f73"), "tan2008": (30, "347ee9b1d52728a6"),
    "tan2008_shaped": (40, "4d0b8f4708b1aeab"), "tune": (2, "52b58bb24f899bb9"),
    "tune_d3qn_per": (2, "b2f3a17e4d6a0154"), "tune_pcdqn": (2, "1cb7015cd030d71f"),
}


KNOBS_SINCE_THE_PINS = ("observe_contested",)


@pytest.mark.parametrize("name", sorted(PINNED_RUNS))
def test_every_shipped_file_expands_to_its_pinned_runs(name: str) -> None:
    import hashlib
    import json

    from sb3_pcdqn.grids import resolve, shipped

    assert sorted(shipped()) == sorted(PINNED_RUNS)
    path = resolve(name)
    runs = load_tune(path).grid.runs() if "search" in yaml.safe_load(path.read_text()) or name.startswith("tune") \
        else load_grid(path).runs()
    kept = [r.to_dict() for r in runs if r.learner != "scripted"]
    for run in kept:  # knobs added after the pins change no run while they are off
        for knob in KNOBS_SINCE_THE_PINS:
            if run["env"][knob] is False:
                del run["env"][knob]
    digest = hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()
    assert (len(kept), digest[:16]) == PINNED_RUNS[name]
    assert sum(r.learner == "scripted" for r in runs) == SCRIPTED_RUNS.get(name, 0)


#: the scripted baseline's runs in each shipped file: one per seed and observation its learners get
SCRIPTED_RUNS = {"paper": 20, "paper_shaped": 20, "scale": 180, "scale_shaped": 180, "stigmergy": 40,
                 "tan2008": 20, "tan2008_shaped": 20}


@pytest.mark.parametrize("name", sorted(SCRIPTED_RUNS))
def test_every_learner_run_beside_a_planner_has_a_scripted_reference_on_its_observation(name: str) -> None:
    runs = load_grid(GRIDS / f"{name}.yaml").runs()
    from sb3_pcdqn.experiments.reports.ceiling import observation_key

    scripted = {(observation_key(r.env.to_dict()), r.seed) for r in runs if r.learner == "scripted"}
    learners = [r for r in runs if r.learner not in ("planner", "scripted")]
    assert learners and all((observation_key(r.env.to_dict()), r.seed) in scripted for r in learners), name


def test_the_shipped_grids_extend_variants_instead_of_copying_them() -> None:
    texts = {name: (GRIDS / f"{name}.yaml").read_text() for name in ("paper_shaped", "tan2008_shaped", "stigmergy",
                                                                     "scale_shaped")}
    assert all("extends:" in text for text in texts.values())
    stigmergy = load_grid(GRIDS / "stigmergy.yaml").variants
    on, off = stigmergy["hidden_pcdqn"], stigmergy["hidden_pcdqn_off"]
    assert off.env == {**on.env, "pheromone": False} and off.algo == on.algo and off.learner == on.learner


def test_a_variant_extends_another_key_by_key_and_bad_extends_are_one_line() -> None:
    from sb3_pcdqn.errors import ConfigError
    from sb3_pcdqn.experiments.schema.grid_file import parse_grid

    variants = {"a": {"env": {"n_mines": 4, "sigma": 0.1}, "algo": {"gamma": 0.9, "dueling": False}},
                "b": {"extends": "a", "env": {"sigma": 0.2}},
                "c": {"extends": "b", "learner": "sb3_dqn", "algo": {"gamma": 0.95}}}
    with pytest.raises(ConfigError, match=r"variants\.c\.algo\.dueling: does not apply to learner 'sb3_dqn'"):
        parse_grid({"variants": variants})  # an inherited key is checked against the variant's own learner
    variants["a"]["algo"].pop("dueling")
    got = parse_grid({"variants": variants}).variants
    assert (got["b"].learner, got["b"].env, got["b"].algo) == ("pcdqn", {"n_mines": 4, "sigma": 0.2}, {"gamma": 0.9})
    assert (got["c"].learner, got["c"].env, got["c"].algo) == ("sb3_dqn", {"n_mines": 4, "sigma": 0.2}, {"gamma": 0.95})
    for bad, message in (({"a": {"extends": "zz"}}, r"variants\.a\.extends: must name a variant of this file \(a\)"),
                         ({"a": {"extends": "b"}, "b": {"extends": "a"}}, r"extend each other in a loop: a -> b -> a"),
                         ({"a": {"extends": ["b"]}, "b": {}}, r"variants\.a\.extends: must name a variant")):
        with pytest.raises(ConfigError, match=message):
            parse_grid({"variants": bad})


def test_committed_reports_name_their_folders_relative_to_the_repository() -> None:
    """No README, report, record or script under reports/ or docs/ names a folder of the machine it was made
    on (``/work/...``, ``/tmp/...``, a home folder): a reader reruns the commands from the repository root."""
    import re

    root = Path(__file__).resolve().parents[1]
    machine = re.compile(r"(^|[^A-Za-z0-9_.])/(work|tmp|home|root|Users|mnt|opt)/")
    files = [root / "README.md", *[p for folder in ("reports", "docs") for p in (root / folder).rglob("*")
                                   if p.suffix in (".md", ".json", ".py", ".yaml", ".csv") and "runs" not in p.parts]]
    named = [f"{p.relative_to(root)}:{i}" for p in files for i, line in enumerate(p.read_text().splitlines(), 1)
             if machine.search(line)]
    assert named == []
