# best trial 24 of study 'stig_hidden_d3qn_per': mean success 0.3504
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  exploration_fraction: 0.10509113467146368
  gamma: 0.9826155388046057
  learning_rate: 0.00040658504188206227
  target_update_interval: 3498
