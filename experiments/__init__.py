"""Experiments on the flocking simulator: population sweeps, statistics, box plots.

Run the scripts from the repository root, for example
``python experiments/population_sweep.py --populations 5 20 50 --runs 10 --out results/quick``.
"""
