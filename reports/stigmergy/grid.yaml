name: stigmergy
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
  hidden_pcdqn_off:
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
      pheromone: false
    algo:
      exploration_fraction: 0.235
      gamma: 0.973
      learning_rate: 0.000183
      target_update_interval: 5928
  hidden_d3qn_per:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      pheromone: false
    algo:
      exploration_fraction: 0.105
      gamma: 0.983
      learning_rate: 0.000407
      target_update_interval: 3498
  hidden_planner:
    learner: planner
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      pheromone: false
    algo: {}
  paper_pcdqn:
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
      learning_rate: 0.00229
      target_update_interval: 2003
  paper_pcdqn_off:
    learner: pcdqn
    env:
      attractor_reward: potential
      beta: 0.429
      c: 0.223
      evaporation: 0.165
      patch_radius: 2
      presence: true
      presence_evaporation: 0.965
      pheromone: false
    algo:
      exploration_fraction: 0.209
      gamma: 0.956
      learning_rate: 0.00229
      target_update_interval: 2003
  paper_d3qn_per:
    learner: pcdqn
    env:
      pheromone: false
    algo:
      exploration_fraction: 0.0666
      gamma: 0.974
      learning_rate: 0.00262
      target_update_interval: 2686
  paper_planner:
    learner: planner
    env:
      pheromone: false
    algo: {}
grid:
  variant:
  - hidden_pcdqn
  - hidden_pcdqn_off
  - hidden_d3qn_per
  - hidden_planner
  - paper_pcdqn
  - paper_pcdqn_off
  - paper_d3qn_per
  - paper_planner
  seed:
  - 0
  - 1
  - 2
  - 3
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
