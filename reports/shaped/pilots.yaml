# Pilots of reward: shaped on the paper's task (d3qn_per flags, pheromone off), one seed each;
# see README.md.
name: pilot
env: {n_agents: 4, size: 16, n_mines: 15, reward: shaped, pheromone: false}
train: {trials: 2000, interval: 100, n_worlds: 1}
variants:
  base: {}
  solo:
    env: {n_agents: 1}
  nomines:
    env: {n_mines: 0}
  paper_nomines:
    env: {n_mines: 0, reward: paper}
  g95:
    algo: {gamma: 0.95}
  g90:
    algo: {gamma: 0.9}
    env: {turn_penalty: 0.01, stop_penalty: 0.01, sigma: 0.01}
grid:
  variant: [base, solo, nomines, paper_nomines, g95, g90]
  seed: [0]
