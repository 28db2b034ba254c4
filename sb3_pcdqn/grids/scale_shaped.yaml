# grids/scale.yaml under the shaped reward (reward: shaped, the elapsed time observed): 4, 16 and 64
# agents on 16x16, 32x32 and 64x64 fields at the paper's mine density, trials of 30 steps per 16 cells
# of side, ten seeds. The medium on is pcdqn with its tuned values (reports/tune/pcdqn/best.yaml), the
# medium off is d3qn_per with its own (reports/tune/d3qn_per/best.yaml), both tuned on the paper's task
# and carried over. On the 64x64 field d3qn_per's lambda_ is cut from 1.34 to 1.0: at 120 steps and its
# gamma of 0.987, 1.34 breaks the shaped reward's second bound (docs/environment.md, "The shaped
# reward"). plannerNN is the ceiling on the NNxNN layouts: a baseline that sees the whole field.
name: scale_shaped
env: {id_encoding: scalar, reward: shaped, observe_time: true, lambda_: 1.34}
algo: {learning_rate: 1.09e-4, target_update_interval: 417, exploration_fraction: 0.0572,
       exploration_final_eps: 0.0317, batch_size: 32, train_freq: 2, n_steps: 1, gamma: 0.987}
train: {trials: 1000, interval: 100, n_worlds: 1}
variants:
  pcdqn16:
    env: {size: 16, n_mines: 15, max_steps: 30, lambda_: 1.47, beta: 0.475, evaporation: 0.959,
          diffusion: 0.225, c: 0.731}
    algo: {learning_rate: 1.35e-4, target_update_interval: 2083, exploration_fraction: 0.0666,
           exploration_final_eps: 0.00565, batch_size: 64, gamma: 0.995}
  pcdqn32: {extends: pcdqn16, env: {size: 32, n_mines: 60, max_steps: 60}}
  pcdqn64: {extends: pcdqn16, env: {size: 64, n_mines: 240, max_steps: 120}}
  d3qn_per16: {env: {size: 16, n_mines: 15, max_steps: 30, pheromone: false}}
  d3qn_per32: {env: {size: 32, n_mines: 60, max_steps: 60, pheromone: false}}
  d3qn_per64: {env: {size: 64, n_mines: 240, max_steps: 120, pheromone: false, lambda_: 1.0}}
  planner16: {learner: planner, env: {size: 16, n_mines: 15, max_steps: 30, pheromone: false}}
  planner32: {learner: planner, env: {size: 32, n_mines: 60, max_steps: 60, pheromone: false}}
  planner64: {learner: planner, env: {size: 64, n_mines: 240, max_steps: 120, pheromone: false}}
  # the same-information references (docs/baselines.md): each learner's observation, by a fixed rule
  scripted_pcdqn16: {extends: pcdqn16, learner: scripted}
  scripted_pcdqn32: {extends: pcdqn32, learner: scripted}
  scripted_pcdqn64: {extends: pcdqn64, learner: scripted}
  scripted16: {extends: d3qn_per16, learner: scripted}
  scripted32: {extends: d3qn_per32, learner: scripted}
  scripted64: {extends: d3qn_per64, learner: scripted}
grid:
  variant: [pcdqn16, pcdqn32, pcdqn64, d3qn_per16, d3qn_per32, d3qn_per64, planner16, planner32, planner64,
            scripted_pcdqn16, scripted_pcdqn32, scripted_pcdqn64, scripted16, scripted32, scripted64]
  env.n_agents: [4, 16, 64]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
