name: long
env:
  n_agents: 4
  size: 16
  n_mines: 15
  attractor_reward: potential
  beta: 0.429
  c: 0.223
  evaporation: 0.165
  patch_radius: 2
  presence: true
  presence_evaporation: 0.965
algo:
  exploration_fraction: 0.0697
  gamma: 0.956
  learning_rate: 0.00229
  target_update_interval: 2003
train:
  trials: 6000
  interval: 100
  n_worlds: 1
variants:
  base6000:
    learner: pcdqn
    env: {}
    algo: {}
grid:
  variant:
  - base6000
  seed:
  - 0
  - 1
  - 2
