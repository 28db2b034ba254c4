# best trial 25 of study 'stig_hidden_pcdqn': mean success 0.5242
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  exploration_fraction: 0.23497707412685592
  gamma: 0.972998059294122
  learning_rate: 0.00018304717889610226
  target_update_interval: 5928
env:
  attractor_reward: potential
  beta: 0.2628391331105201
  c: 0.7643083202863058
  deposit: arrival
  diffusion: 0.18363973089041227
  evaporation: 0.8490627943980072
  patch_radius: 0
