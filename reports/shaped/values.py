"""Learned values against earned returns: ``python reports/shaped/values.py RUN_DIR [RUN_DIR ...]``.

For each run folder (its ``model.zip`` read without unpickling, its ``config.yaml`` for the env and
gamma), 50 greedy trials on its own env config, seed 321: the mean over agents of max_a Q(s_0, a) at
each trial's first observation, against the mean discounted return (the learner's gamma) each agent
collected from s_0 until it left the field. A time-out ends the sum, although the learner bootstraps
from it, so the return misses the tail after a time-out; that tail cannot be worth more than an
arrival (+1 at most, with the shaped form's potential).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch as th

from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.experiments.evaluation.evaluate import load_policy, read_run_config

TRIALS, SEED = 50, 321


def main(paths: list[str]) -> None:
    print("| run | outcomes of the greedy trials (arrived / mine / collision / time-out) | mean max_a Q(s_0, a) "
          "| mean discounted return from s_0 |")
    print("|---|---|---:|---:|")
    for path in paths:
        zip_path = Path(path) / "model.zip"
        config = read_run_config(zip_path)
        gamma = float(config.get("algo", {}).get("gamma", 0.99))
        env = make_minefield_vec_env(n_worlds=1, seed=SEED, **config["env"])
        policy = load_policy(zip_path, env)
        obs, n = env.reset(), env.num_envs
        values: list[float] = []
        returns: list[float] = []
        outcomes = {"arrived": 0, "hit_mine": 0, "collision": 0, "timeout": 0}
        for _ in range(TRIALS):
            with th.no_grad():
                values += policy.q_net(th.as_tensor(obs)).max(dim=1).values.tolist()
            ret, discount, alive, ended = np.zeros(n), np.ones(n), np.ones(n, dtype=bool), False
            while not ended:
                actions, _ = policy.predict(obs, deterministic=True)
                obs, rewards, _, infos = env.step(actions)
                ret += np.where(alive, discount * rewards, 0.0)
                discount *= gamma
                for k, info in enumerate(infos):
                    if info.get("outcome"):
                        alive[k] = False
                        outcomes[info["outcome"]] += 1
                    ended |= "trial" in info
            returns += ret.tolist()
        total = sum(outcomes.values())
        shares = " / ".join(f"{100 * v / total:.1f}" for v in outcomes.values())
        print(f"| {path} | {shares} | {np.mean(values):.3f} | {np.mean(returns):.3f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
