"""Tuning and studies: parameters searched or swept over many runs.

``optimize`` (SSA, ISSA and ABC, knowing nothing of FMI), ``objective`` (one candidate's
score, with early stopping), ``tuning`` (the tuning driver and its report),
``tuning_store`` (what a tuning keeps on disk), ``statistics`` (comparing optimizer runs)
and ``sweeps`` (grids, explicit points and Monte Carlo studies).
"""
