"""Evaluation of saved models: safe loading from weights + YAML config, hostile files, reproducible trials, CSV, GIF."""

from __future__ import annotations

import base64
import csv
import io
import json
import os
import pathlib
import pickle
import re
import shutil
import struct
import subprocess
import zipfile
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch
import yaml
from PIL import Image
from sb3_contrib import QRDQN
from stable_baselines3 import DQN

from sb3_pcdqn import PCDQN, make_minefield_vec_env
from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.experiments.evaluation.evaluate import (
    evaluate,
    load_policy,
    read_run_config,
)
from sb3_pcdqn.experiments.folders.run_folder import CONFIG_MEMBER, TRIAL_COLUMNS

ENV: dict[str, Any] = {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20}
COMMON: dict[str, Any] = {"learning_starts": 100, "buffer_size": 2_000, "batch_size": 32, "target_update_interval": 100}
# learner name in the config, class, algo kwargs as the config records them, policy_kwargs given to the class
LEARNERS: dict[str, tuple[str, type[Any], dict[str, Any], dict[str, Any]]] = {
    "pcdqn": ("pcdqn", PCDQN, {}, {}),
    "pcdqn_custom": ("pcdqn", PCDQN, {"net_arch": [64, 32], "dueling_net_arch": [16]},
                     {"net_arch": [64, 32], "dueling_net_arch": [16]}),
    "sb3_dqn": ("sb3_dqn", DQN, {"net_arch": [256]}, {"net_arch": [256]}),
    "qrdqn": ("qrdqn", QRDQN, {"net_arch": [256], "n_quantiles": 5}, {"net_arch": [256], "n_quantiles": 5}),
}


def run_config(learner: str, algo: dict, env: dict | None = None) -> dict:
    return {"name": "test", "run_id": f"{learner}-s0", "cell": {"variant": learner}, "seed": 0,
            "learner": learner, "env": dict(env or ENV), "algo": {**COMMON, **algo},
            "train": {"trials": 20, "interval": 10, "n_worlds": 2}}


def save_like_runner(model, path: pathlib.Path, config: dict) -> pathlib.Path:
    model.save(path)
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(CONFIG_MEMBER, yaml.safe_dump(config))
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, tuple[object, pathlib.Path]]:
    """Each learner trained for 500 timesteps and saved as the runner does: {key: (model, zip)}."""
    out = {}
    folder = tmp_path_factory.mktemp("models")
    for key, (learner, cls, algo, policy_kwargs) in LEARNERS.items():
        env = make_minefield_vec_env(n_worlds=2, seed=0, **ENV)
        model = cls("MlpPolicy", env, seed=0, policy_kwargs=policy_kwargs or None, **COMMON)
        model.learn(500)
        (folder / key).mkdir()
        out[key] = (model, save_like_runner(model, folder / key / "model.zip", run_config(learner, algo)))
    return out


def observation_batch(seed: int = 0) -> np.ndarray:
    """Observations met on the field, plus random vectors in the observation box."""
    env = make_minefield_vec_env(n_worlds=4, seed=seed, **ENV)
    rng = np.random.default_rng(seed)
    rows = [np.asarray(env.reset())]
    for _ in range(10):
        rows.append(np.asarray(env.step(rng.integers(0, env.config.n_actions, size=env.num_envs))[0]))
    rows.append(rng.uniform(-1, 1, size=(64, env.config.obs_dim)).astype(np.float32))
    return np.concatenate(rows)


def rewrite_zip(src: pathlib.Path, dst: pathlib.Path, replace: dict[str, bytes] | None = None,
                drop: tuple[str, ...] = ()) -> pathlib.Path:
    replace = replace or {}
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dst, "w") as b:
        for name in a.namelist():
            if name not in drop:
                b.writestr(name, replace.get(name, a.read(name)))
    return dst


# ---------------------------------------------------------------------------- loading
def test_read_run_config_from_the_zip(trained):
    config = read_run_config(trained["qrdqn"][1])
    assert config["learner"] == "qrdqn" and config["env"] == ENV and config["algo"]["n_quantiles"] == 5


@pytest.mark.parametrize("key", list(LEARNERS))
def test_safe_load_gives_the_trained_greedy_actions(trained, key):
    model, path = trained[key]
    env = make_minefield_vec_env(seed=1, **ENV)
    policy = load_policy(path, env)
    obs = observation_batch()
    expected, _ = model.predict(obs, deterministic=True)
    actions, _ = policy.predict(obs, deterministic=True)
    assert actions.shape == (len(obs),)
    np.testing.assert_array_equal(actions, expected)


@pytest.mark.parametrize("key", ["pcdqn", "sb3_dqn", "qrdqn"])
def test_trusted_load_gives_the_same_actions(trained, key):
    model, path = trained[key]
    env = make_minefield_vec_env(seed=1, **ENV)
    obs = observation_batch(1)
    actions, _ = load_policy(path, env, trust=True).predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, model.predict(obs, deterministic=True)[0])


def test_config_falls_back_to_the_run_folder(trained, tmp_path):
    model, _ = trained["sb3_dqn"]
    model.save(tmp_path / "model.zip")  # no config member
    with pytest.raises(ValueError, match="no run config"):
        read_run_config(tmp_path / "model.zip")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(run_config("sb3_dqn", {"net_arch": [256]})))
    assert read_run_config(tmp_path / "model.zip")["learner"] == "sb3_dqn"
    rates = evaluate(tmp_path / "model.zip", trials=2, seed=0)["rates"]
    assert sum(rates.values()) == pytest.approx(1.0)


# ---------------------------------------------------------------------------- evaluating
def test_evaluate_is_reproducible_and_rates_sum_to_one(trained):
    path = trained["pcdqn"][1]
    first = evaluate(path, trials=8, seed=3)
    second = evaluate(path, trials=8, seed=3)
    assert first == second
    assert len(first["records"]) == 8
    assert set(first["rates"]) == {"arrived", "hit_mine", "collision", "timeout"}
    assert sum(first["rates"].values()) == pytest.approx(1.0)


def test_csv_and_gif_are_written(trained, tmp_path):
    out = evaluate(trained["pcdqn"][1], trials=4, seed=0, csv_path=tmp_path / "out" / "trials.csv",
                   gif_path=tmp_path / "out" / "run.gif")
    with open(tmp_path / "out" / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == TRIAL_COLUMNS
    assert len(rows) == 4
    assert [int(r["trial"]) for r in rows] == [r.index for r in out["records"]]
    assert [int(r["arrived"]) for r in rows] == [r.arrived for r in out["records"]]
    with Image.open(tmp_path / "out" / "run.gif") as gif:
        assert gif.format == "GIF" and getattr(gif, "n_frames", 1) > 1
        assert gif.size[0] == 8 * 24
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["run.gif", "trials.csv"]  # no temp files


# ---------------------------------------------------------------------------- security
class _TouchOnUnpickle:
    """Unpickling this creates ``marker``: a stand-in for arbitrary code in a crafted zip."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def test_crafted_pickle_is_never_run_without_trust(trained, tmp_path):
    src = trained["pcdqn"][1]
    marker = tmp_path / "pwned"
    with zipfile.ZipFile(src) as archive:
        data = json.loads(archive.read("data"))
    assert ":serialized:" in data["exploration_schedule"]
    data["exploration_schedule"][":serialized:"] = base64.b64encode(pickle.dumps(_TouchOnUnpickle(marker))).decode()
    crafted = rewrite_zip(src, tmp_path / "model.zip", {"data": json.dumps(data).encode()})

    result = evaluate(crafted, trials=3, seed=0)
    assert not marker.exists()
    assert sum(result["rates"].values()) == pytest.approx(1.0)
    assert result == evaluate(src, trials=3, seed=0)  # the same weights, the same trials

    load_policy(crafted, make_minefield_vec_env(seed=0, **ENV), trust=True)  # SB3's loader unpickles it
    assert marker.exists()


# ---------------------------------------------------------------------------- clear errors
def test_truncated_zip_is_refused(trained, tmp_path):
    raw = trained["pcdqn"][1].read_bytes()
    (tmp_path / "model.zip").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="not a zip file, or a corrupted one"):
        evaluate(tmp_path / "model.zip", trials=1, seed=0)


def test_non_zip_is_refused(tmp_path):
    (tmp_path / "model.zip").write_text("name: not a model\n")
    with pytest.raises(ValueError, match="not a zip file"):
        load_policy(tmp_path / "model.zip", make_minefield_vec_env(**ENV))


def test_zip_without_policy_is_refused(trained, tmp_path):
    path = rewrite_zip(trained["pcdqn"][1], tmp_path / "model.zip", drop=("policy.pth",))
    with pytest.raises(ValueError, match="not an SB3 model zip"):
        evaluate(path, trials=1, seed=0)


def test_config_with_other_n_agents_names_both_sizes(trained, tmp_path):
    src = trained["pcdqn"][1]
    config = run_config("pcdqn", {}, env={**ENV, "n_agents": 3})
    path = rewrite_zip(src, tmp_path / "model.zip", {CONFIG_MEMBER: yaml.safe_dump(config).encode()})
    with pytest.raises(ValueError, match=r"observation size mismatch.*size 32.*gives 33"):
        evaluate(path, trials=1, seed=0)
    with pytest.raises(ValueError, match=r"size 32.*gives 33"):
        evaluate(path, trials=1, seed=0, trust=True)


def test_env_other_than_the_config_is_refused(trained):
    env = make_minefield_vec_env(**{**ENV, "actions": "turn5"})
    with pytest.raises(ValueError, match=r"size 32 and 5 actions.*has 32 and 8"):
        load_policy(trained["pcdqn"][1], env)


def test_weights_that_do_not_fit_the_config_are_refused(trained, tmp_path):
    config = run_config("qrdqn", {"net_arch": [256], "n_quantiles": 7})
    path = rewrite_zip(trained["qrdqn"][1], tmp_path / "model.zip", {CONFIG_MEMBER: yaml.safe_dump(config).encode()})
    with pytest.raises(ValueError, match=r"model\.zip.*do not fit the qrdqn network"):
        evaluate(path, trials=1, seed=0)


def test_unknown_learner_is_refused(trained, tmp_path):
    config = run_config("ppo", {})
    path = rewrite_zip(trained["pcdqn"][1], tmp_path / "model.zip", {CONFIG_MEMBER: yaml.safe_dump(config).encode()})
    with pytest.raises(ValueError, match=r"sb3_pcdqn\.yaml: learner: must be one of .*got 'ppo'"):
        read_run_config(path)


def test_copy_keeps_working(trained, tmp_path):
    """A zip moved away from its run folder still evaluates: its config travels inside it."""
    shutil.copy(trained["sb3_dqn"][1], tmp_path / "elsewhere.zip")
    assert sum(evaluate(tmp_path / "elsewhere.zip", trials=2, seed=1)["rates"].values()) == pytest.approx(1.0)


# ---------------------------------------------------------------------------- what is read, and how
class _Recorder:
    """Wraps the unpicklers, the torch and SB3 loaders and zip member reads; records each call."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        import cloudpickle
        import torch
        from stable_baselines3.common import base_class, save_util

        self.calls: list[tuple[str, Any]] = []
        self.members: list[str] = []

        def record(owner: Any, name: str, describe=lambda *a, **k: None) -> None:
            original = getattr(owner, name)
            label = f"{owner.__name__.rpartition('.')[2]}.{name}"

            def wrapper(*args, **kwargs):
                self.calls.append((label, describe(*args, **kwargs)))
                return original(*args, **kwargs)

            monkeypatch.setattr(owner, name, wrapper)

        for owner, name in ((pickle, "loads"), (pickle, "load"), (cloudpickle, "loads"), (cloudpickle, "load"),
                            (save_util, "load_from_zip_file"), (base_class, "load_from_zip_file"),
                            (save_util, "json_to_data"), (yaml, "unsafe_load"), (yaml, "full_load")):
            record(owner, name)
        record(torch, "load", lambda *a, **k: k.get("weights_only"))
        record(yaml, "load", lambda stream, Loader, **k: Loader.__name__)
        load = base_class.BaseAlgorithm.__dict__["load"].__func__  # a classmethod: wrap its function

        def load_wrapper(cls, *args, **kwargs):
            self.calls.append(("BaseAlgorithm.load", cls.__name__))
            return load(cls, *args, **kwargs)

        monkeypatch.setattr(base_class.BaseAlgorithm, "load", classmethod(load_wrapper))

        class Unpickler(pickle.Unpickler):
            def load(inner):
                self.calls.append(("pickle.Unpickler.load", None))
                return super().load()

        monkeypatch.setattr(pickle, "Unpickler", Unpickler)
        original_open = zipfile.ZipFile.open

        def open_member(archive, name, *args, **kwargs):
            self.members.append(name.filename if isinstance(name, zipfile.ZipInfo) else name)
            return original_open(archive, name, *args, **kwargs)

        monkeypatch.setattr(zipfile.ZipFile, "open", open_member)

    def unpickling(self) -> list[tuple[str, Any]]:
        """Every call that can unpickle: all but torch.load(weights_only=True) and safe YAML loads."""
        return [(name, arg) for name, arg in self.calls
                if not (name == "torch.load" and arg is True) and not (name == "yaml.load" and arg == "SafeLoader")]


@pytest.mark.parametrize("key", ["pcdqn", "sb3_dqn", "qrdqn"])
def test_without_trust_nothing_is_unpickled_and_only_two_members_are_read(trained, monkeypatch, key):
    """The audit of evaluate.py, enforced: the config by yaml.safe_load, the weights by
    torch.load(weights_only=True); no pickle, cloudpickle or SB3 loader; data is never opened."""
    recorder = _Recorder(monkeypatch)
    rates = evaluate(trained[key][1], trials=2, seed=0)["rates"]
    assert sum(rates.values()) == pytest.approx(1.0)
    assert recorder.unpickling() == []
    assert ("torch.load", True) in recorder.calls and ("yaml.load", "SafeLoader") in recorder.calls
    assert set(recorder.members) == {CONFIG_MEMBER, "policy.pth"}


def test_the_recorder_sees_sb3s_unpickling_with_trust(trained, monkeypatch):
    """The control of the test above: with trust the same recorder sees the data member unpickled."""
    recorder = _Recorder(monkeypatch)
    evaluate(trained["pcdqn"][1], trials=2, seed=0, trust=True)
    names = {name for name, _ in recorder.unpickling()}
    assert {"BaseAlgorithm.load", "base_class.load_from_zip_file", "save_util.json_to_data",
            "cloudpickle.loads"} <= names
    assert "data" in recorder.members


# ---------------------------------------------------------------------------- hostile files
def zip_of(path: pathlib.Path, members: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> pathlib.Path:
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, raw in members.items():
            archive.writestr(name, raw)
    return path


def members_of(path: pathlib.Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def patch_central(raw: bytes, name: str, offset: int, fmt: str, value: int) -> bytes:
    """``raw`` (a zip) with one field of ``name``'s central directory record replaced (APPNOTE 4.3.12)."""
    out = bytearray(raw)
    at = out.find(b"PK\x01\x02")
    while at >= 0:
        length = struct.unpack_from("<H", out, at + 28)[0]
        if out[at + 46: at + 46 + length] == name.encode():
            struct.pack_into(fmt, out, at + offset, value)
            return bytes(out)
        at = out.find(b"PK\x01\x02", at + 4)
    raise AssertionError(f"{name} not in the central directory")


def torch_bytes(obj: Any) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def pcdqn_config(**changes: Any) -> dict:
    """The pcdqn model's run config with ``section__key=value`` (or ``section=value``) changes."""
    config = run_config("pcdqn", {})
    for key, value in changes.items():
        section, _, knob = key.partition("__")
        config[section] = {**config[section], knob: value} if knob else value
    return config


Build = Callable[[dict, pathlib.Path], pathlib.Path]  # (trained models, tmp folder) -> the file to evaluate


def model_with(config: dict | None = None, text: bytes | None = None, policy: Any = None,
               extra: dict[str, bytes] | None = None) -> Build:
    """The trained pcdqn zip with another config (a mapping or raw ``text``), ``policy.pth`` or more members.

    ``policy``: the raw bytes, or a function of the trained models giving them or an object to ``torch.save``."""
    def build(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
        members = members_of(trained["pcdqn"][1])
        if config is not None or text is not None:
            members[CONFIG_MEMBER] = text if text is not None else yaml.safe_dump(config).encode()
        if policy is not None:
            value = policy(trained) if callable(policy) else policy
            members["policy.pth"] = value if isinstance(value, bytes) else torch_bytes(value)
        return zip_of(tmp / "model.zip", {**members, **(extra or {})})
    return build


def patched(name: str, offset: int, fmt: str, value: int) -> Build:
    """The trained pcdqn zip with one field of a member's central directory record changed."""
    def build(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
        raw = model_with()(trained, tmp).read_bytes()
        (tmp / "model.zip").write_bytes(patch_central(raw, name, offset, fmt, value))
        return tmp / "model.zip"
    return build


def zip_holding(members: dict[str, bytes]) -> Build:
    return lambda trained, tmp: zip_of(tmp / "model.zip", members)


def raw_file(content: Callable[[dict], bytes]) -> Build:
    def build(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
        (tmp / "model.zip").write_bytes(content(trained))
        return tmp / "model.zip"
    return build


def other_package(cls_name: str, config: dict | None = None) -> Build:
    """A model of another class saved by plain ``model.save`` on the minefield env; ``config``: a config.yaml beside."""
    def build(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
        from stable_baselines3 import PPO

        cls, kwargs = {"PPO": (PPO, {"n_steps": 16, "batch_size": 16}), "DQN": (DQN, {}), "QRDQN": (QRDQN, {}),
                       "PCDQN": (PCDQN, {})}[cls_name]
        cls("MlpPolicy", make_minefield_vec_env(seed=0, **ENV), seed=0, **kwargs).save(tmp / "model.zip")
        if config is not None:
            (tmp / "config.yaml").write_text(yaml.safe_dump(config))
        return tmp / "model.zip"
    return build


def other_weights(key: str, learner: str) -> Build:
    """The trained ``key`` model's zip with a config that names ``learner``."""
    return lambda trained, tmp: rewrite_zip(trained[key][1], tmp / "model.zip",
                                            {CONFIG_MEMBER: yaml.safe_dump(run_config(learner, {})).encode()})


def lying_size(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
    """policy.pth: 4 MiB that deflate to a few KiB, declared as 100 bytes."""
    members = members_of(trained["pcdqn"][1])
    members["policy.pth"] += bytes(4 << 20)
    path = zip_of(tmp / "model.zip", members, compression=zipfile.ZIP_DEFLATED)
    path.write_bytes(patch_central(path.read_bytes(), "policy.pth", 24, "<L", 100))
    return path


def cut_after_policy(trained: dict) -> bytes:
    """The pcdqn zip cut where policy.pth's (stored) bytes end: torch's own archive is then last in the file."""
    path = trained["pcdqn"][1]
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("policy.pth")
        assert info.compress_type == zipfile.ZIP_STORED
        raw = path.read_bytes()
        return raw[: raw.index(archive.read(info)) + info.compress_size]


def a_folder(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
    shutil.copy(trained["pcdqn"][1], tmp / "model.zip")
    return tmp


def a_fifo(trained: dict, tmp: pathlib.Path) -> pathlib.Path:
    os.mkfifo(tmp / "model.zip")
    return tmp / "model.zip"


class _Touch:
    """Unpickling this creates the file named in ``_MARKER``: the payload of a crafted policy.pth."""

    def __reduce__(self):
        return (pathlib.Path.touch, (_MARKER[0],))


_MARKER: list[pathlib.Path] = []


def billion_laughs(levels: int = 9) -> bytes:
    """A run config whose learner is 9**9 references (small in memory as YAML builds it, huge as text)."""
    anchors = ["  a0: &a0 [lol]"] + [f"  a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels + 1)]
    body = yaml.safe_dump({k: v for k, v in pcdqn_config(learner="LEARNER").items() if k != "cell"})
    return ("cell:\n" + "\n".join(anchors) + "\n" + body.replace("LEARNER", f"*a{levels}")).encode()


def views_of_one_number(trained: dict) -> dict:
    """Weights named as pcdqn's, each a broadcast view (stride 0) of one stored number."""
    one = torch.zeros(1)
    return {"q_net.q_net.trunk.0.weight": one.expand(4096, 32), "q_net.q_net.trunk.2.weight": one.expand(4096, 4096),
            "q_net.q_net.value_advantage.weight": one.expand(9, 4096)}


# case: (how the file is made, a regex its one-line error matches)
HOSTILE: dict[str, tuple[Build, str]] = {
    # other packages, and models saved without their run config
    "sb3_ppo": (other_package("PPO"), r"no run config found: .*plain model\.save\(\).*--config FILE.*save_model$"),
    "sb3_dqn": (other_package("DQN"), r"no run config found"),
    "sb3_contrib_qrdqn": (other_package("QRDQN"), r"no run config found"),
    "pcdqn_plain_save": (other_package("PCDQN"), r"no run config found"),
    "config_beside_too_large": (other_package("PCDQN", {"name": "x" * (300 << 10)}),
                                r"config\.yaml: more than the 256 KiB a config file may take"),
    "ppo_with_a_pcdqn_config_beside": (other_package("PPO", run_config("pcdqn", {})),
                                       r"do not fit the pcdqn network.*actor-critic policy \(PPO, A2C\)"),
    "qrdqn_weights_pcdqn_config": (other_weights("qrdqn", "pcdqn"),
                                   r"do not fit the pcdqn network.*look like the weights of a qrdqn network"),
    "dqn_weights_qrdqn_config": (other_weights("sb3_dqn", "qrdqn"),
                                 r"do not fit the qrdqn network.*look like the weights of an sb3_dqn network"),
    # zips of something else
    "readme_only": (zip_holding({"README.md": b"# hello\n"}),
                    r"not an SB3 model zip \(no 'policy.pth' member; members: 'README.md'\)$"),
    "wheel": (zip_holding({"pkg/__init__.py": b"", "pkg-1.0.dist-info/METADATA": b"x",
                           "pkg-1.0.dist-info/RECORD": b""}),
              r"no 'policy.pth' member; members: 'pkg-1.0.dist-info/METADATA'"),
    "policy_pth_a_folder": (zip_holding({"policy.pth/": b"", "policy.pth/data.pkl": b"x", CONFIG_MEMBER: b"{}"}),
                            r"no 'policy.pth' member; members: 'policy.pth/'"),
    "parent_paths_only": (zip_holding({"../policy.pth": b"x", f"../{CONFIG_MEMBER}": b""}),
                          r"no 'policy.pth' member; members: '../policy.pth', '../sb3_pcdqn.yaml'\)"),
    # the config
    "config_a_list": (model_with(text=b"- pcdqn\n- env\n"), r"yaml: the run config must be a mapping, got list"),
    "config_a_string": (model_with(text=b"hello"), r"must be a mapping, got str"),
    "config_empty": (model_with(text=b""), r"must be a mapping, got NoneType"),
    "config_not_yaml": (model_with(text=b"env: {size: [8, }\n"), r"yaml: not valid YAML \(while parsing"),
    "config_not_utf8": (model_with(text=b"learner: \xff\xfe pcdqn\n"), r"not valid YAML \(unacceptable character"),
    "config_deeply_nested": (model_with(text=b"[" * 3_000), r"sb3_pcdqn\.yaml:1: nested more than 32 levels deep$"),
    "config_billion_laughs": (model_with(text=billion_laughs()),
                              r"sb3_pcdqn\.yaml:\d+: cell\.a\S*: the document expands to more than 100000 values"),
    "config_unknown_key": (model_with({**pcdqn_config(), "colour": "red"}),
                           r"unknown key\(s\) \['colour'\]; a run config holds name, run_id"),
    "config_unknown_learner": (model_with(pcdqn_config(learner="ppo")),
                               r"learner: must be one of pcdqn, sb3_dqn, qrdqn .*got 'ppo'"),
    "config_env_not_a_mapping": (model_with(pcdqn_config(env=[8, 2])),
                                 r"env: must be a mapping of minefield knobs, got \[8, 2\]"),
    "config_unknown_env_knob": (model_with(pcdqn_config(env__colour=3)),
                                r"env: not a valid minefield: unknown minefield knob.*colour"),
    "config_env_out_of_range": (model_with(pcdqn_config(env__size=-1)),
                                r"env: not a valid minefield: size must be an integer .*got -1"),
    "config_env_wrong_type": (model_with(pcdqn_config(env__sigma="much")),
                              r"env: not a valid minefield: sigma must be a number in \[0, 1\], got 'much'"),
    "config_env_value_a_list": (model_with(pcdqn_config(env__size=[8])),
                                r"env\.size: not a minefield knob value: \[8\]"),
    "config_env_knob_a_number": (model_with(text=yaml.safe_dump(pcdqn_config(env={1: 2})).encode()),
                                 r"env: knob names are strings, got 1"),
    "config_too_many_worlds": (model_with(pcdqn_config(train__n_worlds=300_000)),  # the schema's bound, or ours
                               r"train\.n_worlds: must be|env: 300000 worlds of 8x8 cells .* more than an evaluation"),
    "config_algo_unknown_key": (model_with(pcdqn_config(algo__learning_rat=0.1)),
                                r"algo\.learning_rat: unknown algo key; known: learning_rate"),
    "config_algo_bad_value": (model_with(pcdqn_config(algo__net_arch="wide")),
                              r"algo\.net_arch: must be a list .*got 'wide'"),
    "config_algo_other_learner": (model_with(pcdqn_config(learner="sb3_dqn", algo={"dueling": True})),
                                  r"algo\.dueling: does not apply to learner 'sb3_dqn'"),
    "config_policy_kwargs_other_key": (
        model_with(pcdqn_config(algo__policy_kwargs={"activation_fn": "tanh"})),
        r"algo\.policy_kwargs\.activation_fn: unknown network key; known: net_arch, dueling"),
    "config_train_unknown_key": (model_with(pcdqn_config(train__epochs=3)),
                                 r"train\.epochs: unknown train key; known: trials, interval, n_worlds"),
    "config_train_n_worlds_zero": (model_with(pcdqn_config(train__n_worlds=0)),
                                   r"train\.n_worlds: must be an integer .*got 0"),
    "config_declares_1_mib": (patched(CONFIG_MEMBER, 24, "<L", 1 << 20),
                              r"'sb3_pcdqn.yaml' holds 1048576 bytes uncompressed, more than the 256 KiB this reader"),
    # the weights
    "weights_other_n_agents": (model_with(pcdqn_config(env__n_agents=3)),
                               r"observation size mismatch: .* size 32 .* gives 33"),
    "weights_other_actions": (model_with(pcdqn_config(env__actions="turn5")),
                              r"do not fit the pcdqn network .*5 actions\): q_net\.q_net\.value_advantage\.weight: "
                              r"saved \(9, 256\), built \(6, 256\)"),
    "weights_other_net_arch": (model_with(pcdqn_config(algo__net_arch=[64])),
                               r"do not fit the pcdqn network .*saved \(256, 32\), built \(64, 32\)"),
    "weights_far_fewer_than_configured": (model_with(pcdqn_config(algo__net_arch=[4096] * 3)),
                                          r"at least 3\d{7} weights in 4 layers, 'policy.pth' holds 2\d{4} numbers"),
    "weights_views_of_one_number": (model_with(pcdqn_config(algo__net_arch=[4096, 4096]), policy=views_of_one_number),
                                    r"at least \d+ weights in 3 layers, 'policy.pth' holds 1 numbers in 3 matrices"),
    "weights_integers": (model_with(policy=lambda t: {k: v.long() for k, v in t["pcdqn"][0].policy.state_dict().items()
                                                      }),
                         r"q_net\.q_net\.trunk\.0\.weight: saved torch\.int64, built torch\.float32"),
    "policy_text": (model_with(policy=b"hello"), r"'policy.pth' is not a PyTorch file, or a damaged one"),
    "policy_empty": (model_with(policy=b""), r"'policy.pth' is not a PyTorch file, .*EOFError"),
    "policy_a_list": (model_with(policy=lambda t: [1, 2]), r"does not hold a state dict of tensors \(it holds list\)"),
    "policy_not_tensors": (model_with(policy=lambda t: {"w": 1.0}), r"a state dict of dense tensors \('w': float\)"),
    "policy_sparse": (model_with(policy=lambda t: {"w": torch.eye(3).to_sparse()}),
                      r"a state dict of dense tensors \('w': Tensor\)"),
    "policy_pickled_object": (model_with(policy=lambda t: {"w": _Touch()}),
                              r"'policy.pth' is not a plain tensor file: torch.load\(weights_only=True\) refused it "
                              r"\(Unsupported global: .*\); it holds Python objects .*\(--trust\) refuses it too$"),
    "policy_plain_pickle": (model_with(policy=lambda t: pickle.dumps({"w": _Touch()})),
                            r"'policy.pth' is not a PyTorch file, or a damaged one \(Unsupported operand"),
    "policy_declares_2_gib": (patched("policy.pth", 24, "<L", 2 << 30),
                              r"'policy.pth' holds 2147483648 bytes uncompressed, more than the 1220752 bytes that "
                              r"the config's pcdqn network can fill \(21522 weights and biases, online and target, at "
                              r"8 bytes each, plus 1 MiB\): the config does not describe these weights"),
    "policy_declares_more_than_its_network": (patched("policy.pth", 24, "<L", 1220753),
                                              r"'policy.pth' holds 1220753 bytes uncompressed, more than the 1220752"),
    "policy_larger_than_its_network": (model_with(pcdqn_config(algo__net_arch=[4]),
                                                  policy=lambda t: {"w": torch.zeros(1 << 19, dtype=torch.float64)}),
                                       r"'policy.pth' holds \d{7} bytes uncompressed, more than the 10\d{5} bytes that "
                                       r"the config's pcdqn network can fill \(\d+ weights"),
    "weights_nan": (model_with(policy=lambda t: {k: v.clone().fill_(float("nan")) if k.endswith("0.bias") else v
                                                 for k, v in t["pcdqn"][0].policy.state_dict().items()}),
                    r"'policy.pth' holds non-finite weights: 256 of the 256 numbers of 'q_net.q_net.trunk.0.bias' are "
                    r"NaN or infinite \(the run diverged, or the file is damaged\); there is no policy to evaluate$"),
    "weights_infinite": (model_with(policy=lambda t: {k: v.clone().index_fill_(0, torch.tensor([3]), float("-inf"))
                                                      if k.endswith("value_advantage.weight") else v
                                                      for k, v in t["pcdqn"][0].policy.state_dict().items()}),
                         r"holds non-finite weights: 256 of the 2304 numbers of 'q_net.q_net.value_advantage.weight'"),
    "policy_declares_less_than_it_holds": (lying_size, r"'policy.pth' is damaged or unreadable \(BadZipFile: Bad CRC"),
    "policy_encrypted": (patched("policy.pth", 8, "<H", 1),
                         r"'policy.pth' is damaged or unreadable \(RuntimeError: .*encrypted"),
    "policy_unknown_compression": (patched("policy.pth", 10, "<H", 99),
                                   r"damaged or unreadable \(NotImplementedError: That compression method"),
    # not a zip at all
    "empty_file": (raw_file(lambda t: b""), r"empty file \(0 bytes\)"),
    "truncated_to_the_torch_archive": (raw_file(cut_after_policy),
                                       r"not a zip file, or a corrupted one \(.*at byte \d+: the file is truncated"),
    "a_folder": (a_folder, r": is a folder, not a model zip; did you mean .*model\.zip\?$"),
    "a_fifo": (a_fifo, r"not a regular file"),
    "missing": (lambda trained, tmp: tmp / "nothing.zip", r"nothing\.zip: no such file$"),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_file_gives_one_clear_line(trained, tmp_path, case):
    build, expected = HOSTILE[case]
    _MARKER[:] = [tmp_path / "pwned"]
    path = build(trained, tmp_path)
    for trust in (False, True):
        with pytest.raises((ValueError, FileNotFoundError)) as error:
            evaluate(path, trials=1, seed=0, trust=trust)
        message = str(error.value)
        assert re.search(expected, message), message
        assert "\n" not in message and len(message) < 700, message
        assert str(path) in message or str(path.parent / "config.yaml") in message, message
        assert not _MARKER[0].exists()  # a pickled payload never ran, with or without trust


def test_an_evaluation_env_beyond_the_limits_is_refused_before_it_is_built(trained):
    with pytest.raises(ValueError, match=r"sb3_pcdqn\.yaml: env: 300000 worlds of 8x8 cells and 2 agents make "
                                         r"19200000 cells and 600000 agents, more than an evaluation builds"):
        evaluate(trained["pcdqn"][1], trials=1, seed=0, n_worlds=300_000)


def test_members_with_parent_paths_are_never_extracted(trained, tmp_path):
    """Members are read into memory by name, never written out: a ``../x`` member is just ignored."""
    (tmp_path / "run").mkdir()
    path = model_with(extra={"../evil": b"x"})(trained, tmp_path / "run")
    assert "../evil" in members_of(path)
    assert sum(evaluate(path, trials=2, seed=0)["rates"].values()) == pytest.approx(1.0)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["model.zip", "run"]


def test_a_field_of_another_size_takes_the_same_weights(trained, tmp_path):
    """Observations do not depend on the field's size: weights trained on 8x8 play a 12x12 field."""
    path = model_with(pcdqn_config(env__size=12, env__n_mines=8))(trained, tmp_path)
    assert sum(evaluate(path, trials=2, seed=0)["rates"].values()) == pytest.approx(1.0)


def test_a_plain_save_evaluates_with_the_run_config_beside_it(trained, tmp_path):
    path = other_package("PCDQN", run_config("pcdqn", {"net_arch": [64]}))(trained, tmp_path)
    with pytest.raises(ValueError, match=r"do not fit the pcdqn network built from .*config\.yaml"):  # [256] was saved
        evaluate(path, trials=1, seed=0)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(run_config("pcdqn", {})))
    assert sum(evaluate(path, trials=2, seed=0)["rates"].values()) == pytest.approx(1.0)


# ---------------------------------------------------------------------------- a config given by path
def records_of(result: dict) -> list[tuple]:
    return [(r.index, r.world, r.steps, r.outcomes, r.team_return) for r in result["records"]]


@pytest.fixture(scope="module")
def plain(trained, tmp_path_factory) -> dict[str, Any]:
    """The trained pcdqn model saved by plain ``PCDQN.save()`` (no config in it or beside it), its run config and
    a grid file describing the same run, each in a folder of its own; and the runner-written zip's evaluation."""
    root = tmp_path_factory.mktemp("plain")
    model, runner_zip = trained["pcdqn"]
    for name in ("models", "run", "grids"):
        (root / name).mkdir()
    model.save(root / "models" / "x.zip")
    (root / "run" / "config.yaml").write_text(yaml.safe_dump(run_config("pcdqn", {})))
    grid = {"name": "g", "env": ENV, "algo": COMMON, "train": {"trials": 20, "interval": 10, "n_worlds": 2},
            "variants": {"pcdqn": {}, "ablation": {"env": {"pheromone": False}}}, "grid": {"seed": [0, 1, 2]}}
    (root / "grids" / "grid.yaml").write_text(yaml.safe_dump(grid, sort_keys=False))
    return {"zip": root / "models" / "x.zip", "run": root / "run" / "config.yaml", "grid": root / "grids" / "grid.yaml",
            "root": root, "expected": evaluate(runner_zip, trials=10, seed=3), "runner_zip": runner_zip}


def write_grid(path: pathlib.Path, **sections: Any) -> pathlib.Path:
    grid = {"name": "g", "env": ENV, "algo": COMMON, "train": {"n_worlds": 2}, **sections}
    path.write_text(yaml.safe_dump(grid, sort_keys=False))
    return path


def test_a_pcdqn_save_zip_without_config_names_the_option(plain):
    with zipfile.ZipFile(plain["zip"]) as archive:
        assert CONFIG_MEMBER not in archive.namelist()
    for call in (lambda: evaluate(plain["zip"], trials=1, seed=0), lambda: evaluate(plain["zip"], 1, 0, trust=True),
                 lambda: read_run_config(plain["zip"])):
        with pytest.raises(ValueError, match=r"x\.zip: no run config found: .*pass the config with --config FILE") as e:
            call()
        assert "\n" not in str(e.value)


def test_a_pcdqn_save_zip_evaluates_with_a_run_config(plain):
    result = evaluate(plain["zip"], trials=10, seed=3, config=plain["run"])
    assert records_of(result) == records_of(plain["expected"]) and result["rates"] == plain["expected"]["rates"]
    assert read_run_config(plain["zip"], config=plain["run"]) == run_config("pcdqn", {})


def test_a_pcdqn_save_zip_evaluates_with_a_grid_file(plain):
    result = evaluate(plain["zip"], trials=10, seed=3, config=plain["grid"])  # the first variant: pcdqn
    assert records_of(result) == records_of(plain["expected"]) and result["rates"] == plain["expected"]["rates"]
    assert records_of(evaluate(plain["zip"], trials=10, seed=3, config=plain["grid"], variant="pcdqn")) == \
        records_of(plain["expected"])
    config = read_run_config(plain["zip"], config=plain["grid"], variant="ablation")
    assert config["env"]["pheromone"] is False and config["cell"] == {"variant": "ablation"}
    ablation = evaluate(plain["zip"], trials=10, seed=3, config=plain["grid"], variant="ablation")
    assert records_of(ablation) != records_of(plain["expected"])  # the variant's env, not the first one's
    with pytest.raises(ValueError, match=r"grid\.yaml: no variant 'd3qn' in the grid; its variants: pcdqn, ablation$"):
        evaluate(plain["zip"], trials=1, seed=0, config=plain["grid"], variant="d3qn")


def test_the_given_config_wins_over_the_zips_own_and_nothing_is_unpickled(plain, monkeypatch, tmp_path):
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(run_config("pcdqn", {}, env={**ENV, "max_steps": 3})))
    recorder = _Recorder(monkeypatch)
    result = evaluate(plain["runner_zip"], trials=6, seed=3, config=tmp_path / "config.yaml")
    assert max(r.steps for r in result["records"]) <= 3  # the given config's env, not the member's (20)
    assert recorder.unpickling() == []
    assert recorder.members == ["policy.pth"]  # the zip's sb3_pcdqn.yaml is not even opened


def test_a_given_config_with_trust_loads_through_pcdqn_load(trained, plain, monkeypatch):
    recorder = _Recorder(monkeypatch)
    result = evaluate(plain["zip"], trials=10, seed=3, config=plain["run"], trust=True)
    assert ("BaseAlgorithm.load", "PCDQN") in recorder.calls
    assert records_of(result) == records_of(plain["expected"])
    env, obs = make_minefield_vec_env(seed=1, **ENV), observation_batch(2)
    actions, _ = load_policy(plain["zip"], env, trust=True, config=plain["grid"]).predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, trained["pcdqn"][0].predict(obs, deterministic=True)[0])


def test_a_grid_naming_several_cells_is_refused_in_one_line(plain, tmp_path):
    path = write_grid(tmp_path / "grid.yaml", grid={"env.n_mines": [2, 3], "seed": [0, 1]})
    with pytest.raises(ValueError) as error:
        evaluate(plain["zip"], trials=1, seed=0, config=path)
    message = str(error.value)
    assert re.fullmatch(rf"{re.escape(str(path))}: variant 'pcdqn' names 2 cells of the grid \(env\.n_mines=2; "
                        r"env\.n_mines=3\); "
                        r"evaluation takes the config of one: .*", message), message
    assert "\n" not in message
    many = write_grid(tmp_path / "many.yaml", grid={"env.n_mines": list(range(7))})
    with pytest.raises(ValueError, match=r"names 7 cells of the grid \(env\.n_mines=0; env\.n_mines=1; "
                                         r"env\.n_mines=2; env\.n_mines=3; and 3 more\)"):
        evaluate(plain["zip"], trials=1, seed=0, config=many)


def test_a_grid_whose_network_does_not_fit_the_weights_is_refused(plain, tmp_path):
    path = write_grid(tmp_path / "grid.yaml", algo={**COMMON, "net_arch": [64]})
    with pytest.raises(ValueError, match=r"x\.zip: the saved weights do not fit the pcdqn network built from "
                                         r".*grid\.yaml \(variant pcdqn\) .*saved \(256, 32\), built \(64, 32\)"):
        evaluate(plain["zip"], trials=1, seed=0, config=path)


def a_fifo_config(tmp: pathlib.Path) -> pathlib.Path:
    os.mkfifo(tmp / "config.yaml")
    return tmp / "config.yaml"


def config_text(text: str | bytes) -> Callable[[pathlib.Path], pathlib.Path]:
    def build(tmp: pathlib.Path) -> pathlib.Path:
        (tmp / "config.yaml").write_bytes(text.encode() if isinstance(text, str) else text)
        return tmp / "config.yaml"
    return build


ALGO_FLOATS = ("tau", "gamma", "exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
# case: (how the config file is made, a regex its one-line error matches)
HOSTILE_CONFIGS: dict[str, tuple[Callable[[pathlib.Path], pathlib.Path], str]] = {
    "missing": (lambda tmp: tmp / "nothing.yaml", r"nothing\.yaml: no such file$"),
    "a_folder": (lambda tmp: tmp, r": is a folder, not a config file$"),
    "a_fifo": (a_fifo_config, r"config\.yaml: not a regular file, so not a config file$"),
    "too_large": (config_text("name: x\n" + "#" * (300 << 10)), r"config\.yaml: more than the 256 KiB a config file"),
    "not_yaml": (config_text("env: {size: [8, }\n"), r"config\.yaml: not valid YAML"),
    "a_list": (config_text("- pcdqn\n"), r"config\.yaml: a config must be a mapping .*got list$"),
    "run_config_bad_learner": (config_text(yaml.safe_dump(run_config("ppo", {}))),
                               r"config\.yaml: learner: must be one of pcdqn"),
    "grid_unknown_key": (config_text("name: g\ncolour: red\n"), r"config\.yaml:2: colour: unknown key"),
    "grid_too_many_runs": (config_text(yaml.safe_dump({"env": ENV, "grid": {"seed": list(range(200)),
                                                                            "env.n_mines": list(range(60))}})),
                           r"config\.yaml: the grid names 12000 runs, more than the 10000"),
    "grid_exponential_runs": (config_text(yaml.safe_dump({"env": ENV, "grid": {f"env.{k}": [0.1, 0.2] for k in (
        "sigma", "lambda_", "beta", "evaporation", "diffusion", "c", "turn_penalty", "stop_penalty", "potential_gamma",
        "gauss_b", "gauss_a", "eps_0")} | {f"algo.{k}": [0.1, 0.2] for k in ALGO_FLOATS}})),  # 2**17 runs: minutes
                              r"config\.yaml: the grid names 131072 runs, more than the 10000"),
}


@pytest.mark.parametrize("case", list(HOSTILE_CONFIGS))
def test_a_hostile_config_file_gives_one_clear_line_quickly(plain, tmp_path, case):
    from cli_helpers import time_limit

    build, expected = HOSTILE_CONFIGS[case]
    path = build(tmp_path)
    for call in (lambda: evaluate(plain["zip"], trials=1, seed=0, config=path),
                 lambda: read_run_config(plain["zip"], config=path)):
        with time_limit(10), pytest.raises((ValueError, FileNotFoundError)) as error:
            call()
        message = str(error.value)
        assert re.search(expected, message), message
        assert "\n" not in message and len(message) < 700 and str(path) in message, message


def test_variant_goes_with_a_grid_file(plain):
    with pytest.raises(ValueError, match=r"^variant 'pcdqn' picks a variant of a grid file given as the config"):
        evaluate(plain["zip"], trials=1, seed=0, variant="pcdqn")
    with pytest.raises(ValueError, match=r"config\.yaml: a run config .*of variant 'pcdqn': variant 'ablation' picks"):
        evaluate(plain["zip"], trials=1, seed=0, config=plain["run"], variant="ablation")
    assert records_of(evaluate(plain["zip"], trials=10, seed=3, config=plain["run"], variant="pcdqn")) == \
        records_of(plain["expected"])


def test_cli_evaluates_a_pcdqn_save_zip_with_config(plain, tmp_path):
    from cli_helpers import CLI

    shutil.copy(plain["zip"], tmp_path / "x.zip")
    shutil.copy(plain["run"], tmp_path / "config-of-x.yaml")
    shutil.copy(plain["grid"], tmp_path / "grid.yaml")
    runs = {}
    for name, extra in {"none": [], "run": ["--config", "config-of-x.yaml"],
                        "grid": ["--config", "grid.yaml", "--variant", "pcdqn"]}.items():
        runs[name] = subprocess.run([*CLI, "evaluate", "x.zip", "--trials", "10", "--seed", "3", *extra,
                                     *(["--csv", f"{name}.csv"] if extra else [])],
                                    cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert runs["none"].returncode == 2 and runs["none"].stdout == "", runs["none"]
    lines = runs["none"].stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sb3-pcdqn evaluate: error: x.zip: no run config found"), lines
    assert "--config FILE" in lines[0]
    expected = [f"  {name:<10} {rate:7.2%}" for name, rate in plain["expected"]["rates"].items()]
    for name in ("run", "grid"):
        assert runs[name].returncode == 0, runs[name].stderr
        assert runs[name].stdout.splitlines()[1:] == expected
        with open(tmp_path / f"{name}.csv", newline="") as f:
            assert [int(r["trial"]) for r in csv.DictReader(f)] == list(range(10))


# ---------------------------------------------------------------------------- bounds
def test_a_config_beyond_max_steps_is_refused_at_once(trained, tmp_path):
    from cli_helpers import time_limit

    path = model_with(pcdqn_config(env__max_steps=1_000_000_000))(trained, tmp_path)
    for trust in (False, True):
        with time_limit(5), pytest.raises(ValueError) as error:
            evaluate(path, trials=5, seed=0, trust=trust, csv_path=tmp_path / "t.csv", gif_path=tmp_path / "t.gif")
        message = str(error.value)
        assert message.startswith(f"{path}:{CONFIG_MEMBER}: env: not a valid minefield: max_steps must be an integer "
                                  "in [1, 10000], got 1000000000"), message
        assert "\n" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]


def test_cli_refuses_a_config_beyond_max_steps(trained, tmp_path):
    from cli_helpers import CLI

    model_with(pcdqn_config(env__max_steps=1_000_000_000))(trained, tmp_path)
    proc = subprocess.run([*CLI, "evaluate", "model.zip", "--trials", "5", "--csv", "out/t.csv", "--gif", "out/t.gif"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == "" and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert lines == [f"sb3-pcdqn evaluate: error: model.zip:{CONFIG_MEMBER}: env: not a valid minefield: max_steps "
                     "must be an integer in [1, 10000], got 1000000000"], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.zip"]


def test_a_config_at_max_steps_evaluates(trained, tmp_path):
    path = model_with(pcdqn_config(env__max_steps=10_000))(trained, tmp_path)
    assert sum(evaluate(path, trials=1, seed=0, n_worlds=1)["rates"].values()) == pytest.approx(1.0)


def test_a_step_that_senses_too_many_cells_is_refused_before_the_env_is_built(trained, tmp_path, monkeypatch):
    from cli_helpers import time_limit

    import sb3_pcdqn.experiments.evaluation.evaluate as module

    built: list[dict] = []
    monkeypatch.setattr(module, "make_minefield_vec_env",
                        lambda *a, **k: built.append(k) or make_minefield_vec_env(*a, **k))
    path = model_with(pcdqn_config(env__sense_range=200, train__n_worlds=100))(trained, tmp_path)
    with time_limit(5), pytest.raises(ValueError, match=r"sb3_pcdqn\.yaml: env: 200 agents \(100 worlds of 2\) each "
                                                       r"sensing 127229 cells a step \(8 sonar rays and the attractor "
                                                       r"disc of sense_range 200\) .*more than an evaluation senses"):
        evaluate(path, trials=1, seed=0)
    assert built == []
    assert sum(evaluate(path, trials=1, seed=0, n_worlds=2)["rates"].values()) == pytest.approx(1.0)
    assert len(built) == 1


@pytest.fixture(scope="module")
def wide(tmp_path_factory) -> pathlib.Path:
    """An untrained pcdqn of net_arch [1024, 1024], saved as the runner does (its weights fit its config)."""
    algo = {"net_arch": [1024, 1024]}
    model = PCDQN("MlpPolicy", make_minefield_vec_env(seed=0, **ENV), seed=0, policy_kwargs=algo, **COMMON)
    return save_like_runner(model, tmp_path_factory.mktemp("wide") / "model.zip", run_config("pcdqn", algo))


def test_a_step_through_too_large_a_network_is_refused_before_the_env_is_built(wide):
    from cli_helpers import time_limit

    with time_limit(5), pytest.raises(ValueError, match=r"sb3_pcdqn\.yaml: algo: one step of 16384 agents \(8192 "
                                                       r"worlds of 2\) through the pcdqn network .*1024, 1024.* "
                                                       r"takes 17\d{9} multiply-adds .*more than an evaluation"):
        evaluate(wide, trials=1, seed=0, n_worlds=8192)
    assert sum(evaluate(wide, trials=2, seed=0)["rates"].values()) == pytest.approx(1.0)


# ---------------------------------------------------------------------------- the GIF shows the CSV's trials
def test_the_gif_draws_the_csvs_trials_with_their_numbers(trained, tmp_path, monkeypatch):
    from PIL import ImageDraw

    captions: list[str] = []
    text = ImageDraw.ImageDraw.text
    monkeypatch.setattr(ImageDraw.ImageDraw, "text", lambda self, xy, t, *a, **k: captions.append(t) or text(
        self, xy, t, *a, **k))
    out = evaluate(trained["pcdqn"][1], trials=7, seed=5, csv_path=tmp_path / "t.csv", gif_path=tmp_path / "t.gif")
    with open(tmp_path / "t.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    by_trial = {int(r["trial"]): r for r in rows}
    records = {r.index: r for r in out["records"]}
    assert len(out["gif"]) == 3 and {d["world"] for d in out["gif"]} == {0}
    assert [d["trial"] for d in out["gif"]] == [int(r["trial"]) for r in rows if r["world"] == "0"][:3]
    for drawn in out["gif"]:
        row, record = by_trial[drawn["trial"]], records[drawn["trial"]]
        assert drawn["outcomes"] == record.outcomes
        assert [int(row[o]) for o in OUTCOMES] == [drawn["outcomes"].count(o) for o in OUTCOMES]
    assert [d["trial"] for d in out["gif"]] != [0, 1, 2]  # world 1 finished trials among them: numbers differ
    # one frame per step of each drawn trial and one for its start, captioned with the CSV's number and the world
    steps = [int(by_trial[d["trial"]]["steps"]) for d in out["gif"]]
    expected = [f"trial {d['trial']}  world 0  step {s}" for d, n in zip(out["gif"], steps) for s in range(n + 1)]
    assert captions == expected
    with Image.open(tmp_path / "t.gif") as gif:
        assert gif.n_frames == sum(steps) + len(steps)


def test_the_gif_draws_the_first_finished_trials_world_when_world_0_has_none(trained, tmp_path):
    first = {}
    for seed in range(30):
        record = evaluate(trained["pcdqn"][1], trials=1, seed=seed, n_worlds=8)["records"][0]
        first.setdefault(record.world != 0, (seed, record))
    assert True in first, first  # some seed ends a trial of another world first
    seed, record = first[True]
    out = evaluate(trained["pcdqn"][1], trials=1, seed=seed, n_worlds=8, gif_path=tmp_path / "t.gif")
    assert out["gif"] == [{"trial": 0, "world": record.world, "outcomes": record.outcomes}]


def test_a_large_field_gif_stays_small(trained, tmp_path):
    path = model_with(pcdqn_config(env__size=256, env__n_mines=500, env__max_steps=200, train__n_worlds=1))(
        trained, tmp_path)
    out = evaluate(path, trials=1, seed=0, gif_path=tmp_path / "t.gif")
    with Image.open(tmp_path / "t.gif") as gif:
        assert gif.size == (1024, 1024 + 14)
        assert gif.n_frames <= (1 << 26) // (1024 * 1038)
    assert len(out["gif"]) <= 1
