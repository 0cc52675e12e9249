"""Everything bundled into an FMU: one thin pythonfmu adapter per built-in FMU (``NAME.py``),
their base classes (``fmu_base.py``), the pure model and control functions (``models/``,
each ``.py`` beside its C twin ``.c`` and ``.h``) and the C adapters (``native/``).

Installed as the package ``cam_cosim_fmus``; :mod:`cam_cosim.fmi.fmu_build` and
:mod:`cam_cosim.fmi.native_build` build the FMUs from it. :data:`CATALOG` is the list of
built-in FMUs: a new FMU is its files here and its line there.
"""

#: The built-in FMUs by the name scenarios use, in the order they are built and listed:
#: the adapter script, what the FMU is, the label of a variant that swaps it in and names
#: none, and its role in a system (the report's profile).
CATALOG = {
    "manipulator": dict(script="manipulator.py",
                        summary="cable-driven 2-link arm plant, eq. (11)-(12)",
                        label="manipulator", role="plant"),
    "quadrotor": dict(script="quadrotor.py",
                      summary="6-DOF quadrotor plant with X mixer, eq. (1)-(10)",
                      label="quadrotor", role="plant"),
    "autopilot": dict(script="autopilot.py", summary="cascaded PID position/attitude autopilot",
                      label="autopilot", role="control"),
    "pid": dict(script="pid.py", summary="joint PID with derivative filter and anti-windup",
                label="PID", role="control"),
    "ladrc": dict(script="ladrc.py", summary="joint LADRC (Gao's bandwidth parameterisation)",
                  label="LADRC", role="control"),
    "fntsmc_leso": dict(script="fntsmc_leso.py", summary="joint FNTSMC with LESO, eq. (18)-(26)",
                        label="FNTSMC-LESO", role="control"),
    "joint_reference": dict(script="joint_reference.py",
                            summary="joint step / cycloidal reference",
                            label="joint reference", role="references"),
    "flight_reference": dict(script="flight_reference.py", summary="take-off to hover reference",
                             label="flight reference", role="references"),
    "disturbance": dict(script="disturbance.py", summary="cosine / seeded Gaussian / zero torque",
                        label="disturbance", role="disturbance"),
}
