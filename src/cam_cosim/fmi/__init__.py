"""The FMU side of the importer: which FMUs there are, building them, their files, calling them.

``fmu_catalog`` (the built-in FMUs and their two sets), ``fmu_build`` and ``native_build``
(pythonfmu FMUs and their C twins, cached by ``build_cache``), ``native_interface`` (the C
twins' interfaces generated from the pythonfmu declarations), ``fmu_files`` (archives and
model descriptions), ``slave`` (one instance: the only module that calls FMI functions) and
``hosting`` (what a C host needs to load our FMUs). Nothing here knows of scenarios.
"""
