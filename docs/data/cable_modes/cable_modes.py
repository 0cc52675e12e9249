"""The cable modes of the arm at each case's hold, from the linearised eq. (11)-(12).

Run: ``python docs/data/cable_modes/cable_modes.py`` (prints the table of docs/models.md).

Coordinates (q1, q2, qm1, qm2); mass and stiffness (cables plus the gravity gradient) from
:func:`cam_cosim_fmus.models.cable_manipulator.linearized_matrices`; damping: the cables' ``Kd``
between link and motor, the gearheads' ``D`` on the motors. The motors are free (the motor
torques held at the equilibrium's ``u = G(q)``). The two pendulum modes (below 4 rad/s,
unstable past the horizontal) are the controller's to set; the cable modes, 30 to 150 times
faster, it barely moves unless its bandwidth reaches them.
"""
import math
import sys

import numpy as np

from cam_cosim_fmus.models.cable_manipulator import DEFAULT_ARM, linearized_matrices

HOLDS = {"q = 0 (hanging, every start)": (0.0, 0.0),
         "Case A hold (60, -60 deg)": (60.0, -60.0),
         "Case B hold (45, 45 deg)": (45.0, 45.0),
         "Case C hold (60, 45 deg)": (60.0, 45.0)}


def cable_modes(q1: float, q2: float, p=DEFAULT_ARM, kd_scale: float = 1.0):
    """The two cable modes at the hold (rad), the fastest two of the linearised arm.

    Returns
    -------
    list of (float, float, float)
        Per mode, slowest first: undamped frequency (rad/s, of ``M^-1 K``), damped
        frequency (rad/s) and damping ratio (of the eigenvalues of the damped system).
    """
    mass, stiff = (np.array(a) for a in linearized_matrices(q1, q2, p))
    kd1, kd2 = kd_scale * p.Kd1, kd_scale * p.Kd2
    damp = np.array([[kd1, 0.0, -kd1, 0.0], [0.0, kd2, 0.0, -kd2],
                     [-kd1, 0.0, kd1 + p.D1, 0.0], [0.0, -kd2, 0.0, kd2 + p.D2]])
    minv = np.linalg.inv(mass)
    a = np.block([[np.zeros((4, 4)), np.eye(4)], [-minv @ stiff, -minv @ damp]])
    lam = np.linalg.eigvals(a)
    lam = sorted(lam[lam.imag > 0], key=abs)[-2:]
    undamped = np.sort(np.linalg.eigvals(minv @ stiff).real)[-2:]
    return [(float(math.sqrt(w2)), float(z.imag), float(-z.real / abs(z)))
            for w2, z in zip(undamped, lam)]


def main() -> int:
    print("| hold | cable mode 1 | cable mode 2 |")
    print("|---|---|---|")
    for name, (a, b) in HOLDS.items():
        cells = [f"{w0:.1f} rad/s ({w0 / (2 * math.pi):.1f} Hz), zeta {z:.2f}"
                 for w0, _, z in cable_modes(math.radians(a), math.radians(b))]
        print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
