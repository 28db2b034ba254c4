name: knobs5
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
  q_lr0003:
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
      learning_rate: 0.0003
      target_update_interval: 2003
      distributional: true
  q_lin0001:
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
      learning_rate: lin_0.001
      target_update_interval: 2003
      distributional: true
  q_lin0002:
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
      learning_rate: lin_0.002
      target_update_interval: 2003
      distributional: true
  q_lr0007_explore01:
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
      exploration_fraction: 0.1
      gamma: 0.956
      learning_rate: 0.0007
      target_update_interval: 2003
      distributional: true
grid:
  variant:
  - q_lr0003
  - q_lin0001
  - q_lin0002
  - q_lr0007_explore01
  seed:
  - 0
  - 1
  - 2
