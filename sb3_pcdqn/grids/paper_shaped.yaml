# The paper's experiment (grids/paper.yaml) under the shaped reward (reward: shaped, a time-out ends an
# agent's trial, the elapsed time observed), each learner with the values of its own fair-tuning study
# (reports/tune/pcdqn/best.yaml for pcdqn, reports/tune/d3qn_per/best.yaml for every other learner,
# rounded to 3 significant digits; qrdqn takes no n_steps and trains on one-step targets).
# The ablations turn extensions off on d3qn_per's values; planner is the ceiling, a baseline that sees
# the whole field (not a learner). Ten seeds each.
name: paper_shaped
env: {n_agents: 4, size: 16, n_mines: 15, reward: shaped, observe_time: true, lambda_: 1.34}
algo: {learning_rate: 1.09e-4, target_update_interval: 417, exploration_fraction: 0.0572,
       exploration_final_eps: 0.0317, batch_size: 32, train_freq: 2, n_steps: 1, gamma: 0.987}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  dqn: {env: {pheromone: false}, algo: {dueling: false, double_q: false, prioritized: false}}
  ddqn: {env: {pheromone: false}, algo: {dueling: false, double_q: true, prioritized: false}}
  dueling: {env: {pheromone: false}, algo: {dueling: true, double_q: false, prioritized: false}}
  per: {env: {pheromone: false}, algo: {dueling: false, double_q: false, prioritized: true}}
  d3qn_per: {env: {pheromone: false}}
  pcdqn:
    env: {lambda_: 1.47, beta: 0.475, evaporation: 0.959, diffusion: 0.225, c: 0.731}
    algo: {learning_rate: 1.35e-4, target_update_interval: 2083, exploration_fraction: 0.0666,
           exploration_final_eps: 0.00565, batch_size: 64, gamma: 0.995}
  # pcdqn's tuned values with the medium off: what the medium adds to them
  pcdqn_off: {extends: pcdqn, env: {pheromone: false}}
  sb3_dqn: {learner: sb3_dqn, env: {pheromone: false}}
  qrdqn: {learner: qrdqn, env: {pheromone: false}}
  planner: {learner: planner, env: {pheromone: false}}
  # the same-information references (docs/baselines.md): without the medium, and with pcdqn's
  scripted: {learner: scripted, env: {pheromone: false}}
  scripted_pcdqn: {extends: pcdqn, learner: scripted}
grid:
  variant: [dqn, ddqn, dueling, per, d3qn_per, pcdqn, pcdqn_off, sb3_dqn, qrdqn, planner, scripted, scripted_pcdqn]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
