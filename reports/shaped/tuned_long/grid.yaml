name: shaped_tuned_long
env:
  n_agents: 4
  size: 16
  n_mines: 15
  reward: shaped
  observe_time: true
algo: {}
train:
  trials: 4000
  interval: 100
  n_worlds: 1
variants:
  d3qn_per:
    learner: pcdqn
    env:
      pheromone: false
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
  pcdqn:
    learner: pcdqn
    env:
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
      train_freq: 2
      n_steps: 1
      gamma: 0.995
  pcdqn_off:
    learner: pcdqn
    env:
      pheromone: false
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
      train_freq: 2
      n_steps: 1
      gamma: 0.995
  planner:
    learner: planner
    env:
      pheromone: false
    algo: {}
  scripted_d3qn_per:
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
      observe_contested: false
    algo: {}
  scripted_pcdqn:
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
      observe_contested: false
    algo: {}
grid:
  variant:
  - d3qn_per
  - pcdqn
  - scripted_d3qn_per
  - scripted_pcdqn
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
