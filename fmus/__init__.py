"""FMU adapter scripts: one thin pythonfmu slave per FMU (built by cam_cosim.fmi.fmu_build)."""
