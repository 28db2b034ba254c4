name: pilot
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
  h_off:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      pheromone: false
    algo: {}
  h_arr:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      attractor_reward: potential
    algo: {}
  h_arr_diff:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      attractor_reward: potential
      evaporation: 0.4
      diffusion: 0.1
    algo: {}
  h_arr_patch:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      attractor_reward: potential
      evaporation: 0.4
      diffusion: 0.1
      patch_radius: 2
    algo: {}
  h_path_patch:
    learner: pcdqn
    env:
      target_visibility: radius
      target_radius: 3
      lambda_: 0.0
      attractor_reward: potential
      evaporation: 0.4
      diffusion: 0.1
      patch_radius: 2
      deposit: path
    algo: {}
  p_pot:
    learner: pcdqn
    env:
      attractor_reward: potential
    algo: {}
  p_presence:
    learner: pcdqn
    env:
      attractor_reward: potential
      patch_radius: 2
      presence: true
    algo: {}
grid:
  variant:
  - h_off
  - h_arr
  - h_arr_diff
  - h_arr_patch
  - h_path_patch
  - p_pot
  - p_presence
  seed:
  - 0
  - 1
  - 2
  - 3
  - 4
