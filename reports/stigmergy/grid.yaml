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
  scripted_hidden_pcdqn:
    learner: scripted
    env:
      size: 16
      n_agents: 4
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: onehot
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.0
      beta: 0.263
      pheromone: true
      deposit: arrival
      evaporation: 0.849
      diffusion: 0.184
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.764
      attractor_rule: argmax
      attractor_reward: potential
      potential_gamma: 0.99
      reward: paper
      timeout_penalty: 1.0
      observe_time: false
      target_visibility: radius
      target_radius: 3
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_hidden_pcdqn_off:
    learner: scripted
    env:
      size: 16
      n_agents: 4
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: onehot
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.0
      beta: 0.263
      pheromone: false
      deposit: arrival
      evaporation: 0.849
      diffusion: 0.184
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.764
      attractor_rule: argmax
      attractor_reward: potential
      potential_gamma: 0.99
      reward: paper
      timeout_penalty: 1.0
      observe_time: false
      target_visibility: radius
      target_radius: 3
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_paper_pcdqn:
    learner: scripted
    env:
      size: 16
      n_agents: 4
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: onehot
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.429
      pheromone: true
      deposit: arrival
      evaporation: 0.165
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.223
      attractor_rule: argmax
      attractor_reward: potential
      potential_gamma: 0.99
      reward: paper
      timeout_penalty: 1.0
      observe_time: false
      target_visibility: always
      target_radius: 5
      presence: true
      presence_evaporation: 0.965
      patch_radius: 2
    algo: {}
  scripted_paper_pcdqn_off:
    learner: scripted
    env:
      size: 16
      n_agents: 4
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: onehot
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 0.268
      beta: 0.429
      pheromone: false
      deposit: arrival
      evaporation: 0.165
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.223
      attractor_rule: argmax
      attractor_reward: potential
      potential_gamma: 0.99
      reward: paper
      timeout_penalty: 1.0
      observe_time: false
      target_visibility: always
      target_radius: 5
      presence: true
      presence_evaporation: 0.965
      patch_radius: 2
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
  - scripted_hidden_pcdqn
  - scripted_hidden_pcdqn_off
  - scripted_paper_pcdqn
  - scripted_paper_pcdqn_off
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
