"""Studies: many runs of several experiments on one fleet, and the statistics over them.

`spec` reads a study file, `behaviours` names what a run's best does, `results` makes a run's
row from its directory, `stats` and `figures` summarise the rows, and `supervisor` starts the
runs as farms on one router and resumes a study after Ctrl-C or kill -9.
"""
