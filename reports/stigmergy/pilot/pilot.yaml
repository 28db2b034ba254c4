name: pilot
env: {n_agents: 4, size: 16, n_mines: 15}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  h_off: {env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, pheromone: false}}
  h_arr: {env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, attractor_reward: potential}}
  h_arr_diff: {env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, attractor_reward: potential, evaporation: 0.4, diffusion: 0.1}}
  h_arr_patch: {env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, attractor_reward: potential, evaporation: 0.4, diffusion: 0.1, patch_radius: 2}}
  h_path_patch: {env: {target_visibility: radius, target_radius: 3, lambda_: 0.0, attractor_reward: potential, evaporation: 0.4, diffusion: 0.1, patch_radius: 2, deposit: path}}
  p_pot: {env: {attractor_reward: potential}}
  p_presence: {env: {attractor_reward: potential, patch_radius: 2, presence: true}}
grid:
  variant: [h_off, h_arr, h_arr_diff, h_arr_patch, h_path_patch, p_pot, p_presence]
  seed: [0, 1, 2, 3, 4]
