# Tuning for issue-27's comparison on the hidden-target task, the medium off (d3qn_per): the RL box of
# hidden_pcdqn.yaml, same ranges, budget, seeds and objective.
name: rl_hidden_d3qn_per
env: {n_agents: 4, size: 16, n_mines: 15, target_visibility: radius, target_radius: 3, lambda_: 0.0, pheromone: false}
train: {trials: 2000, interval: 100, n_worlds: 1}
grid: {seed: [100, 101]}
search:
  algo.learning_rate: {low: 5.0e-5, high: 3.0e-3, log: true}
  algo.target_update_interval: {low: 250, high: 8000, log: true}
  algo.exploration_fraction: {low: 0.05, high: 0.6}
  algo.gamma: {low: 0.95, high: 0.995}
  algo.distributional: {choices: [false, true]}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 300, startup_trials: 8}
