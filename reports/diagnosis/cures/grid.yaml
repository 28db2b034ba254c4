name: cures
env:
  n_agents: 4
  size: 16
  n_mines: 15
algo: {}
train:
  trials: 2000
  interval: 100
  n_worlds: 1
variants:
  base_contested:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
      observe_contested: true
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.00229
      target_update_interval: 2003
  lr0007_contested:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
      observe_contested: true
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0007
      target_update_interval: 2003
  lr0007_quantiles:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.0007
      target_update_interval: 2003
      distributional: true
  d3qn_per_contested:
    learner: pcdqn
    env:
      pheromone: false
      observe_contested: true
    algo:
      exploration_fraction: 0.0666
      gamma: 0.974
      learning_rate: 0.00262
      target_update_interval: 2686
grid:
  variant:
  - base_contested
  - lr0007_contested
  - lr0007_quantiles
  - d3qn_per_contested
  seed:
  - 0
  - 1
  - 2
