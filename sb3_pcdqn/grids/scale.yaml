# More agents and larger fields at the paper's mine density (15 mines per 256 cells): 4, 16 and 64
# agents on 16x16, 32x32 and 64x64 fields, pheromone on and off, ten seeds. Agent ids are one
# scalar (a one-hot over 64 agents would dominate the observation). A trial's length grows with the
# field's side (30 steps per 16 cells), so that a far target stays as reachable as on the paper's field.
# plannerNN is the ceiling on fieldNN's layouts: a baseline that sees the whole field (not a learner);
# scriptedNN the same-information reference: a fixed rule of each agent's own observation of fieldNN.
name: scale
env: {id_encoding: scalar}
train: {trials: 1000, interval: 100, n_worlds: 1}
variants:
  field16: {env: {size: 16, n_mines: 15, max_steps: 30}}
  field32: {env: {size: 32, n_mines: 60, max_steps: 60}}
  field64: {env: {size: 64, n_mines: 240, max_steps: 120}}
  planner16: {learner: planner, env: {size: 16, n_mines: 15, max_steps: 30}}
  planner32: {learner: planner, env: {size: 32, n_mines: 60, max_steps: 60}}
  planner64: {learner: planner, env: {size: 64, n_mines: 240, max_steps: 120}}
  scripted16: {extends: field16, learner: scripted}
  scripted32: {extends: field32, learner: scripted}
  scripted64: {extends: field64, learner: scripted}
grid:
  variant: [field16, field32, field64, planner16, planner32, planner64, scripted16, scripted32, scripted64]
  env.n_agents: [4, 16, 64]
  env.pheromone: [true, false]
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
