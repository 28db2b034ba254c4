# best trial 22 of study 'stig_paper_d3qn_per': mean success 0.8479
# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)
algo:
  exploration_fraction: 0.06660721811095612
  gamma: 0.973628649890257
  learning_rate: 0.002620416024347254
  target_update_interval: 2686
