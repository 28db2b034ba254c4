"""The default limits of the work one command may take on, raised by a flag each (no imports: the command line
reads them for its help text before anything heavy is loaded)."""

MAX_RUNS = 10_000
"""Most runs a grid file (or the grid of a train or tune file) may expand to, unless the caller raises it
(``max_runs=``, ``--max-runs``): each run is resolved and checked when the file is read and gets a folder."""
MAX_AGENT_STEPS = 50_000_000
"""The default budget of one evaluation in agent-steps (``max_agent_steps``, ``--max-agent-steps``): the
most it may step, counted before it starts as ``ceil(trials / n_worlds) * max_steps`` steps of all
``n_worlds * n_agents`` agents, plus the GIF's replay. About ten minutes on two CPU cores with 16 worlds
of the paper's task (measured: 76,000 agent-steps a second); its 100 trials take at most 12,000."""
