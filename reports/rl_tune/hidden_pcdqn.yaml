# Tuning for issue-27's comparison on the hidden-target task (seen within 3 cells), the medium on: the RL
# box of hidden_d3qn_per.yaml (the same as paper_pcdqn.yaml's) plus the medium's knobs of
# reports/stigmergy/tune/hidden_pcdqn.yaml. Seeds 100 and 101, 2000 trials, the last 300 as objective.
name: rl_hidden_pcdqn
env: {n_agents: 4, size: 16, n_mines: 15, target_visibility: radius, target_radius: 3, lambda_: 0.0}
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
  env.diffusion: {low: 0.0, high: 0.25}
  c: {low: 0.05, high: 1.0}
  env.attractor_reward: {choices: [paper, potential]}
  env.deposit: {choices: [arrival, path]}
  env.patch_radius: {choices: [0, 1, 2]}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 300, startup_trials: 8}
