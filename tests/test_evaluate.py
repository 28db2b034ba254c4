"""Evaluation of saved models: safe loading from weights + YAML config, reproducible trials, CSV and GIF."""

from __future__ import annotations

import base64
import csv
import json
import pathlib
import pickle
import shutil
import zipfile
from typing import Any

import numpy as np
import pytest
import yaml
from PIL import Image
from sb3_contrib import QRDQN
from stable_baselines3 import DQN

from sb3_pcdqn import PCDQN, make_minefield_vec_env
from sb3_pcdqn.experiments.evaluate import (
    evaluate,
    load_policy,
    read_run_config,
)
from sb3_pcdqn.experiments.runner import CONFIG_MEMBER, TRIAL_COLUMNS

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
    assert [int(r["trial"]) for r in rows] == [r["index"] for r in out["records"]]
    assert [int(r["arrived"]) for r in rows] == [r["arrived"] for r in out["records"]]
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
    with pytest.raises(ValueError, match="'learner' must be one of"):
        read_run_config(path)


def test_copy_keeps_working(trained, tmp_path):
    """A zip moved away from its run folder still evaluates: its config travels inside it."""
    shutil.copy(trained["sb3_dqn"][1], tmp_path / "elsewhere.zip")
    assert sum(evaluate(tmp_path / "elsewhere.zip", trials=2, seed=1)["rates"].values()) == pytest.approx(1.0)
