"""Validation is typed and happens once: structured errors, one run resolver, the reward form as one object.

Each check here reads the package's behaviour, or its source by ``ast``: no code decides by the text of
an error, validation builds neither a world nor a model, every run of a grid is resolved once, and the
reward form is consulted in few places outside its own module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sb3_pcdqn.experiments.schema.config as config_module
from sb3_pcdqn.envs.config import MinefieldConfig, check_knob
from sb3_pcdqn.envs.placement import check_placement
from sb3_pcdqn.envs.reward import REWARD_FORMS, PaperReward, ShapedReward, with_learner_gamma
from sb3_pcdqn.errors import ConfigError, SettingError
from sb3_pcdqn.experiments.schema.config import AlgoConfig, RunSpec, resolve_run
from sb3_pcdqn.experiments.schema.grid_file import parse_grid
from sb3_pcdqn.experiments.schema.learners import check_algo

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_pcdqn"


# --------------------------------------------------------------------------- structured errors
def test_a_knob_s_own_range_is_a_setting_error_naming_it_and_not_relational() -> None:
    with pytest.raises(SettingError) as info:
        MinefieldConfig(evaporation=2.0)
    err = info.value
    assert (err.keys, err.relational, err.key) == (("evaporation",), False, "evaporation")
    assert str(err) == "evaporation must be a number in (0, 1], got 2.0"
    assert err.reason == "must be a number in (0, 1], got 2.0"
    assert isinstance(err, ValueError)  # callers that catch ValueError still do


@pytest.mark.parametrize("knobs, keys, text", [
    ({"n_agents": 4, "n_targets": 5}, ("n_targets", "n_agents"), "must be an integer in 1..n_agents (here 1..4)"),
    ({"size": 8, "min_start_distance": 9}, ("min_start_distance", "size"), "0..size-1 (here 0..7)"),
    ({"eps_min": 2.0, "eps_max": 1.0}, ("eps_max", "eps_min"), "eps_max must be a number in (eps_min, inf)"),
    ({"eps_0": 20.0}, ("eps_0", "eps_max"), "eps_0 must be a number in (0, eps_max]"),
    ({"patch_radius": 6}, ("patch_radius", "sense_range"), "0..sense_range (here 0..5)"),
    ({"lambda_": 2.0}, ("lambda_", "reward"), "lambda_ must be a number in [0, 1]"),
    ({"presence": True}, ("presence", "patch_radius"), "presence needs patch_radius >= 1"),
    ({"size": 2, "n_agents": 4, "n_mines": 0, "min_start_distance": 0}, ("n_agents", "n_targets", "size"),
     "cannot fit"),
])
def test_a_limit_between_knobs_is_relational_and_names_them(knobs, keys, text) -> None:
    with pytest.raises(SettingError) as info:
        MinefieldConfig(**knobs)
    assert info.value.keys == keys and info.value.relational, info.value
    assert text in str(info.value)


def test_a_bad_type_of_a_bounded_knob_is_its_own_fault() -> None:
    with pytest.raises(SettingError) as info:
        MinefieldConfig(n_targets="two")
    assert info.value.keys == ("n_targets",) and not info.value.relational
    assert "1..n_agents (here 1..4)" in str(info.value)  # the message still gives the whole range


def test_the_shaped_bounds_and_the_layout_are_relational_errors() -> None:
    with pytest.raises(SettingError) as info:
        MinefieldConfig(reward="shaped", max_steps=30, potential_gamma=0.5)
    assert info.value.relational and info.value.keys[0] == "reward" and "potential_gamma" in info.value.keys
    with pytest.raises(SettingError) as info:
        check_placement(MinefieldConfig(size=16, n_agents=100, min_start_distance=12))
    assert info.value.key == "min_start_distance" and info.value.relational


def test_check_knob_checks_one_knob_alone() -> None:
    check_knob("n_targets", 50)  # too many for 4 agents, but that is the run's to say
    check_knob("lambda_", 3.0)  # allowed under reward="shaped"
    for name, value in (("n_targets", 0), ("evaporation", 0.0), ("reward", "nice"), ("pheromone", 1)):
        with pytest.raises(SettingError) as info:
            check_knob(name, value)
        assert info.value.keys == (name,) and not info.value.relational
    with pytest.raises(SettingError, match="unknown minefield knob 'colour'"):
        check_knob("colour", 1)


def test_the_learner_schema_raises_setting_errors_too() -> None:
    with pytest.raises(SettingError) as info:
        check_algo("batch_size", 0, "pcdqn")
    assert (info.value.keys, info.value.section) == (("batch_size",), "algo")
    assert info.value.reason == "must be an integer in 1..65536, got 0"
    with pytest.raises(SettingError) as info:
        check_algo("dueling", True, "sb3_dqn")
    assert "does not apply to learner 'sb3_dqn'" in str(info.value)
    with pytest.raises(SettingError) as info:
        check_algo("learning_rat", 0.1)
    assert info.value.reason.startswith("unknown algo key; known: learning_rate")


def test_a_grid_file_blames_the_line_of_the_knob_an_error_names(tmp_path) -> None:
    """The resolver's error says which knob; the grid maps it to the line that set it, with no text parsing."""
    from sb3_pcdqn.experiments.schema.grid_file import load_grid

    path = tmp_path / "g.yaml"
    path.write_text("name: g\nenv:\n  n_agents: 2\nvariants:\n  a: {env: {n_targets: 3}}\n")
    with pytest.raises(ConfigError) as info:
        load_grid(path)
    assert (info.value.line, info.value.key) == (5, "variants.a.env.n_targets")
    assert "n_targets must be an integer in 1..n_agents (here 1..2), got 3" in str(info.value)


def _decides_by_message(tree: ast.AST) -> list[int]:
    """Lines that test the text of an exception: ``... in str(err)``, ``str(err).startswith(...)``,
    ``re.match(..., str(err))``, where ``err`` is bound by an ``except ... as err``."""
    names = {node.name for node in ast.walk(tree) if isinstance(node, ast.ExceptHandler) and node.name}

    def is_text(node: ast.AST) -> bool:
        return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "str"
                and len(node.args) == 1 and isinstance(node.args[0], ast.Name) and node.args[0].id in names)

    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare) and any(isinstance(op, (ast.In, ast.NotIn, ast.Eq)) for op in node.ops):
            if any(is_text(side) for side in [node.left, *node.comparators]):
                found.append(node.lineno)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr in ("startswith", "endswith") and is_text(node.func.value):
                found.append(node.lineno)
            if node.func.attr in ("match", "search", "fullmatch") and any(is_text(a) for a in node.args):
                found.append(node.lineno)
    return found


#: the places that must read an error's text, with the reason: the error is a dependency's, with no field
MESSAGE_READERS_ALLOWED = {
    "sb3_pcdqn/experiments/evaluation/saved_model.py":
        "torch.load(weights_only=True) says why it refused a file only in its UnpicklingError's text",
    "sb3_pcdqn/experiments/running/storage.py":
        "SQLAlchemy wraps the database drivers' errors; a refused password, a full disk or a read-only file is "
        "told apart only by the driver's text (SQLite and psycopg share no code for them)",
}


def test_nothing_in_the_package_decides_by_an_error_s_text() -> None:
    assert _decides_by_message(ast.parse("try:\n    f()\nexcept ValueError as err:\n    ok = 'must' in str(err)\n"))
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = _decides_by_message(ast.parse(path.read_text(encoding="utf-8")))
        if lines:
            found[path.relative_to(PACKAGE.parent).as_posix()] = lines
    assert set(found) <= set(MESSAGE_READERS_ALLOWED), found
    source = "\n".join(p.read_text(encoding="utf-8") for p in PACKAGE.rglob("*.py"))
    for gone in ("knob_of", '"must be" in str', '.startswith("an integer")', "inspect.signature"):
        assert gone not in source, gone


def test_validation_builds_no_world_and_no_model(monkeypatch, tmp_path) -> None:
    """A grid file, a tune file and a saved run config are checked in full with worlds and learners unbuildable."""
    from sb3_pcdqn.envs import core
    from sb3_pcdqn.experiments.evaluation.saved_model import read_config
    from sb3_pcdqn.experiments.schema.learners import Learner
    from sb3_pcdqn.experiments.tuning.tune_config import load_tune

    def refuse(*args, **kwargs):
        raise AssertionError("validation built something")

    monkeypatch.setattr(core.MinefieldCore, "__init__", refuse)
    monkeypatch.setattr(Learner, "build", refuse)
    monkeypatch.setattr(Learner, "build_policy", refuse)
    crowded = {"size": 16, "n_agents": 100, "min_start_distance": 12}
    with pytest.raises(ConfigError, match="min_start_distance=12 cannot be met reliably"):
        parse_grid({"name": "g", "env": crowded})
    grid = parse_grid({"name": "g", "env": {"size": 8, "n_agents": 2}, "grid": {"seed": [0, 1]}})
    assert len(grid.runs()) == 2
    tune = tmp_path / "t.yaml"
    tune.write_text("name: t\nenv: {size: 8, n_agents: 2}\ntrain: {trials: 20, interval: 10}\n"
                    "tune: {objective_trials: 10}\nsearch: {env.n_agents: {low: 1, high: 4}}\n")
    assert load_tune(tune).params[0].name == "env.n_agents"
    import yaml

    saved = tmp_path / "config.yaml"
    saved.write_text(yaml.safe_dump(grid.runs()[0].to_dict()))
    zip_path = tmp_path / "model.zip"
    import zipfile

    with zipfile.ZipFile(zip_path, "w") as archive:
        archive.writestr("policy.pth", b"")
    assert read_config(zip_path)["env"]["size"] == 8


# --------------------------------------------------------------------------- one resolver, typed results
def test_a_grid_is_resolved_once_per_run_and_its_runs_are_typed(monkeypatch) -> None:
    calls = []
    real = config_module.resolve_run

    def counting(*args, **kwargs):
        calls.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(config_module, "resolve_run", counting)
    grid = parse_grid({"name": "g", "env": {"size": 8, "n_agents": 2},
                       "variants": {"a": {}, "b": {"learner": "sb3_dqn", "algo": {"gamma": 0.9}}},
                       "grid": {"seed": [0, 1, 2]}})
    assert len(calls) == 6
    runs = grid.runs() + grid.runs()
    assert len(calls) == 6  # later calls return the same runs
    run = runs[3]
    assert isinstance(run.env, MinefieldConfig) and run.env.size == 8
    assert isinstance(run.algo, AlgoConfig) and run.algo.learner == "sb3_dqn"
    assert dict(run.algo) == {"gamma": 0.9, "net_arch": [256]}
    assert run.algo.setting("gamma") == 0.9 and run.algo.setting("batch_size") == 64  # the registry's default
    assert type(run).from_dict(run.to_dict()) == run  # config.yaml reads back to the same run


def test_the_resolver_reports_the_section_and_key_at_fault() -> None:
    for spec, section, key in ((RunSpec("pcdqn", {"evaporation": 0}), "env", "evaporation"),
                               (RunSpec("pcdqn", {}, {"gamma": 2}), "algo", "gamma"),
                               (RunSpec("pcdqn", {}, {}, {"n_worlds": 0}), "train", "n_worlds"),
                               (RunSpec("pcdqn", {}, {}, {"n_worlds": 10**6}), "train", "n_worlds"),
                               (RunSpec("dqn"), None, "learner")):
        with pytest.raises(SettingError) as info:
            resolve_run(spec)
        assert (info.value.section, info.value.key) == (section, key), spec


# --------------------------------------------------------------------------- the reward form
def test_each_reward_form_owns_its_rules() -> None:
    paper, shaped = REWARD_FORMS["paper"], REWARD_FORMS["shaped"]
    assert isinstance(paper, PaperReward) and isinstance(shaped, ShapedReward)
    assert MinefieldConfig().reward_form is paper and MinefieldConfig(reward="shaped").reward_form is shaped
    assert not paper.terminal_timeout and shaped.terminal_timeout
    assert not paper.potential_attractor(MinefieldConfig())
    assert paper.potential_attractor(MinefieldConfig(attractor_reward="potential"))
    assert shaped.potential_attractor(MinefieldConfig(reward="shaped"))  # attractor_reward is not read
    MinefieldConfig(reward="shaped", lambda_=3.0, max_steps=10)  # a potential's scale: beyond 1 is fine
    # potential_gamma's rule, written once: the learner's gamma under the shaped form, unless the env sets it
    assert with_learner_gamma({"reward": "shaped"}, 0.9) == {"reward": "shaped", "potential_gamma": 0.9}
    assert with_learner_gamma({"reward": "shaped", "potential_gamma": 0.8}, 0.9)["potential_gamma"] == 0.8
    assert with_learner_gamma({}, 0.9) == {} and with_learner_gamma({"reward": ["x"]}, 0.9) == {"reward": ["x"]}


def test_the_reward_form_is_read_in_few_places_outside_its_object() -> None:
    """Outside ``envs/reward.py`` the form is looked up once (``MinefieldConfig.reward_form``) and consulted
    in three places: the config's validation (its bounds), the core's step (its step reward) and the view's
    step (the attractor shaping and the time-out); nothing compares ``reward`` to a form's name."""
    consulted, compared = set(), []
    for path in sorted(PACKAGE.rglob("*.py")):
        where = path.relative_to(PACKAGE).as_posix()
        if where == "envs/reward.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for func in ast.walk(tree):
            if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(func):
                if isinstance(node, ast.Attribute) and node.attr == "reward_form":
                    consulted.add(f"{where}:{func.name}")
                sides = [node.left, *node.comparators] if isinstance(node, ast.Compare) else []
                if any(isinstance(c, ast.Constant) and c.value in REWARD_FORMS for c in sides) and \
                        any(isinstance(c, ast.Attribute) and c.attr == "reward" for c in sides):
                    compared.append(f"{where}:{node.lineno}")
    assert not compared, compared
    assert consulted == {"envs/config.py:validate", "envs/core.py:__init__", "envs/sim.py:step"}, consulted
    lookups = [p for p in PACKAGE.rglob("*.py") if "REWARD_FORMS[" in p.read_text(encoding="utf-8")]
    assert [p.relative_to(PACKAGE).as_posix() for p in lookups] == ["envs/config.py"]


def test_a_knob_is_judged_with_the_run_s_other_knobs_not_the_defaults() -> None:
    """``n_targets: 5`` at the top is fine when the variant sets ``n_agents: 8``; it was refused against the
    default ``n_agents`` (4) when each section was checked on its own."""
    grid = parse_grid({"name": "g", "env": {"n_targets": 5}, "variants": {"v": {"env": {"n_agents": 8}}}})
    assert (grid.runs()[0].env.n_targets, grid.runs()[0].env.n_agents) == (5, 8)
    with pytest.raises(ConfigError) as info:
        parse_grid({"name": "g", "env": {"n_targets": 5}})
    assert info.value.key == "env.n_targets" and "1..n_agents (here 1..4), got 5" in str(info.value)
