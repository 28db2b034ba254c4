# Pilots of reward: shaped on the paper's task (d3qn_per flags, pheromone off), one seed each;
# see README.md.
name: pilot
env: {n_agents: 4, size: 16, n_mines: 15, reward: shaped, pheromone: false}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  base: {}
  timed: {env: {observe_time: true}}
  timed_free: {env: {observe_time: true, timeout_penalty: 0.0}}
  nomines: {env: {n_mines: 0}}
  timed_nomines: {env: {n_mines: 0, observe_time: true}}
  solo: {env: {n_agents: 1}}
  timed_solo: {env: {n_agents: 1, observe_time: true}}
  paper_nomines: {env: {n_mines: 0, reward: paper}}
grid:
  variant: [base, timed, timed_free, nomines, timed_nomines, solo, timed_solo, paper_nomines]
  seed: [0]
