"""Loop frequency response and stability margins: the arithmetic, with no FMU in sight.

The loop is broken at the plant input. With an injection ``d`` there, the plant receives
``v = u + d``, ``u`` being what the controller sends; around a linear loop ``u = -L v``, so

    L(jw) = -U(jw) / V(jw)                                  (the two-signal method)

from the measured ``u`` and ``v`` alone: nothing of the controller is needed. Signs: ``L`` is
the loop gain of a negative-feedback loop (``1 + L`` is the return difference), so a loop
at the edge of stability has ``L = -1``.

The injection is a multisine: equal-amplitude cosines at harmonics of ``f0 = 1 / T`` (``T``
the period, one period of the lowest frequency) on a log grid, Schroeder phases for a low
crest factor. Over whole periods of the steady state every tone falls on one DFT bin, so
there is no leakage and every frequency is measured at once.

Frequencies are in Hz (``*_hz``) or rad/s (``omega``, the margins' frequencies); the sample
``h`` in s. The loop of a sampled system is defined below Nyquist, ``1 / (2 h)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Multisine", "design_multisine", "interleaved_multisines",
           "two_signal_response", "Margins", "loop_margins", "sensitivity_peak",
           "linearity_deviation"]


@dataclass(frozen=True)
class Multisine:
    """A periodic multisine on the sample grid.

    Attributes
    ----------
    harmonics : numpy.ndarray of int
        The tones as multiples of ``1 / (period_steps * step)``, increasing.
    phases : numpy.ndarray
        Their phases (rad).
    step : float
        Sample time (s).
    period_steps : int
        Samples in one period.
    peak : float
        The largest ``|d|`` over a period (the amplitude asked for), in the injection's unit.
    tone_amplitude : float
        The amplitude of each cosine.
    unit : numpy.ndarray
        One period of the sum of the cosines at unit amplitude.
    """

    harmonics: np.ndarray
    phases: np.ndarray
    step: float
    period_steps: int
    peak: float
    tone_amplitude: float
    unit: np.ndarray = field(repr=False, compare=False, default=None)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """The tones' frequencies (Hz)."""
        return self.harmonics / (self.period_steps * self.step)

    @property
    def period(self) -> float:
        """One period (s)."""
        return self.period_steps * self.step

    def period_signal(self, scale: float = 1.0) -> np.ndarray:
        """One period of the signal at the samples ``k = 0 .. period_steps - 1``, times
        ``scale``."""
        unit = self.unit if self.unit is not None else _unit_sum(
            self.harmonics, self.phases, self.period_steps)
        return scale * self.tone_amplitude * unit


def _unit_sum(harmonics, phases, n):
    k = np.arange(n)
    out = np.zeros(n)
    for m, phi in zip(harmonics, phases):
        out += np.cos(2.0 * math.pi * ((int(m) * k) % n) / n + phi)
    return out


def design_multisine(f_min_hz: float, f_max_hz: float, points: int, step: float,
                     peak: float) -> Multisine:
    """The multisine of ``points`` log-spaced tones from ``f_min_hz`` to ``f_max_hz``.

    The period is one period of ``f_min_hz`` (rounded to whole samples), every tone a
    harmonic of it; where the log grid packs two tones onto one harmonic (at the low end)
    the next harmonic up is taken, so the tones are distinct and there are ``points`` of
    them.

    Parameters
    ----------
    f_min_hz, f_max_hz : float
        Lowest and highest tone (Hz), ``0 < f_min < f_max < 1 / (2 step)``.
    points : int
        Number of tones, >= 2.
    step : float
        Sample time (s).
    peak : float
        ``max |d|`` over a period.

    Returns
    -------
    Multisine

    Raises
    ------
    ValueError
        On a grid that does not fit below Nyquist or into the period's harmonics.
    """
    if not (0.0 < f_min_hz < f_max_hz) or f_max_hz >= 0.5 / step:
        raise ValueError(f"need 0 < f_min < f_max < Nyquist {0.5 / step:g} Hz, got "
                         f"{f_min_hz!r}, {f_max_hz!r}")
    if points < 2:
        raise ValueError(f"need at least 2 tones, got {points}")
    n = int(round(1.0 / (f_min_hz * step)))
    f0 = 1.0 / (n * step)
    wanted = np.geomspace(f_min_hz / f0, f_max_hz / f0, points)
    harmonics = []
    for m in np.rint(wanted).astype(int):
        m = max(int(m), harmonics[-1] + 1 if harmonics else 1)
        harmonics.append(m)
    harmonics = np.array(harmonics)
    if harmonics[-1] >= n // 2:
        raise ValueError(f"{points} tones from {f_min_hz:g} Hz do not fit below Nyquist")
    phases = _schroeder(points)
    raw = _unit_sum(harmonics, phases, n)
    return Multisine(harmonics, phases, float(step), n, float(peak),
                     float(peak) / float(np.max(np.abs(raw))), raw)


def _schroeder(count: int) -> np.ndarray:
    i = np.arange(1, count + 1)
    return -math.pi * i * (i - 1) / count   # Schroeder: a low crest factor


def interleaved_multisines(f_min_hz: float, f_max_hz: float, points: int, parts: int,
                           step: float, peak: float) -> list[Multisine]:
    """``parts`` multisines of one period that share no tone, ``points`` tones each.

    The tones of :func:`design_multisine` with ``parts * points`` tones, dealt out in
    turn (the first, the ``parts + 1``-th, ... to the first signal): each signal covers
    the whole band, and injected together into a linear system each one's tones carry
    only its own response, so one run measures ``parts`` loops at once. Each has its own
    Schroeder phases and its own ``peak``.

    Parameters
    ----------
    f_min_hz, f_max_hz, step, peak : float
        As for :func:`design_multisine`.
    points : int
        Tones per signal, >= 2.
    parts : int
        Signals, >= 1 (1: :func:`design_multisine`'s own tones and phases).

    Returns
    -------
    list of Multisine
    """
    if parts < 1:
        raise ValueError(f"need at least 1 signal, got {parts}")
    whole = design_multisine(f_min_hz, f_max_hz, points * parts, step, peak)
    if parts == 1:
        return [whole]
    out = []
    n = whole.period_steps
    for i in range(parts):
        harmonics = whole.harmonics[i::parts]
        phases = _schroeder(len(harmonics))
        raw = _unit_sum(harmonics, phases, n)
        out.append(Multisine(harmonics, phases, whole.step, n, float(peak),
                             float(peak) / float(np.max(np.abs(raw))), raw))
    return out


def two_signal_response(u: np.ndarray, d: np.ndarray, signal: Multisine) -> np.ndarray:
    """``L = -U / V`` at the multisine's tones, ``v = u + d``.

    Parameters
    ----------
    u : numpy.ndarray
        The controller's output at the plant input (its deviation or not: the DC bin is not
        used), over a whole number of periods of steady state.
    d : numpy.ndarray
        The injection over the same samples.
    signal : Multisine
        The injection's design (its period and tones).

    Returns
    -------
    numpy.ndarray of complex
        ``L`` at each tone; the periods' spectra are averaged before the ratio.
    """
    n = signal.period_steps
    if len(u) != len(d) or len(u) < n or len(u) % n:
        raise ValueError(f"u and d must hold the same whole number of periods of {n} samples, "
                         f"got {len(u)} and {len(d)}")
    u = np.asarray(u, float).reshape(-1, n)
    v = u + np.asarray(d, float).reshape(-1, n)
    uf = np.fft.rfft(u, axis=1).mean(axis=0)[signal.harmonics]
    vf = np.fft.rfft(v, axis=1).mean(axis=0)[signal.harmonics]
    return -uf / vf


@dataclass(frozen=True)
class Margins:
    """The margins of one loop.

    Attributes
    ----------
    gain_margin_db : float
        ``-20 log10 |L|`` at the phase crossover (of those on the grid, the one nearest to
        instability); inf if the phase never crosses -180 degrees there.
    gain_margin_hz : float
        Its frequency (Hz); NaN without one.
    phase_margin_deg : float
        ``180 + arg L`` at the gain crossover (the smallest); inf without a crossover.
    phase_margin_hz : float
        Its frequency (Hz).
    delay_margin_s : float
        The smallest pure delay that destabilizes: the least over the gain crossovers of
        phase margin (rad) / crossover frequency (rad/s); 0 for a negative phase margin.
    delay_margin_hz : float
        The crossover it is at (Hz).
    ms : float
        The sensitivity peak ``max |1 / (1 + L)|``: over the points, or between them on
        python-control's interpolation where that is higher.
    ms_hz : float
        Its frequency (Hz).
    """

    gain_margin_db: float
    gain_margin_hz: float
    phase_margin_deg: float
    phase_margin_hz: float
    delay_margin_s: float
    delay_margin_hz: float
    ms: float
    ms_hz: float

    def as_dict(self) -> dict:
        """The fields as a plain dict (``None`` for inf and NaN: JSON has neither)."""
        return {k: (None if not math.isfinite(v) else float(v))
                for k, v in self.__dict__.items()}


def loop_margins(frequencies_hz: np.ndarray, loop: np.ndarray) -> Margins:
    """The margins of a loop given by its frequency response.

    The crossovers are found by python-control's :func:`control.stability_margins` on the
    :func:`control.frd` data (its smooth interpolation between the points); the sensitivity
    peak is the largest over the points themselves.

    Parameters
    ----------
    frequencies_hz : numpy.ndarray
        Increasing frequencies (Hz).
    loop : numpy.ndarray of complex
        ``L`` there.

    Returns
    -------
    Margins
    """
    # python-control, imported here: it takes seconds to import and only margins need it
    import control

    omega = 2.0 * math.pi * np.asarray(frequencies_hz, float)
    loop = np.asarray(loop, complex)
    frd = control.frd(loop, omega)
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(frd, returnall=True)
    gm, pm, wpc, wgc = (np.atleast_1d(np.asarray(a, float)) for a in (gm, pm, wpc, wgc))
    two_pi = 2.0 * math.pi
    if gm.size:
        i = int(np.argmin(np.abs(np.log10(gm))))   # the crossing nearest to |L| = 1
        gain_db, gain_hz = 20.0 * math.log10(gm[i]), wpc[i] / two_pi
    else:
        gain_db, gain_hz = math.inf, math.nan
    if pm.size:
        # Phase margins folded into (-180, 180]: python-control reports 180 + arg L.
        pm = (pm + 180.0) % 360.0 - 180.0
        i = int(np.argmin(pm))
        phase, phase_hz = pm[i], wgc[i] / two_pi
        delays = np.where(pm > 0.0, np.radians(np.mod(pm, 360.0)) / wgc, 0.0)
        j = int(np.argmin(delays))
        delay, delay_hz = float(delays[j]), wgc[j] / two_pi
    else:
        phase, phase_hz, delay, delay_hz = math.inf, math.nan, math.inf, math.nan
    peak, peak_hz = _peak(frequencies_hz, loop, sm, wms)
    return Margins(float(gain_db), float(gain_hz), float(phase), float(phase_hz), delay,
                   float(delay_hz), peak, peak_hz)


def _interpolated_stability(frd, screen: float | None = None
                            ) -> tuple[np.ndarray, np.ndarray]:
    """``(|1 + L|, w)`` at each local minimum of ``|1 + L|`` on python-control's
    interpolation of ``frd``: the stability-margin part of :func:`control.stability_margins`
    for frequency-response data, call for call (``returnall``'s ``SM`` and ``wstab``).

    With ``screen``, only the local minima whose value at the points is within ``screen``
    times the points' least are searched between the points (the others cannot hold the
    peak unless the interpolation dips by that factor between two points)."""
    # python-control and scipy.optimize, imported here: heavy, and only margins need them
    import control
    import scipy as sp

    frd = control.FRD(frd, smooth=True)   # as stability_margins makes it

    def _dstab(w):
        return np.abs(frd(1j * w) + 1.)

    omega = frd.omega
    on_grid = _dstab(omega)
    widx, = np.where(np.diff(np.sign(np.diff(on_grid))) > 0)
    if screen is not None and widx.size:
        near = on_grid[widx + 1] <= screen * float(np.min(on_grid))
        widx = widx[near]
    wstab = np.array([sp.optimize.minimize_scalar(
        _dstab, bracket=(omega[i], omega[i + 1])).x for i in widx])
    wstab = wstab[(wstab >= omega[0]) * (wstab <= omega[-1])]
    return np.abs(frd(1j * wstab) + 1.), wstab


def sensitivity_peak(frequencies_hz: np.ndarray, loop: np.ndarray,
                     screen: float | None = None) -> Margins:
    """Only the sensitivity peak of :func:`loop_margins`, the same number at about half
    the cost (the crossovers are not searched): a :class:`Margins` whose other fields are
    NaN. What the tuning's margin condition needs.

    The interpolated minima of ``|1 + L|`` are found as :func:`control.stability_margins`
    finds them (:func:`_interpolated_stability` repeats its steps on the same
    :func:`control.frd` data), so ``ms`` and ``ms_hz`` equal :func:`loop_margins`'s bit
    for bit (``tests/margins/test_response.py``). With ``screen`` (> 1) only the minima
    within ``screen`` times the least ``|1 + L|`` of the points are searched: the same
    peak unless the interpolation dips by that factor between two points, at a fraction
    of the cost on a loop with many ripples.
    """
    # python-control, imported here: it takes seconds to import and only margins need it
    import control

    omega = 2.0 * math.pi * np.asarray(frequencies_hz, float)
    loop = np.asarray(loop, complex)
    sm, wms = _interpolated_stability(control.frd(loop, omega), screen)
    peak, peak_hz = _peak(frequencies_hz, loop, sm, wms)
    nan = math.nan
    return Margins(nan, nan, nan, nan, nan, nan, peak, peak_hz)


def _peak(frequencies_hz, loop, sm, wms) -> tuple[float, float]:
    """The peak between the points, from the interpolation; never below the points'."""
    sens = 1.0 / np.abs(1.0 + loop)
    k = int(np.argmax(sens))
    peak, peak_hz = float(sens[k]), float(frequencies_hz[k])
    sm, wms = np.atleast_1d(sm), np.atleast_1d(wms)
    if sm.size and float(np.min(sm)) > 0.0 and 1.0 / float(np.min(sm)) > peak:
        i = int(np.argmin(sm))
        peak, peak_hz = 1.0 / float(sm[i]), float(wms[i]) / (2.0 * math.pi)
    return peak, peak_hz


def linearity_deviation(loop: np.ndarray, loop_half: np.ndarray) -> tuple[np.ndarray,
                                                                         np.ndarray]:
    """Per point, how far the response at half the amplitude lies from the full one.

    Returns
    -------
    gain_db : numpy.ndarray
        ``|20 log10 |L_half / L||`` (dB).
    phase_deg : numpy.ndarray
        ``|arg(L_half / L)|`` (degrees, in [0, 180]).
    """
    ratio = np.asarray(loop_half, complex) / np.asarray(loop, complex)
    return np.abs(20.0 * np.log10(np.abs(ratio))), np.abs(np.degrees(np.angle(ratio)))
