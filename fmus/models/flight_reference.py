"""Take-off-to-hover flight reference for the quadrotor (paper Case C, Fig. 13).

The altitude reference rises from ``z = 0`` to ``z_hover`` along a quintic (minimum-jerk)
polynomial ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t - t_takeoff) / T_climb``
clipped to ``[0, 1]``, so that position, rate and acceleration are continuous (the rate and
acceleration are zero at both ends). ``x``, ``y`` and the yaw ``psi`` are held. Frames as
in :mod:`.quadrotor` (inertial, z up); times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["FlightReferenceParameters", "DEFAULT_FLIGHT_REFERENCE", "flight_reference"]


@dataclass(frozen=True)
class FlightReferenceParameters:
    """Parameters of the take-off reference.

    Attributes
    ----------
    x_hold, y_hold : float
        Held horizontal position (m).
    psi_hold : float
        Held yaw (rad).
    z_hover : float
        Hover altitude (m), ``>= 0``.
    t_takeoff : float
        Time the climb starts (s).
    T_climb : float
        Climb duration (s), ``> 0``.
    """

    x_hold: float = 0.0
    y_hold: float = 0.0
    psi_hold: float = 0.0
    z_hover: float = 2.0
    t_takeoff: float = 1.0
    T_climb: float = 5.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"flight reference parameter {f.name} = {v!r} is not finite")
        if self.z_hover < 0.0:
            raise ValueError("z_hover must be >= 0 (the vehicle starts on the ground)")
        if not self.T_climb > 0.0:
            raise ValueError("T_climb must be > 0")


#: The documented default parameter set.
DEFAULT_FLIGHT_REFERENCE = FlightReferenceParameters()


def flight_reference(t: float, p: FlightReferenceParameters = DEFAULT_FLIGHT_REFERENCE):
    """Reference at time ``t``.

    Parameters
    ----------
    t : float
        Time (s).
    p : FlightReferenceParameters
        Parameters.

    Returns
    -------
    tuple of 6 float
        ``(x_ref, y_ref, z_ref, psi_ref, vz_ref, az_ref)`` (m, m, m, rad, m/s, m/s^2).
    """
    tau = (t - p.t_takeoff) / p.T_climb
    if tau <= 0.0:
        s = ds = dds = 0.0
    elif tau >= 1.0:
        s, ds, dds = 1.0, 0.0, 0.0
    else:
        t2 = tau * tau
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
        ds = 30.0 * t2 * (1.0 - tau) ** 2
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    zh, T = p.z_hover, p.T_climb
    return (p.x_hold, p.y_hold, zh * s, p.psi_hold, zh * ds / T, zh * dds / (T * T))
