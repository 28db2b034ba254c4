name: scale_shaped
env:
  id_encoding: scalar
  reward: shaped
  observe_time: true
  lambda_: 1.34
algo:
  learning_rate: 0.000109
  target_update_interval: 417
  exploration_fraction: 0.0572
  exploration_final_eps: 0.0317
  batch_size: 32
  train_freq: 2
  n_steps: 1
  gamma: 0.987
train:
  trials: 1000
  interval: 100
  n_worlds: 1
variants:
  pcdqn16:
    learner: pcdqn
    env:
      size: 16
      n_mines: 15
      max_steps: 30
      lambda_: 1.47
      beta: 0.475
      evaporation: 0.959
      diffusion: 0.225
      c: 0.731
    algo:
      learning_rate: 0.000135
      target_update_interval: 2083
      exploration_fraction: 0.0666
      exploration_final_eps: 0.00565
      batch_size: 64
      gamma: 0.995
  pcdqn32:
    learner: pcdqn
    env:
      size: 32
      n_mines: 60
      max_steps: 60
      lambda_: 1.47
      beta: 0.475
      evaporation: 0.959
      diffusion: 0.225
      c: 0.731
    algo:
      learning_rate: 0.000135
      target_update_interval: 2083
      exploration_fraction: 0.0666
      exploration_final_eps: 0.00565
      batch_size: 64
      gamma: 0.995
  pcdqn64:
    learner: pcdqn
    env:
      size: 64
      n_mines: 240
      max_steps: 120
      lambda_: 1.47
      beta: 0.475
      evaporation: 0.959
      diffusion: 0.225
      c: 0.731
    algo:
      learning_rate: 0.000135
      target_update_interval: 2083
      exploration_fraction: 0.0666
      exploration_final_eps: 0.00565
      batch_size: 64
      gamma: 0.995
  d3qn_per16:
    learner: pcdqn
    env:
      size: 16
      n_mines: 15
      max_steps: 30
      pheromone: false
    algo: {}
  d3qn_per32:
    learner: pcdqn
    env:
      size: 32
      n_mines: 60
      max_steps: 60
      pheromone: false
    algo: {}
  d3qn_per64:
    learner: pcdqn
    env:
      size: 64
      n_mines: 240
      max_steps: 120
      pheromone: false
      lambda_: 1.0
    algo: {}
  planner16:
    learner: planner
    env:
      size: 16
      n_mines: 15
      max_steps: 30
      pheromone: false
    algo: {}
  planner32:
    learner: planner
    env:
      size: 32
      n_mines: 60
      max_steps: 60
      pheromone: false
    algo: {}
  planner64:
    learner: planner
    env:
      size: 64
      n_mines: 240
      max_steps: 120
      pheromone: false
    algo: {}
  scripted_pcdqn16:
    learner: scripted
    env:
      size: 16
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 1.47
      beta: 0.475
      pheromone: true
      deposit: arrival
      evaporation: 0.959
      diffusion: 0.225
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.731
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.995
      reward: shaped
      timeout_penalty: 1.0
      observe_time: true
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_pcdqn32:
    learner: scripted
    env:
      size: 32
      n_mines: 60
      n_targets: 1
      max_steps: 60
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 1.47
      beta: 0.475
      pheromone: true
      deposit: arrival
      evaporation: 0.959
      diffusion: 0.225
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.731
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.995
      reward: shaped
      timeout_penalty: 1.0
      observe_time: true
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_pcdqn64:
    learner: scripted
    env:
      size: 64
      n_mines: 240
      n_targets: 1
      max_steps: 120
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 1.47
      beta: 0.475
      pheromone: true
      deposit: arrival
      evaporation: 0.959
      diffusion: 0.225
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.731
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.995
      reward: shaped
      timeout_penalty: 1.0
      observe_time: true
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_d3qn_per16:
    learner: scripted
    env:
      size: 16
      n_mines: 15
      n_targets: 1
      max_steps: 30
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 1.34
      beta: 0.16
      pheromone: false
      deposit: arrival
      evaporation: 0.862
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.232
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.987
      reward: shaped
      timeout_penalty: 1.0
      observe_time: true
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_d3qn_per32:
    learner: scripted
    env:
      size: 32
      n_mines: 60
      n_targets: 1
      max_steps: 60
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 1.34
      beta: 0.16
      pheromone: false
      deposit: arrival
      evaporation: 0.862
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.232
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.987
      reward: shaped
      timeout_penalty: 1.0
      observe_time: true
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
  scripted_d3qn_per64:
    learner: scripted
    env:
      size: 64
      n_mines: 240
      n_targets: 1
      max_steps: 120
      sense_range: 5
      actions: compass8
      min_start_distance: 4
      id_encoding: scalar
      turn_penalty: 0.0538
      stop_penalty: 0.0624
      sigma: 0.0241
      lambda_: 1.0
      beta: 0.16
      pheromone: false
      deposit: arrival
      evaporation: 0.862
      diffusion: 0.05
      eps_0: 1.0
      eps_min: 0.0
      eps_max: 10.0
      gauss_a: 1.0
      gauss_b: 0.0
      c: 0.232
      attractor_rule: argmax
      attractor_reward: paper
      potential_gamma: 0.987
      reward: shaped
      timeout_penalty: 1.0
      observe_time: true
      target_visibility: always
      target_radius: 5
      presence: false
      presence_evaporation: 0.5
      patch_radius: 0
    algo: {}
grid:
  variant:
  - pcdqn16
  - pcdqn32
  - pcdqn64
  - d3qn_per16
  - d3qn_per32
  - d3qn_per64
  - planner16
  - planner32
  - planner64
  - scripted_pcdqn16
  - scripted_pcdqn32
  - scripted_pcdqn64
  - scripted_d3qn_per16
  - scripted_d3qn_per32
  - scripted_d3qn_per64
  env.n_agents:
  - 4
  - 16
  - 64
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
