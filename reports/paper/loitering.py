"""Where the agents of a trained model spend their steps: ``python reports/paper/loitering.py ZIP [ZIP ...]``.

For each model zip (read without unpickling), 400 greedy trials on its own env config, seed 1000:
the four outcome rates; the share of agent-steps that hold an attractor and the mean attractor
reward beta / max(1, d) those steps would earn; and, for the agents that time out, the share of
their steps spent within 2 cells (Chebyshev) of their target, their mean final distance and the
attractor reward per step they earned.
"""

from __future__ import annotations

import sys

import numpy as np

from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.experiments.evaluation.evaluate import load_policy, read_run_config


def main(paths: list[str]) -> None:
    print("| model | success | hit mine | collision | timeout | steps with attractor | attractor reward/step "
          "| timed-out agents: steps within 2 cells of target | their final distance | their attractor reward/step |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for path in paths:
        config = read_run_config(path)
        env_cfg = config["env"]
        env = make_minefield_vec_env(n_worlds=1, seed=1000, **env_cfg)
        policy = load_policy(path, env)
        n, size, reach, beta = env_cfg["n_agents"], env_cfg["size"], env_cfg["sense_range"], env_cfg["beta"]
        obs = env.reset()
        outcomes = {"arrived": 0, "hit_mine": 0, "collision": 0, "timeout": 0}
        held, reward, steps = 0, 0.0, 0
        trace: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        near, total, final, earned = 0, 0, [], 0.0
        trials = 0
        while trials < 400:
            active = np.abs(obs).sum(axis=1) > 0
            dist = np.max(np.abs(obs[:, 16:18]) * (size - 1), axis=1).round()
            has = obs[:, 21] > 0.5
            d_att = np.hypot(*(obs[:, 18:20] * reach).T)
            steps += int(active.sum())
            held += int((has & active).sum())
            gain = np.where(has & active, beta / np.maximum(1.0, d_att), 0.0)
            reward += float(gain.sum())
            for k in np.nonzero(active)[0]:
                trace[k].append((float(dist[k]), float(gain[k])))
            actions, _ = policy.predict(obs, deterministic=True)
            obs, _, _, infos = env.step(actions)
            record = infos[0].get("trial")
            if record is not None:
                trials += 1
                for key in outcomes:
                    outcomes[key] += record[key]
                timed_out = [k for k in range(n) if record["outcomes"][k] == "timeout"]
                for k in timed_out:
                    near += sum(1 for d, _ in trace[k] if d <= 2)
                    total += len(trace[k])
                    final.append(trace[k][-1][0])
                    earned += sum(g for _, g in trace[k])
                trace = [[] for _ in range(n)]
        agents = 400 * n
        rates = [outcomes[key] / agents for key in ("arrived", "hit_mine", "collision", "timeout")]
        print(f"| {path} | " + " | ".join(f"{100 * r:.1f}%" for r in rates)
              + f" | {100 * held / steps:.1f}% | {reward / steps:.3f} | "
              + (f"{100 * near / total:.1f}% | {np.mean(final):.2f} | {earned / total:.3f} |" if total
                 else "- | - | - |"))


if __name__ == "__main__":
    main(sys.argv[1:])
