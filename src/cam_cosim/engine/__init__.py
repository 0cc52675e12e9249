"""How a resolved system runs: the master, its recorder and its lifecycle.

``algorithm`` (the fixed-step masters, Jacobi and Gauss-Seidel, on an integer step count),
``lane`` (their plain steps compiled, for all-native systems), ``observer`` (the
recorder), ``execution`` (instantiate once, run many times, faults that keep the data),
``runner`` (a scenario's variants, here or on worker processes), ``evaluators`` (where
tasks run: this process, local workers, Dask) and ``container`` (the same run inside one
FMU, for other tools).
"""
