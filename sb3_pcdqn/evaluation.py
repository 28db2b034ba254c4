"""Greedy evaluation of a policy on the minefield VecEnv, counted in trials."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv


class _Predictor(Protocol):
    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]: ...


def run_trials(model: _Predictor, env: MinefieldVecEnv, n_trials: int, deterministic: bool = True,
               seed: int | None = None) -> list[dict[str, Any]]:
    """Run ``model`` on ``env`` until ``n_trials`` trials have finished; their records in finishing order.

    ``seed`` (if given) reseeds the env first, so the same seed replays the same trials.
    """
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    obs = np.asarray(env.reset(seed=seed) if seed is not None else env.reset())
    records: list[dict[str, Any]] = []
    n = env.n_agents
    while len(records) < n_trials:
        actions, _ = model.predict(obs, deterministic=deterministic)
        step_obs, _, _, infos = env.step(actions)
        obs = np.asarray(step_obs)
        for w in range(env.n_worlds):
            record = infos[w * n].get("trial")
            if record is not None:
                records.append(record)
    return records[:n_trials]


def outcome_rates(records: list[dict[str, Any]]) -> dict[str, float]:
    """The four outcome rates (each outcome's share of all agents) over trial records."""
    counts = {name: sum(r[name] for r in records) for name in OUTCOMES}
    total = sum(counts.values())
    return {name: counts[name] / total for name in OUTCOMES}
