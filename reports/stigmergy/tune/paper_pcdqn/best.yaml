# best trial 18 of study 'stig_paper_pcdqn': mean success 0.8367
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  exploration_fraction: 0.2085222659506188
  gamma: 0.9564780201837948
  learning_rate: 0.002288419746406415
  target_update_interval: 2003
env:
  attractor_reward: potential
  beta: 0.4287223764978941
  c: 0.2234940463887286
  evaporation: 0.16489197135753933
  patch_radius: 2
  presence: true
  presence_evaporation: 0.9646241837288754
