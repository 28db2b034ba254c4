"""The scripted policy's outcome shares on the four tasks of docs/baselines.md, for one layout seed.

Run from the repository root: ``python reports/scripted/measure.py --seed 2000 > reports/scripted/seed_2000.md``
(seed 2000 is the one its weights were set on; no shipped grid uses it). Each task plays 2000 trials in
16 worlds of ``make_minefield_vec_env(n_worlds=16, seed=SEED, ...)``.
"""

from __future__ import annotations

import argparse

from sb3_pcdqn.baselines.scripted_policy import ObservationLayout, scripted_actions
from sb3_pcdqn.envs.records import finished_trials
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

FIELD = {"n_agents": 4, "size": 16, "n_mines": 15}
TASKS = {  # grids/stigmergy.yaml's envs
    "paper's task, medium off": {"pheromone": False},
    "paper's task, `paper_pcdqn` env (patch and presence)": {
        "attractor_reward": "potential", "beta": 0.429, "c": 0.223, "evaporation": 0.165, "patch_radius": 2,
        "presence": True, "presence_evaporation": 0.965},
    "hidden target, `hidden_pcdqn` env, medium on": {
        "target_visibility": "radius", "target_radius": 3, "lambda_": 0.0, "attractor_reward": "potential",
        "beta": 0.263, "c": 0.764, "deposit": "arrival", "diffusion": 0.184, "evaporation": 0.849},
    "hidden target, medium off": {"target_visibility": "radius", "target_radius": 3, "lambda_": 0.0,
                                  "pheromone": False},
}
OUTCOMES = ("arrived", "hit_mine", "collision", "timeout")


def shares(knobs: dict, seed: int, trials: int = 2000, n_worlds: int = 16) -> dict[str, float]:
    env = make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **FIELD, **knobs)
    layout = ObservationLayout.of(env.config)
    obs, done = env.reset(), []
    while len(done) < trials:
        obs, _, _, infos = env.step(scripted_actions(obs, layout))
        done += finished_trials(infos)
    agents = sum(getattr(t, k) for t in done[:trials] for k in OUTCOMES)
    return {k: 100.0 * sum(getattr(t, k) for t in done[:trials]) / agents for k in OUTCOMES}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=2000)
    args = parser.parse_args()
    print(f"Layout seed {args.seed}; 2000 trials in 16 worlds; shares of agents.\n")
    print("| task | arrived | mine | collision | time-out |\n|---|---|---|---|---|")
    for name, knobs in TASKS.items():
        s = shares(knobs, args.seed)
        print(f"| {name} | {s['arrived']:.2f}% | {s['hit_mine']:.2f}% | {s['collision']:.2f}% | {s['timeout']:.2f}% |")


if __name__ == "__main__":
    main()
