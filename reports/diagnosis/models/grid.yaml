name: models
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
  hidden_pcdqn:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      attractor_reward: potential
      beta: 0.263
      c: 0.764
      deposit: arrival
      diffusion: 0.184
      evaporation: 0.849
      patch_radius: 0
    algo:
      exploration_fraction: 0.235
      gamma: 0.973
      learning_rate: 0.000183
      target_update_interval: 5928
  paper_d3qn_per:
    learner: pcdqn
    env:
      pheromone: false
    algo:
      exploration_fraction: 0.0666
      gamma: 0.974
      learning_rate: 0.00262
      target_update_interval: 2686
grid:
  variant:
  - hidden_pcdqn
  - paper_d3qn_per
  seed:
  - 0
  - 1
  - 2
