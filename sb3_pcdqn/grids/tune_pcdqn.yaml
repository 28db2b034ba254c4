# Fair tuning, the medium on: PCDQN on the paper's task under reward: shaped with the elapsed time
# observed, over the RL knobs, the range potential's scale and the medium's knobs (beta, rho,
# diffusion, c). tune_d3qn_per.yaml searches the same RL and reward knobs with the same ranges, budget
# and seeds, without the medium. Each Optuna trial trains two seeds for 1000 trials; the objective is
# the mean success over their last 300, a success that the run reached by trial 700-1000 (the paper's
# 90% mark is at 700 trials).
name: tune_pcdqn
env: {n_agents: 4, size: 16, n_mines: 15, reward: shaped, observe_time: true}
train: {trials: 1000, interval: 100, n_worlds: 1}
grid: {seed: [0, 1]}
search:
  algo.learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
  algo.target_update_interval: {low: 250, high: 8000, log: true}
  algo.exploration_fraction: {low: 0.05, high: 0.6}
  algo.exploration_final_eps: {low: 0.005, high: 0.1, log: true}
  algo.batch_size: {choices: [32, 64, 128]}
  algo.train_freq: {low: 1, high: 4}
  algo.n_steps: {low: 1, high: 5}
  algo.gamma: {low: 0.97, high: 0.995}
  lambda: {low: 0.0, high: 1.5}
  beta: {low: 0.0, high: 0.5}
  rho: {low: 0.05, high: 1.0}
  env.diffusion: {low: 0.0, high: 0.25}
  c: {low: 0.05, high: 1.0}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 300, startup_trials: 10}
