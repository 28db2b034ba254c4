"""Fuzzing what users write: grid files, tune files and minefield knobs (hypothesis).

The property: every input is either accepted (it loads into typed config; through the CLI, it runs)
or refused with one line that names the offending field (its key path, such as ``env.size`` or
``search.env.beta.low``) and what is allowed. Never another exception type, a traceback, a hang, a
message that dumps a whole value, or an output folder left behind by a refused input.

In-process, many examples, each under a hypothesis deadline and an alarm that turns a hang into a
failure: ``load_grid``, ``load_tune``, ``MinefieldConfig.from_kwargs`` and ``make_minefield_vec_env``.
Through the installed CLI, a few batches of subprocesses with timeouts: ``grid``, ``train``, ``tune``.

Documents are structured but hostile: the shipped ``grids/smoke.yaml`` (or a tiny tune file) with
random mutations (wrong types, huge or negative numbers, NaN and infinities, very long or odd strings,
unknown keys, missing sections, bad variants and seeds, bad includes), and corrupted YAML text
(syntax errors, anchors and aliases that nest or expand without bound, duplicate keys, ``!!python``
tags, bytes that are not UTF-8). Hypothesis runs derandomized and without an example database, so
every run sees the same examples.
"""

from __future__ import annotations

import math
import re
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from cli_helpers import CLI, run_cases, time_limit
from hypothesis import Phase, event, example, given, settings
from hypothesis import strategies as st

import sb3_pcdqn
from sb3_pcdqn.envs.config import (
    ACTION_SETS,
    ATTRACTOR_REWARDS,
    ATTRACTOR_RULES,
    DEPOSIT_MODES,
    ID_ENCODINGS,
    REWARDS,
    TARGET_VISIBILITY,
    MinefieldConfig,
)
from sb3_pcdqn.errors import ConfigError
from sb3_pcdqn.experiments.schema.config import ENV_KNOBS, TRAIN_SCHEMA
from sb3_pcdqn.experiments.schema.grid_file import load_grid
from sb3_pcdqn.experiments.schema.learners import ALGO_SCHEMA, LEARNERS
from sb3_pcdqn.experiments.schema.yaml_reader import dotted
from sb3_pcdqn.experiments.tuning.tune_config import ALIASES, TUNE_KEYS, load_tune

ROOT = Path(__file__).resolve().parents[1]
SMOKE: dict[str, Any] = yaml.safe_load((ROOT / "sb3_pcdqn" / "grids" / "smoke.yaml").read_text())
TUNE: dict[str, Any] = {  # a tiny tune file (the shape of tests/test_tune.py's)
    "name": "fuzztune",
    "env": {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20},
    "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
    "train": {"trials": 60, "interval": 20, "n_worlds": 2},
    "grid": {"seed": [0, 1]},
    "search": {"sigma": {"low": 0.0, "high": 1.0}, "algo.learning_rate": {"low": 1.0e-4, "high": 1.0e-2, "log": True}},
    "tune": {"objective_trials": 20, "startup_trials": 2, "heartbeat_s": 1},
}
MAX_MESSAGE = 500  # characters: a message names a field and a range, it never dumps a value
CHOICE_KNOBS = {"actions": ACTION_SETS, "id_encoding": ID_ENCODINGS, "deposit": DEPOSIT_MODES,
                "attractor_rule": ATTRACTOR_RULES, "attractor_reward": ATTRACTOR_REWARDS, "reward": REWARDS,
                "target_visibility": TARGET_VISIBILITY}
# knobs whose limits depend on another's: an error about one may name the other
RELATED_KNOBS = {"size": {"n_agents", "n_targets", "n_mines", "min_start_distance"},
                 "n_agents": {"n_targets", "n_mines", "min_start_distance"},
                 "n_targets": {"n_agents", "n_mines", "min_start_distance"},
                 "n_mines": {"n_agents", "n_targets"}, "min_start_distance": set(),
                 "presence": {"patch_radius"}, "patch_radius": {"sense_range", "presence"},
                 "sense_range": {"patch_radius"},
                 "eps_min": {"eps_max", "eps_0"}, "eps_max": {"eps_0"}, "eps_0": set()}
# sections an error may blame when another section changed (a grid axis or variant overrides the file's
# env, a tune file's search is checked against its env and train, objective_trials against train.trials)
RELATED_SECTIONS = {"env": {"grid", "variants", "search"}, "algo": {"grid", "variants"},
                    "train": {"grid", "tune"}, "variants": {"grid"}, "grid": {"variants"}, "include": {"env", "grid"}}

# the fast in-process properties, and the CLI batches (each example is a batch of subprocesses)
FAST = settings(derandomize=True, database=None, deadline=3000, max_examples=300)
CLI_SETTINGS = settings(derandomize=True, database=None, deadline=None, max_examples=2,
                        phases=[Phase.explicit, Phase.generate])  # no shrinking: a step costs a batch


# ---------------------------------------------------------------------------- values
HUGE = st.sampled_from([2**31, 2**32, 2**63, 2**64 + 1, 10**30, 10**400, -(10**30)])
ODD_TEXT = st.sampled_from(["", " ", "x" * 5000, "ünïcødé ✓", "a\nb", "a\rb", "\t", "0.5", "1e-3", "8", "true",
                            "~", "{", "*x", "&a", "!!python/object:os.system", "env.size", "\u2028", "\x1b[31m"])
HOSTILE = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 3), HUGE,
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0, 5e-324]),
    st.text(max_size=12), ODD_TEXT,
    st.lists(st.integers(-2, 300), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(-2, 5), max_size=2),
)


def _env_value(knob: str) -> st.SearchStrategy[Any]:
    """Values near a knob's allowed range (both sides of it), and hostile ones."""
    default = getattr(MinefieldConfig(), knob, None)
    if isinstance(default, bool):
        plausible: st.SearchStrategy[Any] = st.booleans()
    elif isinstance(default, int):
        plausible = st.integers(-1, max(2 * default, 8))
    elif isinstance(default, float):
        plausible = st.one_of(st.floats(-0.5, 1.5), st.sampled_from([0.0, 1.0, default, 20.0]))
    elif knob in CHOICE_KNOBS:
        plausible = st.sampled_from([*CHOICE_KNOBS[knob], CHOICE_KNOBS[knob][0].upper(), "bogus"])
    else:
        return HOSTILE
    return st.one_of(plausible, plausible, HOSTILE)


def _algo_value(key: str) -> st.SearchStrategy[Any]:
    text = ALGO_SCHEMA[key].check.text if key in ALGO_SCHEMA else ""
    if text.startswith("an integer"):
        plausible: st.SearchStrategy[Any] = st.integers(-1, 600)
    elif text.startswith("a number"):
        plausible = st.one_of(st.floats(-0.1, 1.5), st.sampled_from([1e-4, 5e-4, "5e-4", "fast"]))
    elif text.startswith("true"):
        plausible = st.booleans()
    elif "layer" in text:
        plausible = st.lists(st.integers(0, 40), max_size=3)
    else:
        return HOSTILE
    return st.one_of(plausible, plausible, HOSTILE)


def _train_value(key: str) -> st.SearchStrategy[Any]:
    return st.one_of(st.integers(-1, 80), st.integers(-1, 80), HOSTILE)


def _axis(values: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return st.one_of(st.lists(values, max_size=3), st.lists(values, max_size=3), HOSTILE)


ENV_NAMES = [*ENV_KNOBS, "colour", "rho", "lambda", "Size", "n_agents ", "n_worlds"]
ALGO_NAMES = [*ALGO_SCHEMA, "learning_rat", "policy", "seed"]
TRAIN_NAMES = [*TRAIN_SCHEMA, "timesteps"]
VARIANT_NAMES = st.one_of(st.sampled_from(["pcdqn", "d3qn_per"]), st.sampled_from(["new", "..", "a b", "v" * 300]),
                          st.text(max_size=6))
SEARCH_NAMES = [*ALIASES, "env.size", "env.n_agents", "env.n_targets", "env.n_mines", "env.min_start_distance",
                "env.eps_0", "env.eps_max", "env.pheromone", "env.actions", "algo.learning_rate", "algo.batch_size",
                "algo.net_arch", "algo.dueling", "env.nonsense", "foo", "env.", "lambda_", 5]
SEARCH_NUMBER = st.one_of(st.floats(-1, 300), st.integers(-2, 300), st.sampled_from([0, 1, 0.001, 1e-4, 16, 64]))


# ---------------------------------------------------------------------------- mutations
@st.composite
def _set(draw: st.DrawFn, kind: str) -> tuple[str, tuple[Any, ...], Any]:
    """("set", key path, value): one key of the document given a value (its parents made mappings)."""
    where = draw(st.sampled_from(["name", "env", "env", "algo", "train", "variant", "grid", "grid", "top"]
                                 + (["search", "search", "search", "tune"] if kind == "tune" else [])))
    if where == "name":
        return "set", ("name",), draw(st.one_of(st.sampled_from(["ok-name", "..", "a/b", "n" * 100]), HOSTILE))
    if where == "env":
        knob = draw(st.sampled_from(ENV_NAMES))
        return "set", ("env", knob), draw(_env_value(knob))
    if where == "algo":
        key = draw(st.sampled_from(ALGO_NAMES))
        return "set", ("algo", key), draw(_algo_value(key))
    if where == "train":
        key = draw(st.sampled_from(TRAIN_NAMES))
        return "set", ("train", key), draw(_train_value(key))
    if where == "variant":
        name = draw(VARIANT_NAMES)
        part = draw(st.sampled_from(["learner", "env", "algo", "colour", "whole"]))
        if part == "learner":
            return "set", ("variants", name, "learner"), draw(st.one_of(st.sampled_from([*LEARNERS, "ppo"]), HOSTILE))
        if part == "env":
            knob = draw(st.sampled_from(ENV_NAMES))
            return "set", ("variants", name, "env", knob), draw(_env_value(knob))
        if part == "algo":
            key = draw(st.sampled_from(ALGO_NAMES))
            return "set", ("variants", name, "algo", key), draw(_algo_value(key))
        if part == "colour":
            return "set", ("variants", name, "colour"), draw(HOSTILE)
        return "set", ("variants", name), draw(st.one_of(st.just({}), HOSTILE))
    if where == "grid":
        axis = draw(st.sampled_from(["seed", "seed", "variant", "variant", "env", "algo", "train", "bogus"]))
        if axis == "seed":
            seeds = st.one_of(st.integers(-2, 5), HUGE, st.booleans(), st.floats(-1, 3), st.text(max_size=2))
            return "set", ("grid", "seed"), draw(_axis(seeds))
        if axis == "variant":
            names = st.one_of(st.sampled_from(["pcdqn", "d3qn_per", "dqn"]), HOSTILE)
            return "set", ("grid", "variant"), draw(_axis(names))
        if axis == "env":
            knob = draw(st.sampled_from(ENV_NAMES))
            return "set", ("grid", f"env.{knob}"), draw(_axis(_env_value(knob)))
        if axis == "algo":
            key = draw(st.sampled_from(ALGO_NAMES))
            return "set", ("grid", f"algo.{key}"), draw(_axis(_algo_value(key)))
        if axis == "train":
            key = draw(st.sampled_from(TRAIN_NAMES))
            return "set", ("grid", f"train.{key}"), draw(_axis(_train_value(key)))
        return "set", ("grid", draw(st.sampled_from(["bogus", "env", "env.", ".size", "seeds"]))), draw(HOSTILE)
    if where == "search":
        name = draw(st.sampled_from(SEARCH_NAMES))
        part = draw(st.sampled_from(["low", "high", "low", "high", "log", "choices", "choices", "step", "whole"]))
        if part in ("low", "high"):
            return "set", ("search", name, part), draw(st.one_of(SEARCH_NUMBER, SEARCH_NUMBER, HOSTILE))
        if part == "log":
            return "set", ("search", name, "log"), draw(st.one_of(st.booleans(), HOSTILE))
        if part == "choices":
            item = st.one_of(SEARCH_NUMBER, st.booleans(), st.sampled_from(["compass8", "turn5", "x"]),
                             st.lists(st.integers(1, 64), min_size=1, max_size=2), HOSTILE)
            return "set", ("search", name, "choices"), draw(st.one_of(st.lists(item, max_size=4), HOSTILE))
        return "set", ("search", name), draw(st.one_of(st.just({}), HOSTILE))
    if where == "tune":
        key = draw(st.sampled_from([*TUNE_KEYS, "trials"]))
        value = st.one_of(st.sampled_from(["tpe", "random", "median", "none", "cmaes"]), st.integers(-1, 80),
                          HUGE, HOSTILE)
        return "set", ("tune", key), draw(value)
    return "set", (draw(st.one_of(st.sampled_from(["colour", "Name", "grids", "seed"]), st.text(max_size=8))),), \
        draw(HOSTILE)


def _mutation(kind: str) -> st.SearchStrategy[tuple[str, tuple[Any, ...], Any]]:
    sections = ["env", "algo", "train", "variants", "grid", "name"] + (["search", "tune"] if kind == "tune" else [])
    deletions = st.sampled_from([(s,) for s in sections] + [("grid", "variant"), ("grid", "seed"), ("env", "size"),
                                                            ("variants", "pcdqn")])
    return st.one_of(
        _set(kind), _set(kind), _set(kind),
        st.tuples(st.just("delete"), deletions, st.none()),
        st.tuples(st.just("set"), st.sampled_from(sections).map(lambda s: (s,)), HOSTILE),  # a section's type
        st.tuples(st.just("include"), st.just(("include",)), st.sampled_from(INCLUDES)),
    )


INCLUDES: list[Any] = ["frag.yaml", "frag.yaml", "badfrag.yaml", "emptyfrag.yaml", "listfrag.yaml", "missing.yaml",
                       ".", "", "/dev/null", "/dev/zero", "a\x00b", "x" * 300, "self.yaml", ["frag.yaml", "frag.yaml"],
                       [1], None, 5, {"a": 1}]
FRAGMENTS = {"frag.yaml": "env: {n_mines: 2}\ntrain: {interval: 10}\n", "badfrag.yaml": "env: {colour: red}\n",
             "emptyfrag.yaml": "", "listfrag.yaml": "- env\n"}


def _apply(base: dict[str, Any], mutations: list[tuple[str, tuple[Any, ...], Any]]) -> Any:
    """A deep copy of ``base`` with the mutations applied, in order."""
    doc = yaml.safe_load(yaml.safe_dump(base))
    for op, path, value in mutations:
        if op == "delete":
            parent = doc
            for key in path[:-1]:
                parent = parent.get(key) if isinstance(parent, dict) else None
            if isinstance(parent, dict):
                parent.pop(path[-1], None)
            continue
        node = doc
        for key in path[:-1]:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        node[path[-1]] = value
    return doc


def _allowed_blame(mutations: list[tuple[str, tuple[Any, ...], Any]]) -> set[str]:
    """The key-path prefixes an error may name after these mutations."""
    tops = {str(path[0]) for _, path, _ in mutations}
    # a key as the file holds it: written by safe_dump, read back (YAML folds some odd characters)
    allowed = {dotted((key,)) for _, path, _ in mutations for key in yaml.safe_load(yaml.safe_dump({path[0]: 0}))}
    for top in tops:
        allowed |= RELATED_SECTIONS.get(top, set())
    return allowed


# ---------------------------------------------------------------------------- checks
def _refusal(call: Callable[[], Any], seconds: float = 20.0) -> ValueError | None:
    """None when ``call()`` returns, its ValueError when it refuses; any other exception fails the test."""
    with time_limit(seconds):
        try:
            call()
        except ValueError as err:
            return err
    return None


def _one_line(err: ValueError) -> str:
    text = str(err)
    assert text, f"an empty {type(err).__name__}"
    assert len(text.splitlines()) == 1 and "\r" not in text, f"more than one line: {text!r}"
    assert len(text) <= MAX_MESSAGE, f"{len(text)} characters: {text[:200]!r}..."
    return text


def _check_grid_error(err: ValueError, path: Path, mutations: list[tuple[str, tuple[Any, ...], Any]],
                      doc: Any) -> None:
    """A refusal of a document: a ConfigError, one line, naming the file and the offending field."""
    assert isinstance(err, ConfigError), f"{type(err).__name__} instead of ConfigError: {err}"
    text = _one_line(err)
    event(f"refused at {(err.key or '<file>').split('.')[0][:20]}")
    if err.source != str(path):  # an included fragment is wrong: the error is about its own keys
        assert err.source and Path(err.source).parent == path.parent and text.startswith(err.source), text
        return
    assert text.startswith(str(path)), text
    if not isinstance(doc, dict):
        return  # the document itself is wrong: the file is the field
    assert err.key, f"names no field: {text}"
    assert err.key in text, text
    allowed = _allowed_blame(mutations)
    assert any(err.key == a or err.key.startswith(f"{a}.") for a in allowed), (err.key, sorted(allowed), text)


def _write_doc(folder: Path, doc: Any, name: str = "self.yaml") -> Path:
    for fname, text in FRAGMENTS.items():
        (folder / fname).write_text(text)
    path = folder / name
    path.write_text(yaml.safe_dump(doc, allow_unicode=True, sort_keys=False))
    return path


# ---------------------------------------------------------------------------- (a) in-process: documents
@FAST
@given(mutations=st.lists(_mutation("grid"), max_size=3))
def test_a_grid_file_loads_or_is_refused_in_one_line_naming_the_field(mutations: list[Any]) -> None:
    doc = _apply(SMOKE, mutations)
    with tempfile.TemporaryDirectory() as tmp:
        path = _write_doc(Path(tmp), doc)
        err = _refusal(lambda: load_grid(path))
    if not mutations:
        assert err is None, f"the shipped smoke grid is refused: {err}"
    if err is None:
        event("accepted")
    if err is not None:
        _check_grid_error(err, path, mutations, doc)


@settings(FAST, max_examples=200)
@given(mutations=st.lists(_mutation("tune"), max_size=3))
def test_a_tune_file_loads_or_is_refused_in_one_line_naming_the_field(mutations: list[Any]) -> None:
    doc = _apply(TUNE, mutations)
    with tempfile.TemporaryDirectory() as tmp:
        path = _write_doc(Path(tmp), doc)
        err = _refusal(lambda: load_tune(path))
    if not mutations:
        assert err is None, f"the tiny tune file is refused: {err}"
    if err is None:
        event("accepted")
    if err is not None:
        _check_grid_error(err, path, mutations, doc)


# ---------------------------------------------------------------------------- (a) in-process: YAML text
TOKENS = ["\t", "{", "]", ": :", "- x", "&a", "*undefined", "%YAML 1.1", "? [a, b]\n: c", "? {a: 1}\n: c", "'open",
          "!custom x", "!!python/object/apply:os.system ['touch {marker}']", "!!python/name:os.system",
          "\x07", "@", "`", "key: value: other", "---", "...", "|\n  block", ">\n  folded", "\ufeff", "\u2028"]
TAGGED = ["!!python/object/apply:os.system ['touch {marker}']", "!!python/object/new:builtins.dict {{}}",
          "!!python/name:os.system", "!!binary aGVsbG8=", "!foo bar", "!!set {{a, b}}", "!!omap [a: 1]",
          "!!timestamp 2001-12-14", "!!float '.nan'", "!!str 8", "!!int '0x10'", "!!bool yes", "!!null ''"]
WHOLE = ["", "# only a comment\n", "---\n---\n", "42\n", "[1, 2]\n", "~\n", "- a\n- b\n", "'a string'\n", "{}\n",
         "!!python/object/new:os.system [touch {marker}]\n", "name: a\n---\nname: b\n", "...\n"]
ANCHORS_OK = ("name: anchors\nenv: &e {size: 8, n_agents: 2, n_mines: 3, max_steps: 20}\n"
              "train: {trials: 60, interval: 20}\n"
              "variants:\n  pcdqn: {env: *e}\n  d3qn_per: {env: {<<: *e, pheromone: false}}\n")


def _laughs(levels: int, width: int) -> str:
    """Aliases that expand to width**levels values (the "billion laughs")."""
    lines = [f"l0: &l0 [{', '.join(['x'] * width)}]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


PLACES = [("name",), ("env", "size"), ("grid", "seed"), ("variants", "d3qn_per", "env", "pheromone"), ("colour",)]


def _smoke_text_with(place: tuple[str, ...], value_text: str) -> str:
    """The smoke grid's YAML text with the value at ``place`` written as ``value_text``."""
    doc = _apply(SMOKE, [("set", place, "VALUE_HERE")])
    return yaml.safe_dump(doc, sort_keys=False).replace("VALUE_HERE", value_text)


@st.composite
def _corrupted(draw: st.DrawFn) -> tuple[str, bytes | str]:
    """(what was done, the file's text or bytes), from the smoke grid's text."""
    text = yaml.safe_dump(SMOKE, sort_keys=False)
    lines = text.splitlines()
    op = draw(st.sampled_from(["truncate", "insert", "insert", "whole", "nest", "laughs", "recursive", "duplicate",
                               "tag", "tag", "bytes", "huge_int", "anchors", "big"]))
    if op == "truncate":
        return op, text[: draw(st.integers(0, len(text)))]
    if op == "insert":
        at = draw(st.integers(0, len(lines)))
        token = draw(st.sampled_from(TOKENS))
        if draw(st.booleans()) and at < len(lines):
            cut = draw(st.integers(0, len(lines[at])))
            lines[at] = lines[at][:cut] + token + lines[at][cut:]
        else:
            lines.insert(at, token)
        return op, "\n".join(lines) + "\n"
    if op == "whole":
        return op, draw(st.sampled_from(WHOLE))
    if op == "nest":
        depth = draw(st.sampled_from([2, 10, 31, 32, 33, 100, 3000]))
        shape = draw(st.sampled_from(["list", "map"]))
        value = "[" * depth + "0" + "]" * depth if shape == "list" else "{a: " * depth + "1" + "}" * depth
        return op, _smoke_text_with(draw(st.sampled_from(PLACES)), value)
    if op == "laughs":
        levels = draw(st.integers(1, 9))
        return op, _laughs(levels, 9) + _smoke_text_with(draw(st.sampled_from(PLACES)), f"*l{levels - 1}")
    if op == "recursive":
        return op, text + draw(st.sampled_from(["loop: &a [*a]\n", "env2: &e {size: *e}\n",
                                                "variants2: &v {pcdqn: *v}\n"]))
    if op == "duplicate":
        return op, text + draw(st.sampled_from(["name: again\n", "env: {}\n", "x: {a: 1, a: 2}\n",
                                                "train: {trials: 5, trials: 6}\n", "1: a\n0x1: b\n"]))
    if op == "tag":
        return op, _smoke_text_with(draw(st.sampled_from(PLACES)), draw(st.sampled_from(TAGGED)))
    if op == "bytes":
        raw = text.encode()
        at = draw(st.integers(0, len(raw)))
        junk = draw(st.sampled_from([b"\xff\xfe", b"\x00", b"\xc3", b"\xe9t\xe9", b"\x1b[2J"]))
        return op, draw(st.sampled_from([raw[:at] + junk + raw[at:], b"\xef\xbb\xbf" + raw, text.encode("utf-16")]))
    if op == "huge_int":
        digits = draw(st.sampled_from([20, 400, 4300, 4301, 6000]))
        return op, _smoke_text_with(draw(st.sampled_from(PLACES)), "9" * digits)
    if op == "anchors":
        return op, ANCHORS_OK
    return op, text + "#" * (1 << 20)  # larger than any config file


@settings(FAST, max_examples=250)
@given(case=_corrupted())
def test_corrupted_yaml_loads_or_is_refused_in_one_line_and_is_never_executed(case: tuple[str, Any]) -> None:
    op, content = case
    with tempfile.TemporaryDirectory() as tmp:
        marker = Path(tmp) / "EXECUTED"
        path = Path(tmp) / "grid.yaml"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content.replace("{marker}", str(marker)))
        err = _refusal(lambda: load_grid(path))
        assert not marker.exists(), "a YAML tag ran code"
    event(f"{op}: {'accepted' if err is None else 'refused'}")
    if op == "anchors":
        assert err is None, f"anchors, aliases and merge keys are plain YAML: {err}"
    if err is not None:
        assert isinstance(err, ConfigError), f"{type(err).__name__}: {err}"
        assert _one_line(err).startswith(str(path)), err


# ---------------------------------------------------------------------------- (a) in-process: env knobs
@st.composite
def _knobs(draw: st.DrawFn) -> dict[str, Any]:
    names = draw(st.lists(st.sampled_from([*ENV_KNOBS, "rho", "mines", "lambda", "n_worlds"]), unique=True,
                          max_size=6))
    return {name: draw(_env_value(name)) for name in names}


def _check_knob_error(err: ValueError, knobs: dict[str, Any]) -> None:
    text = _one_line(err)
    if text.startswith("unknown minefield knob"):
        assert any(name not in ENV_KNOBS and repr(name) in text for name in knobs), text
        return
    named = re.match(r"(\w+)", text)
    blamed = named.group(1) if named else ""
    allowed = set(knobs).union(*(RELATED_KNOBS.get(k, set()) for k in knobs))
    assert blamed in allowed, (blamed, sorted(knobs), text)


@settings(FAST, max_examples=300)
@given(knobs=_knobs())
def test_minefield_knobs_are_accepted_or_refused_naming_the_knob(knobs: dict[str, Any]) -> None:
    err = _refusal(lambda: MinefieldConfig.from_kwargs(**knobs))
    event("accepted" if err is None else "refused")
    if err is None:
        config = MinefieldConfig.from_kwargs(**knobs)
        assert all(getattr(config, k) == v for k, v in knobs.items())
        config.validate()
    else:
        _check_knob_error(err, knobs)


@st.composite
def _small_worlds(draw: st.DrawFn) -> tuple[dict[str, Any], int, int | None]:
    """Valid-looking knobs of small, often crowded fields, plus n_worlds and a seed."""
    eps_min = draw(st.sampled_from([0.0, 0.0, 0.5]))
    eps_max = eps_min + draw(st.floats(0.1, 10))
    knobs = {
        "size": draw(st.integers(2, 8)), "n_agents": draw(st.integers(1, 12)), "n_targets": draw(st.integers(1, 4)),
        "n_mines": draw(st.integers(0, 40)), "min_start_distance": draw(st.integers(0, 7)),
        "max_steps": draw(st.integers(1, 8)), "sense_range": draw(st.integers(1, 6)),
        "actions": draw(st.sampled_from(ACTION_SETS)), "deposit": draw(st.sampled_from(DEPOSIT_MODES)),
        "attractor_rule": draw(st.sampled_from(ATTRACTOR_RULES)), "id_encoding": draw(st.sampled_from(ID_ENCODINGS)),
        "attractor_reward": draw(st.sampled_from(ATTRACTOR_REWARDS)), "pheromone": draw(st.booleans()),
        "sigma": draw(st.floats(0, 1)), "lambda_": draw(st.floats(0, 1)), "beta": draw(st.floats(0, 1)),
        "evaporation": draw(st.floats(1e-3, 1)), "diffusion": draw(st.floats(0, 1)), "eps_min": eps_min,
        "eps_max": eps_max, "eps_0": draw(st.floats(1e-3, eps_max)), "c": draw(st.floats(0.01, 2)),
        "potential_gamma": draw(st.floats(0, 1)), "reward": draw(st.sampled_from(REWARDS)),
        "timeout_penalty": draw(st.floats(0, 1)), "observe_time": draw(st.booleans()),
        "target_visibility": draw(st.sampled_from(TARGET_VISIBILITY)), "target_radius": draw(st.integers(0, 9)),
        "presence": draw(st.booleans()), "presence_evaporation": draw(st.floats(1e-3, 1)),
        "patch_radius": draw(st.integers(0, 3)),
    }
    return knobs, draw(st.integers(1, 3)), draw(st.one_of(st.none(), st.integers(0, 2**63 - 1)))


@settings(FAST, max_examples=120, deadline=5000)
@given(case=_small_worlds())
def test_small_and_crowded_fields_build_and_step_or_are_refused(case: tuple[dict[str, Any], int, int | None]) -> None:
    knobs, n_worlds, seed = case
    built: list[Any] = []
    err = _refusal(lambda: built.append(sb3_pcdqn.make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **knobs)))
    event("refused" if err else "built")
    if err is not None:
        _check_knob_error(err, knobs)
        return
    env = built[0]
    rng = np.random.default_rng(0)
    with time_limit(20):
        obs = env.reset()
        assert obs.shape == (env.num_envs, env.observation_space.shape[0]) and np.isfinite(obs).all()
        for _ in range(2 * knobs["max_steps"] + 1):
            obs, rewards, _, infos = env.step(rng.integers(0, env.action_space.n, env.num_envs))
            assert np.isfinite(obs).all() and np.isfinite(rewards).all()


@settings(FAST, max_examples=60)
@given(n_worlds=st.one_of(st.integers(-1, 4), HUGE, HOSTILE), seed=st.one_of(st.integers(-1, 4), HUGE, HOSTILE),
       render_mode=st.one_of(st.none(), st.sampled_from(["rgb_array", "human"]), HOSTILE))
def test_vec_env_arguments_are_accepted_or_refused_naming_them(n_worlds: Any, seed: Any, render_mode: Any) -> None:
    err = _refusal(lambda: sb3_pcdqn.make_minefield_vec_env(n_worlds=n_worlds, seed=seed, render_mode=render_mode,
                                                            size=6, n_agents=2, n_mines=2).reset())
    if err is not None:
        text = _one_line(err)
        assert re.match(r"(n_worlds|seed|render_mode)\b", text), text


# ---------------------------------------------------------------------------- regressions (defects the fuzz found)
SMOKE_TEXT = (ROOT / "sb3_pcdqn" / "grids" / "smoke.yaml").read_text()
# id: (the file's text, strings its one-line error must hold)
REGRESSIONS: dict[str, tuple[str, list[str]]] = {
    # an int beyond every float in a float field was an OverflowError
    "huge_int_in_env_float": (SMOKE_TEXT.replace("max_steps: 20}", "max_steps: 20, sigma: " + "9" * 400 + "}"),
                              ["env.sigma", "[0, 1]"]),
    "huge_int_in_algo_float": (SMOKE_TEXT.replace("batch_size: 32", "batch_size: 32, learning_rate: " + "9" * 400),
                               ["algo.learning_rate", "(0, inf)", "..."]),
    # a list or mapping as a key was a TypeError
    "list_key": (SMOKE_TEXT + "? [1, 2]\n: 3\n", [":12:", "a key must be a plain name"]),
    "mapping_key": (SMOKE_TEXT + "grid2:\n  ? {a: 1}\n  : 3\n", [":13:", "grid2", "a key must be a plain name"]),
    # a recursive alias, or deep nesting, was a RecursionError
    "recursive_alias": (SMOKE_TEXT + "loop: &a [*a]\n", [":12:", "loop.0", "nested more than 32 levels"]),
    "deep_nesting": ("name: " + "[" * 5000 + "]" * 5000 + "\n", [":1:", "nested more than 32 levels"]),
    # aliases that expand exponentially ran for minutes
    "billion_laughs": (_laughs(9, 9) + SMOKE_TEXT, ["expands to more than 100000 values"]),
    # an integer too long for Python to read was a ValueError naming no field
    "integer_too_long": (SMOKE_TEXT.replace("size: 8", "size: " + "9" * 5000), [":3:", "env.size", "5000 digits"]),
    # a control character: the message spanned two lines
    "control_character": (SMOKE_TEXT + "colour: \x07\n", ["malformed YAML", "#x0007"]),
    # a key with a line break: the message spanned two lines
    "key_with_newline": (SMOKE_TEXT + '"a\\nb": 1\n', [":12:", "'a\\nb'", "unknown key"]),
    # an unhashable variant name in the variant axis was a TypeError
    "unhashable_variant": (SMOKE_TEXT.replace("variant: [pcdqn, d3qn_per]", "variant: [[1]]"),
                           ["grid.variant.0", "unknown variant [1]"]),
    # a long string value was repeated whole in the message
    "long_string_value": (SMOKE_TEXT.replace("max_steps: 20}", "max_steps: 20, actions: " + "x" * 3000 + "}"),
                          ["env.actions", "'compass8', 'turn5'", "..."]),
    # sizes that made building a world or a learner run out of memory (or for minutes)
    "huge_size": (SMOKE_TEXT.replace("size: 8", "size: 100000"), ["env.size", "[2, 256]"]),
    "huge_sense_range": (SMOKE_TEXT.replace("size: 8", "size: 8, sense_range: 100000"), ["env.sense_range", "256"]),
    "huge_team": (SMOKE_TEXT.replace("n_agents: 2", "n_agents: 2000"), ["env.n_agents", "[1, 1024]"]),
    "huge_max_steps": (SMOKE_TEXT.replace("max_steps: 20", "max_steps: 1000000000"), ["env.max_steps", "[1, 10000]"]),
    "huge_n_worlds": (SMOKE_TEXT.replace("n_worlds: 2", "n_worlds: 1000000000"), ["train.n_worlds", "at most"]),
    "huge_buffer": (SMOKE_TEXT.replace("buffer_size: 5000", "buffer_size: 10000000000"),
                    ["algo.buffer_size", "1..100000000"]),
    "huge_layer": (SMOKE_TEXT.replace("batch_size: 32", "batch_size: 32, net_arch: [100000000]"),
                   ["algo.net_arch", "4096"]),
    # a seed numpy cannot take failed the run after its folder was made
    "seed_beyond_32_bits": (SMOKE_TEXT.replace("seed: [0, 1]", "seed: [0, 4294967296]"),
                            ["grid.seed.1", "0..4294967295"]),
    # a run id too long for a folder name failed every run of the grid
    "long_variant_name": (SMOKE_TEXT.replace("pcdqn: {}", "pcdqn: {}\n  " + "v" * 300 + ": {}").replace(
        "[pcdqn, d3qn_per]", "[pcdqn, d3qn_per, " + "v" * 300 + "]"), ["variants.", "at most 64"]),
    "long_run_id": (SMOKE_TEXT.replace("seed: [0, 1]", f"seed: [0, 1]\n  algo.net_arch: [{[64] * 60}]"),
                    ["grid", "run id", "at most 200"]),
    # a name of dots put the default output folder outside reports/
    "dots_name": (SMOKE_TEXT.replace("name: smoke", "name: '..'"), ["name", "not only dots"]),
    # includes: a NUL in the name was a ValueError naming nothing; /dev/zero was read forever
    "include_nul": (SMOKE_TEXT + 'include: "a\\0b"\n', [":12:", "include", "no such file"]),
    # an unreadable include repeated its (here 300-character) name: a 722-character line
    "include_long_name": (SMOKE_TEXT + f"include: {'x' * 300}\n", [":12:", "include", "...", "cannot read"]),
    "include_itself": (SMOKE_TEXT + "include: grid.yaml\n", [":12:", "include", "cannot include itself"]),
    "include_device": (SMOKE_TEXT + "include: /dev/zero\n", [":12:", "include", "/dev/zero: not a regular file"]),
}


@pytest.mark.parametrize("case", list(REGRESSIONS))
def test_regression_grid_file_is_refused_in_one_line(case: str, tmp_path: Path) -> None:
    text, expected = REGRESSIONS[case]
    path = tmp_path / "grid.yaml"
    path.write_text(text)
    err = _refusal(lambda: load_grid(path), seconds=10)
    assert isinstance(err, ConfigError), err
    line = _one_line(err)
    assert line.startswith(str(path)), line
    for part in expected:
        assert part in line, (part, line)


def test_an_included_file_that_is_no_fragment_is_never_quoted(tmp_path: Path) -> None:
    """``include: /etc/shadow``-like: the error names the file and the line, not what the file holds."""
    (tmp_path / "secret.txt").write_text("root:$6$s3cr3t-hash:19000:0:99999:7:::\ndaemon:*:19000:0:99999:7:::\n")
    path = tmp_path / "grid.yaml"
    path.write_text(SMOKE_TEXT + "include: secret.txt\n")
    line = _one_line(_refusal(lambda: load_grid(path)))
    assert line.endswith("secret.txt:1: a key that is no config name in a fragment; allowed: env, algo, train"), line
    assert "s3cr3t" not in line and "root:" not in line.split("secret.txt:1:")[1], line
    (tmp_path / "other.yaml").write_text("env: {}\nexperiments: 3\n")  # a key that reads as one is still named
    path.write_text(SMOKE_TEXT + "include: other.yaml\n")
    line = _one_line(_refusal(lambda: load_grid(path)))
    assert line.endswith("other.yaml:2: experiments: unknown key in a fragment; allowed: env, algo, train"), line


def test_a_long_list_is_refused_for_its_length_not_for_aliases_it_does_not_have(tmp_path: Path) -> None:
    path = tmp_path / "grid.yaml"
    path.write_text(SMOKE_TEXT.replace("seed: [0, 1]", f"seed: [{', '.join(map(str, range(120_000)))}]"))
    line = _one_line(_refusal(lambda: load_grid(path), seconds=30))
    assert "the document holds more than 100000 values" in line and "alias" not in line, line


def test_anchors_aliases_and_merge_keys_still_load(tmp_path: Path) -> None:
    path = tmp_path / "anchors.yaml"
    path.write_text(ANCHORS_OK)
    grid = load_grid(path)
    assert grid.variants["pcdqn"].env == {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20}
    assert grid.variants["d3qn_per"].env["pheromone"] is False and grid.variants["d3qn_per"].env["size"] == 8


def test_a_python_tag_is_refused_and_never_run(tmp_path: Path) -> None:
    marker = tmp_path / "EXECUTED"
    path = tmp_path / "grid.yaml"
    path.write_text(SMOKE_TEXT.replace("name: smoke", f"name: !!python/object/apply:os.system ['touch {marker}']"))
    err = _refusal(lambda: load_grid(path))
    assert isinstance(err, ConfigError) and "python/object/apply:os.system" in str(err)
    assert not marker.exists()


def _tune_text(**changes: Any) -> str:
    data = {**TUNE, **changes}
    return yaml.safe_dump(data, sort_keys=False)


TUNE_REGRESSIONS: dict[str, tuple[dict[str, Any], list[str]]] = {
    # a bound beyond every float was an OverflowError
    "huge_bound": ({"search": {"sigma": {"low": 0, "high": 10**400}}}, ["search.sigma.high", "finite number"]),
    # unknown spec keys of mixed types were a TypeError (sorting them)
    "mixed_unknown_keys": ({"search": {"sigma": {"low": 0, "high": 1, 1: 2, "x": 3}}},
                           ["search.sigma", "unknown keys 1, 'x'"]),
    # one knob searched under two names: the second range was silently merged
    "searched_twice": ({"search": {"sigma": {"low": 0.0, "high": 1.0}, "env.sigma": {"low": 0.0, "high": 0.5}}},
                       ["search.env.sigma", "searched twice (also as sigma)"]),
    # low/high beside choices were silently ignored
    "choices_with_range": ({"search": {"sigma": {"choices": [0.1, 0.2], "low": 0.0}}},
                           ["search.sigma", "choices go alone"]),
    "duplicate_choices": ({"search": {"sigma": {"choices": [0.1, 0.1]}}}, ["search.sigma.choices", "twice"]),
    # coupled knobs whose ranges clash in a corner: the study failed mid-run, its folder left behind
    "coupled_ranges": ({"search": {"env.n_agents": {"low": 1, "high": 2}, "env.n_targets": {"low": 1, "high": 2}}},
                       ["search.env.n_targets", "do not fit together at n_agents=1, n_targets=2"]),
    "coupled_eps": ({"search": {"env.eps_0": {"low": 0.5, "high": 5.0}, "env.eps_max": {"low": 2.0, "high": 10.0}}},
                    ["search.env.eps_0", "eps_0=5.0, eps_max=2.0"]),
    # a sampler seed numpy cannot take failed after the output folder was made
    "sampler_seed_beyond_32_bits": ({"tune": {**TUNE["tune"], "seed": 2**32}}, ["tune.seed", "0..4294967295"]),
    # a heartbeat beyond the thread timer's range killed the heartbeat thread with a traceback
    "huge_heartbeat": ({"tune": {**TUNE["tune"], "heartbeat_s": 10**30}}, ["tune.heartbeat_s", "1..3600"]),
}


@pytest.mark.parametrize("case", list(TUNE_REGRESSIONS))
def test_regression_tune_file_is_refused_in_one_line(case: str, tmp_path: Path) -> None:
    changes, expected = TUNE_REGRESSIONS[case]
    path = tmp_path / "tune.yaml"
    path.write_text(_tune_text(**changes))
    err = _refusal(lambda: load_tune(path), seconds=10)
    assert isinstance(err, ConfigError), err
    line = _one_line(err)
    for part in expected:
        assert part in line, (part, line)


def test_coupled_ranges_that_fit_at_every_corner_load(tmp_path: Path) -> None:
    path = tmp_path / "tune.yaml"
    path.write_text(_tune_text(search={"env.n_agents": {"low": 2, "high": 4}, "env.n_targets": {"low": 1, "high": 2},
                                       "env.n_mines": {"choices": [0, 3]}}))
    assert [p.name for p in load_tune(path).params] == ["env.n_agents", "env.n_targets", "env.n_mines"]


# ---------------------------------------------------------------------------- (b) through the CLI
CLI_GRID: dict[str, Any] = {  # accepted as it is, and trains in about a second
    "name": "fuzzcli",
    "env": {"size": 6, "n_agents": 2, "n_mines": 1, "max_steps": 10},
    "algo": {"learning_starts": 10, "buffer_size": 500, "batch_size": 8, "target_update_interval": 50,
             "net_arch": [16]},
    "train": {"trials": 2, "interval": 1, "n_worlds": 1},
    "variants": {"pcdqn": {}, "d3qn_per": {"env": {"pheromone": False}}},
    "grid": {"variant": ["pcdqn"], "seed": [0]},
}
CLI_TUNE: dict[str, Any] = {**CLI_GRID, "search": {"sigma": {"low": 0.0, "high": 1.0}},
                            "tune": {"objective_trials": 1, "startup_trials": 1, "heartbeat_s": 1}}
# the largest value of a knob that keeps a run of an accepted document short
BUDGET = {"size": 8, "n_agents": 3, "n_mines": 6, "max_steps": 12, "sense_range": 6, "trials": 2, "n_worlds": 2,
          "buffer_size": 1000, "batch_size": 16, "learning_starts": 50, "train_freq": 4, "gradient_steps": 2,
          "target_update_interval": 100, "n_steps": 3, "n_quantiles": 8, "objective_trials": 1, "startup_trials": 1,
          "heartbeat_s": 1}


def _clamp(node: Any, key: Any = None) -> Any:
    """The document with every plausible number above its knob's budget lowered to it (lists cut to 2)."""
    if isinstance(node, dict):
        return {k: _clamp(v, k) for k, v in node.items()}
    if isinstance(node, list):
        if key in ("net_arch", "dueling_net_arch"):
            return [min(v, 16) if isinstance(v, int) and not isinstance(v, bool) else v for v in node[:2]]
        return [_clamp(v, key) for v in node[:2]]
    name = str(key).rpartition(".")[2]
    if name in BUDGET and isinstance(node, int) and not isinstance(node, bool) and node > BUDGET[name]:
        return BUDGET[name]
    return node


def _clamp_search(doc: Any) -> Any:
    """Searched ranges kept within the budget too (a trial's values are drawn from them)."""
    if isinstance(doc, dict) and isinstance(doc.get("search"), dict):
        for name, spec in doc["search"].items():
            knob = str(ALIASES.get(name, name)).rpartition(".")[2] if isinstance(name, str) else ""
            if knob in BUDGET and isinstance(spec, dict):
                for end in ("low", "high"):
                    value = spec.get(end)
                    if isinstance(value, (int, float)) and not isinstance(value, bool) and value > BUDGET[knob]:
                        spec[end] = BUDGET[knob]
    return doc


@st.composite
def _cli_case(draw: st.DrawFn, verb: str, least: int) -> tuple[str, str]:
    """(verb, file text): a tiny grid or tune document with ``least`` to 2 mutations, its run kept short."""
    kind = "tune" if verb == "tune" else "grid"
    mutations = draw(st.lists(_mutation(kind), min_size=least, max_size=2))
    doc = _clamp_search(_clamp(_apply(CLI_TUNE if kind == "tune" else CLI_GRID, mutations)))
    return verb, yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)


COMMANDS = {"grid": ["grid", "case.yaml", "--out", "out", "--no-progress"],
            "train": ["train", "case.yaml", "--trials", "2", "--out", "out", "--no-progress"],
            "tune": ["tune", "case.yaml", "--out", "out", "--trials", "1"]}
DONE_FILE = {"grid": "summary.csv", "train": "DONE", "tune": "trials.csv"}
HOSTILE_BATCH = [  # one of each kind of input that crashed, hung or half-ran before, through every verb
    ("train", SMOKE_TEXT.replace("name: smoke", "name: !!python/object/apply:os.system ['touch EXECUTED']")),
    ("grid", _laughs(9, 9) + yaml.safe_dump(CLI_GRID)),
    ("tune", yaml.safe_dump({**CLI_TUNE, "search": {"env.n_agents": {"low": 1, "high": 3},
                                                    "env.n_targets": {"low": 1, "high": 2}}})),
    ("train", yaml.safe_dump({**CLI_GRID, "grid": {"seed": [2**32]}})),
    ("grid", yaml.safe_dump(CLI_GRID) + "include: /dev/zero\n"),
    ("grid", yaml.safe_dump({**CLI_GRID, "env": {**CLI_GRID["env"], "size": 4, "n_agents": 8, "n_mines": 0,
                                                 "min_start_distance": 3}})),  # too crowded to place
]


def _run_cli_case(case: str, root: Path, cases: dict[str, tuple[str, str]]) -> tuple[Any, ...]:
    verb, text = cases[case]
    cwd = root / case
    cwd.mkdir()
    (cwd / "case.yaml").write_text(text)
    for fname, fragment in FRAGMENTS.items():
        (cwd / fname).write_text(fragment)
    load = load_tune if verb == "tune" else load_grid
    try:  # in this worker thread no alarm can guard it: the in-process tests do
        load(cwd / "case.yaml")
        accepted = True
    except ConfigError:
        accepted = False
    proc = subprocess.run(CLI + COMMANDS[verb], cwd=cwd, capture_output=True, text=True, timeout=180)
    return verb, accepted, proc, cwd


def _check_cli_batch(batch: list[tuple[str, str]], root: Path) -> None:
    cases = {f"case{i}": case for i, case in enumerate(batch)}
    results = run_cases(cases, lambda case, where: _run_cli_case(case, where, cases), root)
    for case, (verb, accepted, proc, cwd) in results.items():
        where = f"{case} ({verb}): {cases[case][1][:300]!r}"
        event(f"{verb}: exit {proc.returncode}")
        assert "Traceback" not in proc.stderr, (where, proc.stderr[-2000:])
        assert proc.returncode in (0, 2), (where, proc.returncode, proc.stderr[-2000:])
        assert not (cwd / "EXECUTED").exists(), where
        if proc.returncode == 2:
            lines = [line for line in proc.stderr.splitlines() if line.strip()]
            assert len(lines) == 1 and lines[0].startswith(f"sb3-pcdqn {verb}: error: "), (where, proc.stderr)
            assert not (cwd / "out").exists(), (where, sorted(p.name for p in (cwd / "out").rglob("*")))
            assert verb == "train" or not accepted, (where, "an accepted file failed to run", lines[0])
        else:
            assert accepted, (where, "the CLI ran a file load_grid/load_tune refuses")
            assert list((cwd / "out").rglob(DONE_FILE[verb])), (where, proc.stdout, proc.stderr)


# every batch: each verb on a file with 0 to 2 mutations (the first batch, hypothesis' simplest, runs them all)
CLI_BATCH = st.tuples(_cli_case("grid", 0), _cli_case("train", 1), _cli_case("tune", 1), _cli_case("grid", 2),
                      _cli_case("train", 2)).map(list)


@CLI_SETTINGS
@given(batch=CLI_BATCH)
@example(batch=HOSTILE_BATCH)
def test_the_cli_runs_a_file_or_refuses_it_in_one_line_writing_nothing(batch: list[tuple[str, str]]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        _check_cli_batch(batch, Path(tmp))
