# Stigmergy where the medium carries information (reports/stigmergy/). Two tasks on the paper's field
# (4 agents, 16x16, 15 mines, 30-step trials) under the package's default reward (reward: paper):
# hidden_* observe their one shared target only within 3 cells (target_visibility: radius,
# target_radius: 3) and get no r_range (lambda_: 0, which would leak the distance); paper_* are the
# paper's task. Per task, pcdqn (the medium on) and d3qn_per (off) each run the values of their own
# fair-tuning study (reports/stigmergy/tune/<task>_<learner>/best.yaml, rounded to 3 significant digits:
# the same Optuna budget, seeds and RL box, pcdqn with the medium's knobs too); pcdqn_off is pcdqn's
# values with the medium off (what the medium adds); planner is the ceiling, a baseline that sees the
# whole field (not a learner). Ten seeds, 2000 trials.
name: stigmergy
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  hidden_pcdqn:
    env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, attractor_reward: potential, beta: 0.263, c: 0.764, deposit: arrival, diffusion: 0.184, evaporation: 0.849, patch_radius: 0}
    algo: {exploration_fraction: 0.235, gamma: 0.973, learning_rate: 0.000183, target_update_interval: 5928}
  # pcdqn's tuned values with the medium off: what the medium adds to them
  hidden_pcdqn_off: {extends: hidden_pcdqn, env: {pheromone: false}}
  hidden_d3qn_per:
    env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, pheromone: false}
    algo: {exploration_fraction: 0.105, gamma: 0.983, learning_rate: 0.000407, target_update_interval: 3498}
  hidden_planner: {learner: planner, env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, pheromone: false}}
  paper_pcdqn:
    env: {attractor_reward: potential, beta: 0.429, c: 0.223, evaporation: 0.165, patch_radius: 2, presence: true, presence_evaporation: 0.965}
    algo: {exploration_fraction: 0.209, gamma: 0.956, learning_rate: 0.00229, target_update_interval: 2003}
  # pcdqn's tuned values with the medium off: what the medium adds to them
  paper_pcdqn_off: {extends: paper_pcdqn, env: {pheromone: false}}
  paper_d3qn_per:
    env: {pheromone: false}
    algo: {exploration_fraction: 0.0666, gamma: 0.974, learning_rate: 0.00262, target_update_interval: 2686}
  paper_planner: {learner: planner, env: {pheromone: false}}
  # the same-information references (docs/baselines.md): each task's observation with and without the medium
  hidden_scripted: {extends: hidden_pcdqn, learner: scripted}
  hidden_scripted_off: {extends: hidden_d3qn_per, learner: scripted}
  paper_scripted: {extends: paper_pcdqn, learner: scripted}
  paper_scripted_off: {extends: paper_d3qn_per, learner: scripted}
grid:
  variant: [hidden_pcdqn, hidden_pcdqn_off, hidden_d3qn_per, hidden_planner,
            paper_pcdqn, paper_pcdqn_off, paper_d3qn_per, paper_planner,
            hidden_scripted, hidden_scripted_off, paper_scripted, paper_scripted_off]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
