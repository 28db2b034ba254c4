"""A grid folder's reports: the interval table, statistics over seeds, summaries, figures, compare."""
