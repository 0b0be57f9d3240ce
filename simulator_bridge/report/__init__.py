"""The report of simulation runs: data files, Markdown, fair comparison, plots.

May import: agent, infrastructure, .plant, .baselines, .evaluation, .competitors, .runs.
"""
