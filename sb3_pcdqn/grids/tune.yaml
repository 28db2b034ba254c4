# Optuna search over the pheromone and reward knobs of the paper (sigma, lambda, beta, rho, c) plus
# the per-step penalties and the learning rate, on the paper's setup. Each Optuna trial trains PCDQN
# once per seed; the objective is the mean success over the last 500 of its 2000 training trials.
name: tune
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
grid: {seed: [0, 1]}
search:
  sigma: {low: 0.0, high: 1.0}
  lambda: {low: 0.0, high: 1.0}
  beta: {low: 0.0, high: 1.0}
  rho: {low: 0.001, high: 1.0}
  c: {low: 0.05, high: 1.0}
  env.turn_penalty: {low: 0.0, high: 0.1}
  env.stop_penalty: {low: 0.0, high: 0.2}
  algo.learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 500, startup_trials: 10}
