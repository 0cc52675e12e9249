"""Stability margins of a joint loop, measured through the FMUs (``cam-cosim margins``).

* :mod:`.response`: the pure arithmetic -- the multisine, the two-signal estimate of the
  loop's frequency response ``L(jw)`` and its margins (python-control);
* :mod:`.measure`: the FMU-driving part -- the loop broken at the plant's motor torque by an
  injection on its ``tau_m`` input, at each operating point of ``[margins]``;
* :mod:`.analytic`: the theory the measurement is checked against -- the cable arm of eq.
  (11)-(12) linearized at the hold under PID or LADRC as the FMUs discretize them;
* :mod:`.results`: ``margins.json``, the terminal table.
"""
