"""Joint disturbance torques: zero, cosine (Case A) and seeded Gaussian noise (Case C).

The output is a torque (N.m); which way it acts on the joint is the plant's convention
(it is the plant's ``tau_ext`` input). Modes::

    0  zero
    1  amplitude*cos(omega*t + phase) + offset          Case A: amplitude 2, omega pi
    2  offset + sigma*n_k, n_k ~ N(0, 1)                  Case C: sigma 1

before ``t_on`` the output is zero in every mode.

Noise: a Gaussian has no amplitude, so the paper's "Gaussian noise with an amplitude of
1 N" (a torque, so N.m) is read as the standard deviation ``sigma = 1 N.m``, the parameter
Gaussian sources are usually given by; an optional symmetric clip ``|tau - offset| <= clip``
(``clip = 0`` disables it) bounds the rare large samples for those who read "amplitude" as
a peak. Sample ``k`` (the ``k``-th communication interval) is a pure function
of ``(seed, k)``: a counter-based generator (SplitMix64 finaliser over a Weyl sequence,
then Box-Muller), so the sequence is reproducible whatever resets, state save/restore or
other instances happen, and the generator state is just the counter ``k``.
"""

from __future__ import annotations

import math

__all__ = ["MODES", "MAX_INTERVAL", "check_interval", "uniform_sample", "gaussian_sample",
           "disturbance_torque"]

#: Values of the ``mode`` selector.
MODES = {0: "zero", 1: "cosine", 2: "gaussian"}

#: Largest interval index ``k`` (2**53, a run of more steps than any machine takes): the
#: counter of the C twin (int64) can never overflow, and a restored state cannot ask it to.
MAX_INTERVAL = 1 << 53

_MASK64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15  # 2**64 / golden ratio: the Weyl increment of SplitMix64
_INV_2_53 = 1.0 / (1 << 53)
_TWO_PI = 2.0 * math.pi
_TIME_TOLERANCE = 1e-9  # s; a communication point an ulp before t_on still switches on


def _mix64(z: int) -> int:
    """SplitMix64 output function: a bijective avalanche mix of a 64-bit integer."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def uniform_sample(seed: int, index: int) -> float:
    """Uniform number in [0, 1) that depends only on ``(seed, index)``.

    Parameters
    ----------
    seed : int
        Stream seed (any integer; taken modulo 2**64).
    index : int
        Position in the stream, >= 0.

    Returns
    -------
    float
        A multiple of 2**-53 in [0, 1).
    """
    key = _mix64(((seed & _MASK64) + _GOLDEN) & _MASK64)  # decorrelate neighbouring seeds
    return (_mix64((key + (index + 1) * _GOLDEN) & _MASK64) >> 11) * _INV_2_53


def gaussian_sample(seed: int, index: int) -> float:
    """Standard normal number that depends only on ``(seed, index)`` (Box-Muller).

    Parameters
    ----------
    seed : int
        Stream seed.
    index : int
        Sample number, >= 0; uses uniforms ``2*index`` and ``2*index + 1``.

    Returns
    -------
    float
        Sample of N(0, 1).
    """
    u1 = 1.0 - uniform_sample(seed, 2 * index)  # in (0, 1]: log is finite
    u2 = uniform_sample(seed, 2 * index + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


def check_interval(k: int) -> None:
    """Raise ValueError unless ``0 <= k <= MAX_INTERVAL``."""
    if not 0 <= k <= MAX_INTERVAL:
        raise ValueError(f"interval index {k} is outside [0, {MAX_INTERVAL}]")


def disturbance_torque(t: float, k: int, mode: int, amplitude: float, omega: float,
                       phase: float, offset: float, sigma: float, seed: int, clip: float,
                       t_on: float) -> float:
    """Disturbance torque for the communication interval starting at ``t``.

    Parameters
    ----------
    t : float
        Start of the interval (s); the value is held over the interval.
    k : int
        Index of the interval (0 for the first), selects the noise sample.
    mode : int
        0 zero, 1 cosine, 2 Gaussian.
    amplitude : float
        Cosine amplitude (N.m).
    omega : float
        Cosine angular frequency (rad/s).
    phase : float
        Cosine phase (rad).
    offset : float
        Constant added in modes 1 and 2 (N.m).
    sigma : float
        Noise standard deviation (N.m), >= 0.
    seed : int
        Noise seed.
    clip : float
        Noise clip (N.m): if > 0, ``|tau - offset|`` is limited to ``clip``.
    t_on : float
        Switch-on time (s): zero before.

    Returns
    -------
    float
        Torque (N.m).

    Raises
    ------
    ValueError
        On an unknown mode, or an interval index outside ``[0, MAX_INTERVAL]``.
    """
    check_interval(k)
    if mode not in MODES:
        raise ValueError(f"disturbance mode must be one of {sorted(MODES)}, got {mode!r}")
    if mode == 0 or t < t_on - _TIME_TOLERANCE:
        return 0.0
    if mode == 1:
        return amplitude * math.cos(omega * t + phase) + offset
    noise = sigma * gaussian_sample(seed, k)
    if clip > 0.0:
        noise = min(clip, max(-clip, noise))
    return offset + noise
