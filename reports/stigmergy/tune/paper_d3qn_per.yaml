# Fair tuning on the paper's task, the medium off (D3QN-PER): the RL knobs that paper_pcdqn.yaml searches,
# same ranges, budget and seeds, without the medium's knobs.
name: stig_paper_d3qn_per
env: {n_agents: 4, size: 16, n_mines: 15, pheromone: false}
train: {trials: 1000, interval: 100, n_worlds: 1}
grid: {seed: [0, 1]}
search:
  algo.learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
  algo.target_update_interval: {low: 250, high: 8000, log: true}
  algo.exploration_fraction: {low: 0.05, high: 0.6}
  algo.gamma: {low: 0.95, high: 0.995}
tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 300, startup_trials: 8}
