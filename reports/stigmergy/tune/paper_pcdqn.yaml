# Fair tuning on the paper's task, the medium on, with the options that let agents sense each other: the
# RL knobs that paper_d3qn_per.yaml searches, same ranges, budget and seeds, plus the medium's knobs, the
# patch (radius 1 or 2) and the presence channel. Each Optuna trial trains two seeds for 1000 trials; the
# objective is the mean success over their last 300. The reward is the package's default form (reward: paper).
name: stig_paper_pcdqn
env: {n_agents: 4, size: 16, n_mines: 15, patch_radius: 1}  # the searched choices below set it
train: {trials: 1000, interval: 100, n_worlds: 1}
grid: {seed: [0, 1]}
search:
  algo.learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
  algo.target_update_interval: {low: 250, high: 8000, log: true}
  algo.exploration_fraction: {low: 0.05, high: 0.6}
  algo.gamma: {low: 0.95, high: 0.995}
  beta: {low: 0.0, high: 0.5}
  rho: {low: 0.05, high: 1.0}
  c: {low: 0.05, high: 1.0}
  env.attractor_reward: {choices: [paper, potential]}
  env.patch_radius: {choices: [1, 2]}
  env.presence: {choices: [false, true]}
  env.presence_evaporation: {low: 0.2, high: 1.0}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 300, startup_trials: 8}
