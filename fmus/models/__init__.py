"""Pure model and control functions shared by the FMUs, the tests and the benchmarks.

Only the standard library is used (this package is copied into every FMU under another
name), and modules import each other only relatively.
"""
