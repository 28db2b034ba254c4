# Tuning for issue-27's comparison on the paper's task, the medium on: the RL box that paper_d3qn_per.yaml
# searches (same ranges, budget, seeds and objective) plus the medium's knobs, the patch and the presence
# channel. Each Optuna trial trains seeds 100 and 101 (no grid evaluates them) for the full 2000 trials;
# the objective is the mean success over their last 300 (reports/diagnosis/: a 1000-trial objective
# favoured a learning rate that stalls by 2000). The distributional head is a choice in both boxes.
name: rl_paper_pcdqn
env: {n_agents: 4, size: 16, n_mines: 15, patch_radius: 1}  # the searched choices below set it
train: {trials: 2000, interval: 100, n_worlds: 1}
grid: {seed: [100, 101]}
search:
  algo.learning_rate: {low: 5.0e-5, high: 3.0e-3, log: true}
  algo.target_update_interval: {low: 250, high: 8000, log: true}
  algo.exploration_fraction: {low: 0.05, high: 0.6}
  algo.gamma: {low: 0.95, high: 0.995}
  algo.distributional: {choices: [false, true]}
  beta: {low: 0.0, high: 0.5}
  rho: {low: 0.05, high: 1.0}
  c: {low: 0.05, high: 1.0}
  env.attractor_reward: {choices: [paper, potential]}
  env.patch_radius: {choices: [1, 2]}
  env.presence: {choices: [false, true]}
  env.presence_evaporation: {low: 0.2, high: 1.0}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 300, startup_trials: 8}
