"""Tracking-performance metrics of a recorded run (pure numpy, no FMI).

Conventions
-----------
* Time ``t`` is absolute simulation time in seconds, strictly increasing (the recorded
  communication points). The time-weighted integrals weight by this absolute ``t``, as in
  the paper's objective, eq. (47) ``F = int_0^T t e^2(t) dt``; restricting them to a window
  ``[t0, t1]`` changes the limits of integration, not the weight (it is not ``t - t0``).
* Tracking error ``e = reference - measured``, in the unit of the signals (rad, or degrees
  after :attr:`~cam_cosim.scenario.system.Metrics.unit_scale`). Integrals therefore come in
  ``unit*s`` (IAE), ``unit^2*s`` (ISE), ``unit*s^2`` (ITAE), ``unit^2*s^2`` (ITSE).
* Integrals use the trapezoidal rule on the recorded grid. A window edge that falls between
  two samples gets a linearly interpolated sample, so the integral covers exactly
  ``[t0, t1]``. Sample statistics (RMSE, mean and maximum absolute error) use the samples
  inside the window.
* "MAE": the paper writes "root-mean-squared error (RMSE) and maximum absolute error (MAE)".
  Both readings are provided: :func:`max_abs_error` (what the paper's MAE means, and what
  :func:`format_table` prints as "MAE (max |e|)") and :func:`mean_abs_error`.
* Step metrics (overshoot, settling time) take the step from ``initial`` (the measured
  value when the step is applied) to ``target``; both are relative to the step size
  ``|target - initial|``.
* The dominant oscillation of the error in the window (:func:`dominant_oscillation`): the
  frequency (Hz) and amplitude of the largest peak of its spectrum, after removing a
  straight-line trend -- a limit cycle, or the disturbance's frequency when that is what
  the error holds.
"""

from __future__ import annotations

import math
import sys
import textwrap
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from ..errors import Problem, ScenarioError
from ..scenario.schema import ERROR_METRICS, TORQUE_METRICS
from ..scenario.system import Metrics

__all__ = [
    "window_mask", "window_tolerance", "restrict_to_window", "rmse", "mean_abs_error", "max_abs_error", "iae", "ise", "itae", "itse",
    "overshoot", "settling_time", "SETTLING_HOLD_FRACTION", "peak_abs", "step_start", "dominant_oscillation",
    "compute_metrics",
    "torque_reversals", "torque_chatter_rms", "torque_ripple", "saturated_fraction",
    "limit_cycle", "oscillation_trend", "OscillationTrend", "ringing_note",
    "limit_cycle_note", "limit_cycle_lines", "torque_flag", "variant_flag", "format_table", "TABLE_WIDTH",
    "ERROR_METRICS", "TORQUE_METRICS",
]



def _tolerance(*times: float) -> float:
    # Recorded times are start + k*h, so a window edge meant to be on the grid may miss it
    # by a few ulps.
    return 1e-9 * max(1.0, *(abs(x) for x in times))


def window_tolerance(window: tuple[float, float]) -> float:
    """How far (s) a time may miss a window edge and still be on it (a few ulps of the
    grid ``start + k*h``): what :func:`window_mask` and :func:`restrict_to_window` use."""
    return _tolerance(*window)


def window_mask(t, window: tuple[float, float] | None) -> np.ndarray:
    """Boolean mask of the samples with ``t0 <= t <= t1``.

    Parameters
    ----------
    t : array_like
        Sample times (s).
    window : (float, float) or None
        ``(t0, t1)`` in seconds; None selects every sample.

    Returns
    -------
    ndarray of bool
        Same shape as ``t``. Edges are inclusive, with a tolerance of 1e-9 relative.
    """
    t = np.asarray(t, dtype=float)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    t0, t1 = window
    tol = _tolerance(t0, t1)
    return (t >= t0 - tol) & (t <= t1 + tol)


def restrict_to_window(t, f, window: tuple[float, float] | None):
    """Samples of ``f(t)`` inside the window, with interpolated samples at inner edges.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    f : array_like
        Samples, same shape.
    window : (float, float) or None
        ``(t0, t1)`` in seconds; None keeps everything.

    Returns
    -------
    (ndarray, ndarray)
        Times and values. An edge strictly inside the recorded span but not on a sample
        gets a linearly interpolated sample, so that integrals cover exactly ``[t0, t1]``.
    """
    t = np.asarray(t, dtype=float)
    f = np.asarray(f, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise ValueError(f"t and the signal must be 1-D arrays of one length, got shapes "
                         f"{t.shape} and {f.shape}")
    if window is None or t.size == 0:
        return t, f
    t0, t1 = window
    tol = _tolerance(t0, t1)
    inside = window_mask(t, window)
    tw, fw = t[inside], f[inside]
    # Add an edge sample when the edge lies strictly inside the recorded span but not on
    # a sample.
    if t[0] < t0 - tol and t0 < t[-1] and (tw.size == 0 or tw[0] > t0 + tol):
        tw = np.concatenate(([t0], tw))
        fw = np.concatenate(([np.interp(t0, t, f)], fw))
    if t[-1] > t1 + tol and t1 > t[0] and (tw.size == 0 or tw[-1] < t1 - tol):
        tw = np.concatenate((tw, [t1]))
        fw = np.concatenate((fw, [np.interp(t1, t, f)]))
    return tw, fw


def _trapezoid(t: np.ndarray, g: np.ndarray) -> float:
    if t.size == 0:
        return math.nan
    if t.size == 1:
        return 0.0
    return float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(t)))


def rmse(e) -> float:
    """Root-mean-squared error ``sqrt(mean(e^2))`` over the samples.

    Parameters
    ----------
    e : array_like
        Error samples, in the signal's unit.

    Returns
    -------
    float
        RMSE in the signal's unit; NaN if there are no samples.
    """
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e * e))) if e.size else math.nan


def mean_abs_error(e) -> float:
    """Mean absolute error ``mean(|e|)`` over the samples.

    Parameters
    ----------
    e : array_like
        Error samples, in the signal's unit.

    Returns
    -------
    float
        In the signal's unit; NaN if there are no samples.
    """
    e = np.asarray(e, dtype=float)
    return float(np.mean(np.abs(e))) if e.size else math.nan


def max_abs_error(e) -> float:
    """Maximum absolute error ``max(|e|)`` over the samples: the paper's "MAE".

    Parameters
    ----------
    e : array_like
        Error samples, in the signal's unit.

    Returns
    -------
    float
        In the signal's unit; NaN if there are no samples.
    """
    e = np.asarray(e, dtype=float)
    return float(np.max(np.abs(e))) if e.size else math.nan


def iae(t, e, window: tuple[float, float] | None = None) -> float:
    """Integral of absolute error ``int |e| dt`` (unit*s).

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    e : array_like
        Error samples.
    window : (float, float), optional
        Integration limits ``(t0, t1)`` in seconds; default the whole record.

    Returns
    -------
    float
        NaN if the window holds no data.
    """
    tw, ew = restrict_to_window(t, e, window)
    return _trapezoid(tw, np.abs(ew))


def ise(t, e, window: tuple[float, float] | None = None) -> float:
    """Integral of squared error ``int e^2 dt``.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    e : array_like
        Error samples.
    window : (float, float), optional
        Integration limits ``(t0, t1)`` in seconds; default the whole record.

    Returns
    -------
    float
        In unit^2*s; NaN if the window holds no data.
    """
    tw, ew = restrict_to_window(t, e, window)
    return _trapezoid(tw, ew * ew)


def itae(t, e, window: tuple[float, float] | None = None) -> float:
    """Integral of time-weighted absolute error ``int t |e| dt``.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing: absolute simulation time, which is also the weight
        inside a window.
    e : array_like
        Error samples.
    window : (float, float), optional
        Integration limits ``(t0, t1)`` in seconds; default the whole record.

    Returns
    -------
    float
        In unit*s^2; NaN if the window holds no data.
    """
    tw, ew = restrict_to_window(t, e, window)
    return _trapezoid(tw, tw * np.abs(ew))


def itse(t, e, window: tuple[float, float] | None = None) -> float:
    """Integral of time-weighted squared error ``int t e^2 dt``, the paper's eq. (47).

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing: absolute simulation time, which is also the weight
        inside a window.
    e : array_like
        Error samples.
    window : (float, float), optional
        Integration limits ``(t0, t1)`` in seconds; default the whole record.

    Returns
    -------
    float
        In unit^2*s^2; NaN if the window holds no data.
    """
    tw, ew = restrict_to_window(t, e, window)
    return _trapezoid(tw, tw * ew * ew)


def overshoot(y, target: float, initial: float = 0.0) -> float:
    """Overshoot of a step response, in percent of the step size.

    Parameters
    ----------
    y : array_like
        Response samples from the step on, in the signal's unit.
    target : float
        Final (reference) value after the step.
    initial : float
        Value when the step was applied.

    Returns
    -------
    float
        ``100 * max(0, max(s * (y - target))) / |target - initial|`` with ``s`` the sign of
        the step; 0 for a response that never passes the target; NaN for a zero step or
        no samples.
    """
    y = np.asarray(y, dtype=float)
    size = target - initial
    if y.size == 0 or size == 0:
        return math.nan
    beyond = np.max(np.sign(size) * (y - target))
    return float(100.0 * max(0.0, beyond) / abs(size))


#: :func:`settling_time`: a response counts as settled only if it stays in the band for at
#: least this fraction of the record after its last entry; one that entered in the last
#: samples is "not settled" (nothing says it would stay).
SETTLING_HOLD_FRACTION = 0.05


def settling_time(t, y, target: float, initial: float = 0.0, band: float = 0.02,
                  hold: float = SETTLING_HOLD_FRACTION) -> float:
    """Time after which a step response stays within ``band`` of the step size.

    Parameters
    ----------
    t : array_like
        Sample times (s) from the step on; ``t[0]`` is the moment of the step.
    y : array_like
        Response samples.
    target, initial : float
        Values after and before the step.
    band : float
        Half-width of the band around ``target`` as a fraction of ``|target - initial|``
        (0.02 is the usual 2 % band).
    hold : float
        The least time in the band after the last entry, as a fraction of the record
        (``t[-1] - t[0]``), for the response to count as settled.

    Returns
    -------
    float
        Seconds from ``t[0]`` to the last entry into the band (interpolated linearly between
        samples); 0 if always inside; ``inf`` ("not settled") if outside at the last sample
        or inside for less than ``hold`` of the record; NaN for a zero step or no samples.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    size = abs(target - initial)
    if y.size == 0 or size == 0:
        return math.nan
    limit = band * size
    dev = np.abs(y - target)
    outside = np.flatnonzero(dev > limit)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == y.size - 1:
        return math.inf
    frac = (dev[last] - limit) / (dev[last] - dev[last + 1])
    entry = float(t[last] + frac * (t[last + 1] - t[last]))
    if t[-1] - entry < hold * (t[-1] - t[0]):
        return math.inf   # only the last samples are inside: nothing says it stays
    return entry - float(t[0])


#: Beyond this |error| (2^500, about 3e150) :func:`dominant_oscillation` scales the error
#: down before its FFT, which would overflow on a diverged run's 1e300.
_FFT_SAFE = 2.0 ** 500


def dominant_oscillation(t, e, window: tuple[float, float] | None = None
                         ) -> tuple[float, float]:
    """Frequency (Hz) and amplitude of the largest sinusoid in ``e`` over the window.

    The samples in the window (a uniform grid) lose their least-squares straight line, get
    a Hann window, and the largest peak of the spectrum above the lowest frequency bin is
    refined by a parabola through the log magnitudes of its bin and its neighbours. The
    amplitude is that of a sinusoid giving that peak (``2 |X| / sum(w)``, scalloping
    corrected by the same parabola).

    Parameters
    ----------
    t : array_like
        Time (s), uniformly spaced.
    e : array_like
        Error samples.
    window : (float, float), optional

    Returns
    -------
    (float, float)
        ``(frequency, amplitude)``; ``(nan, 0.0)`` for fewer than 16 samples or an error
        without oscillation (a straight line, zero).
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    mask = window_mask(t, window)
    t, e = t[mask], e[mask]
    n = len(t)
    if n < 16 or not np.isfinite(e).all():
        return math.nan, 0.0
    dt = (t[-1] - t[0]) / (n - 1)
    a, b = np.polyfit(t - t[0], e, 1)
    x = e - (a * (t - t[0]) + b)
    if not np.any(np.abs(x) > 1e-14 * max(1.0, float(np.max(np.abs(e))))):
        return math.nan, 0.0
    # A diverging run's error can reach 1e300 and more, where the FFT overflows: such an
    # error is scaled down by a power of two (exact), and its amplitude scaled back.
    top = float(np.max(np.abs(x)))
    scale = 2.0 ** (math.frexp(top)[1] - 1) if top > _FFT_SAFE else 1.0
    if scale != 1.0:
        x = x / scale
    w = np.hanning(n)
    spectrum = np.abs(np.fft.rfft(x * w))
    k = 2 + int(np.argmax(spectrum[2:])) if len(spectrum) > 3 else 1
    shift, peak = 0.0, spectrum[k]
    if 1 <= k < len(spectrum) - 1 and min(spectrum[k - 1:k + 2]) > 0:
        la, lb, lc = np.log(spectrum[k - 1:k + 2])
        denom = la - 2 * lb + lc
        # the parabola's vertex, where bin k is a peak of its neighbours (at k = 2 bin 1,
        # left out of the search, can be higher: a vertex far off, an exp that overflows)
        if denom < 0 and la <= lb and lc <= lb:
            shift = 0.5 * (la - lc) / denom
            peak = math.exp(lb - 0.25 * (la - lc) * shift)
    amplitude = 2.0 * peak / w.sum()
    if scale != 1.0:
        amplitude = min(amplitude * scale, sys.float_info.max)
    return float((k + shift) / (n * dt)), float(amplitude)


def peak_abs(u) -> float:
    """Peak absolute value ``max(|u|)``, e.g. of a joint torque.

    Parameters
    ----------
    u : array_like
        Samples, in their own unit (N m for joint torques).

    Returns
    -------
    float
        In the unit of ``u``; NaN if there are no samples.
    """
    u = np.asarray(u, dtype=float)
    return float(np.max(np.abs(u))) if u.size else math.nan



#: The frequency (Hz) above which :func:`torque_ripple` counts a torque's content.
RIPPLE_CUTOFF_HZ = 5.0

#: :func:`limit_cycle`: the smallest ripple (the torque's unit, N m) called a limit cycle;
#: the lag (s) at which its phase must still be coherent, and the least normalised
#: autocorrelation there; the half-width (Hz) of the band around its frequency whose
#: envelope is measured, and the largest coefficient of variation of that envelope (a cycle
#: keeps its amplitude; a resonance driven by noise does not).
LIMIT_CYCLE_MIN_RIPPLE = 0.1
LIMIT_CYCLE_LAG_S = 0.2
LIMIT_CYCLE_COHERENCE = 0.35
LIMIT_CYCLE_BAND_HZ = 3.0
LIMIT_CYCLE_ENVELOPE_CV = 0.4

#: :func:`oscillation_trend`: the smallest RMS (the torque's unit) of the content above
#: :data:`RIPPLE_CUTOFF_HZ` whose trend is judged (below it, rounding); the least growth
#: or decay rate (1/s) that counts as one; how many standard errors of the fitted rate it
#: must stand clear of zero; the largest scatter (standard deviation, in nepers) of the
#: log-envelope about its fitted line for the fit to count (a noise-driven envelope,
#: Rayleigh-distributed, scatters by about 0.6); and the ratio of the envelope's mean over
#: the last and the first fifth of the window beyond which it grew or decayed whatever the
#: fit (a growth that reaches the torque limit inside the window, then holds).
TREND_MIN_RMS = 1e-6
TREND_MIN_RATE = 0.02
TREND_SIGNIFICANCE = 3.0
TREND_FIT_SCATTER = 0.25
TREND_RATIO = 2.0


def torque_reversals(t, u, window: tuple[float, float] | None = None) -> float:
    """How often a signal reverses direction, per second: the chatter count of a torque.

    A reversal is where the increment changes sign, counted over the increments larger
    than ``1e-9 * max(1, max|u|)`` (rounding noise of a constant is not a reversal, and a
    torque held over several recorded samples -- a controller slower than the recording
    -- is counted by its changes). A smooth oscillation of ``f`` Hz reverses ``2 f`` times
    a second; a torque that alternates at every control step reverses once per step
    (10 000 /s at 0.1 ms).

    Count it on a recording at the control step or finer: a coarser recording samples an
    alternating torque at every other or tenth step and hides the alternation.

    Parameters
    ----------
    t : array_like
        Times (s), strictly increasing.
    u : array_like
        Samples (N m for a joint torque).
    window : (float, float), optional
        Count the reversals at samples inside ``[t0, t1]`` and divide by its length.

    Returns
    -------
    float
        Reversals per second; NaN with fewer than three samples.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    mask = window_mask(t, window)
    idx = np.flatnonzero(mask)
    if idx.size < 3:
        return math.nan
    seg = u[idx[0]:idx[-1] + 1]
    du = np.diff(seg)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(seg))))
    du = du[np.abs(du) > tol]
    turns = du[:-1] * du[1:] < 0.0
    span = float(t[idx[-1]] - t[idx[0]])
    return float(np.count_nonzero(turns)) / span if span > 0 else math.nan


def _changes(seg: np.ndarray) -> np.ndarray:
    """The samples of ``seg`` where it changes (a held value counted once)."""
    tol = 1e-9 * max(1.0, float(np.max(np.abs(seg)))) if seg.size else 0.0
    keep = np.ones(seg.size, dtype=bool)
    keep[1:] = np.abs(np.diff(seg)) > tol
    return seg[keep]


def torque_chatter_rms(t, u, window: tuple[float, float] | None = None) -> float:
    """Amplitude of the sample-to-sample zig-zag of a signal: RMS of ``u_k - (u_{k-1} +
    u_{k+1}) / 2`` over the window, in the unit of ``u``.

    A smooth torque gives about ``h**2 |u''| / 2`` (close to 0); one that alternates
    between ``+a`` and ``-a`` at every control step gives ``2 a``. A value held over several
    recorded samples counts once (the zig-zag is that of the controller's own samples).
    Like :func:`torque_reversals`, it means something only on a recording at the control
    step or finer.

    Returns
    -------
    float
        NaN with fewer than three samples in the window.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    idx = np.flatnonzero(window_mask(t, window))
    if idx.size < 3:
        return math.nan
    seg = _changes(u[idx[0]:idx[-1] + 1])
    if seg.size < 3:
        return 0.0
    z = seg[1:-1] - 0.5 * (seg[:-2] + seg[2:])
    return float(np.sqrt(np.mean(z * z)))


def torque_ripple(t, u, window: tuple[float, float] | None = None,
                  cutoff: float = RIPPLE_CUTOFF_HZ) -> float:
    """RMS of a signal's content above ``cutoff`` Hz over the window: the oscillation a
    sample-level chatter count misses.

    :func:`torque_reversals` and :func:`torque_chatter_rms` see a torque that alternates
    at every control step; a limit cycle of a few tens of hertz between the torque limits
    is smooth from sample to sample and passes both, but it is no "smooth control signal".
    The ripple measures it: the window's samples, less their least-squares straight line,
    are transformed (real FFT) and the power of the bins above ``cutoff`` summed
    (Parseval). A sine of amplitude ``a`` at ``f > cutoff`` gives ``a / sqrt(2)``; the
    paper's disturbance ``2 cos(pi t)`` (0.5 Hz) and a step response's slow settling give
    about 0; a torque that alternates at every step gives about its amplitude. Content
    that the disturbance itself brings (Case C's noise, held for 0.1 s, has a broad
    spectrum) counts too: compare controllers on the same disturbance.

    Parameters
    ----------
    t : array_like
        Times (s), uniformly spaced (a recording).
    u : array_like
        Samples (N m for a joint torque).
    window : (float, float), optional
        The samples inside ``[t0, t1]``.
    cutoff : float
        Hz, > 0; default :data:`RIPPLE_CUTOFF_HZ`, ten times the paper's disturbance.

    Returns
    -------
    float
        In the unit of ``u``; NaN with fewer than four samples in the window.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    idx = np.flatnonzero(window_mask(t, window))
    if idx.size < 4:
        return math.nan
    seg = u[idx[0]:idx[-1] + 1]
    ts = t[idx[0]:idx[-1] + 1]
    n = seg.size
    dt = float(ts[-1] - ts[0]) / (n - 1)
    if not dt > 0.0:
        return math.nan
    x = (ts - ts[0]) / (ts[-1] - ts[0]) - 0.5
    slope = float(np.dot(x, seg - seg.mean()) / np.dot(x, x))
    r = seg - seg.mean() - slope * x
    spectrum = np.fft.rfft(r)
    freqs = np.fft.rfftfreq(n, dt)
    power = np.abs(spectrum) ** 2
    # Parseval: mean(r**2) = (|X0|^2 + 2 sum |Xk|^2 (+ |X_n/2|^2 counted once)) / n^2
    weight = np.full(power.size, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    high = freqs > cutoff
    return float(np.sqrt(np.sum(weight[high] * power[high]) / (n * n)))


def saturated_fraction(t, u, level: float | None,
                       window: tuple[float, float] | None = None) -> float:
    """Fraction of the window's samples at or above a saturation level, ``|u| >= level``.

    Parameters
    ----------
    t : array_like
        Times (s) of the samples.
    u : array_like
        Samples (N m for a joint torque).
    level : float or None
        The level (unit of ``u``, > 0), e.g. just below a controller's torque limit; None
        gives NaN (no level known).
    window : (float, float), optional
        The samples inside ``[t0, t1]``.

    Returns
    -------
    float
        In [0, 1]; NaN without a level or without samples in the window.
    """
    if level is None:
        return math.nan
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    seg = u[window_mask(t, window)]
    if seg.size == 0:
        return math.nan
    return float(np.count_nonzero(np.abs(seg) >= level)) / seg.size


class OscillationTrend(NamedTuple):
    """What the envelope of a torque's oscillation does over a window
    (:func:`oscillation_trend`).

    Attributes
    ----------
    frequency : float
        The strongest frequency above :data:`RIPPLE_CUTOFF_HZ` (Hz).
    rate : float
        The slope of the log-envelope (1/s): the oscillation grows as ``exp(rate t)``;
        negative when it decays.
    kind : str
        ``"growing"``, ``"decaying"`` or ``"steady"`` (neither shown: it keeps its
        amplitude, or its envelope is too irregular to tell).
    coherent : bool
        Whether it keeps its phase over :data:`LIMIT_CYCLE_LAG_S` (test 2 of
        :func:`limit_cycle`).
    envelope_cv : float
        The envelope's coefficient of variation over the window (test 3 of
        :func:`limit_cycle`).
    """

    frequency: float
    rate: float
    kind: str
    coherent: bool
    envelope_cv: float


def oscillation_trend(t, u, window: tuple[float, float] | None = None
                      ) -> OscillationTrend | None:
    """Whether a signal's oscillation above :data:`RIPPLE_CUTOFF_HZ` grows, decays or holds
    its amplitude over the window.

    The content above the cutoff is found as :func:`torque_ripple` finds it (the window's
    samples less their straight line, transformed); its strongest frequency gives the band
    of :data:`LIMIT_CYCLE_BAND_HZ` whose envelope (the modulus of the analytic signal, the
    window less 5 % at each end) is measured. A straight line fitted to the envelope's
    logarithm gives the rate ``r`` (1/s), ``envelope ~ exp(r t)``. The oscillation is

    * **growing** when it keeps its phase (the coherence test of :func:`limit_cycle`) and
      either the fit is clean (log-envelope scatter at most :data:`TREND_FIT_SCATTER`) with
      ``r`` at least :data:`TREND_MIN_RATE` and :data:`TREND_SIGNIFICANCE` standard errors
      above zero, or the envelope's mean over the window's last fifth is at least
      :data:`TREND_RATIO` times that over its first fifth;
    * **decaying** by the same tests with the signs reversed;
    * **steady** otherwise.

    Measured on the 600 Monte Carlo runs of ``case_b_montecarlo.toml`` replayed to 20 s
    (docs/cases.md, "Margin"): over the 1-5 s window, the loops that ring down have
    ``r`` = -0.04 to -1.2 /s; those that cycle -0.000 to +0.07 /s where the cycle holds the
    torque limit over the window (the larger values where it reaches the limit early in
    it) and +0.004 to +0.48 /s where it is still growing.

    Parameters
    ----------
    t : array_like
        Times (s), uniformly spaced (a recording).
    u : array_like
        Samples (N m for a joint torque).
    window : (float, float), optional
        The samples inside ``[t0, t1]``.

    Returns
    -------
    OscillationTrend or None
        None with fewer than 16 samples in the window, or no content above the cutoff
        larger than :data:`TREND_MIN_RMS`.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    idx = np.flatnonzero(window_mask(t, window))
    if idx.size < 16:
        return None
    ts, seg = t[idx[0]:idx[-1] + 1], u[idx[0]:idx[-1] + 1]
    n = seg.size
    dt = float(ts[-1] - ts[0]) / (n - 1)
    if not dt > 0.0:
        return None
    x = seg - np.polyval(np.polyfit(ts - ts[0], seg, 1), ts - ts[0])
    spectrum = np.fft.rfft(x)
    freqs = np.fft.rfftfreq(n, dt)
    spectrum[freqs <= RIPPLE_CUTOFF_HZ] = 0.0
    high = np.fft.irfft(spectrum, n)
    if not float(np.sqrt(np.mean(high * high))) > TREND_MIN_RMS:
        return None
    peak = float(freqs[int(np.argmax(np.abs(spectrum)))])
    r = np.fft.irfft(np.abs(np.fft.rfft(high, 2 * n)) ** 2, 2 * n)[:n]
    r = r / r[0] * n / (n - np.arange(n))
    lag = int(round(min(LIMIT_CYCLE_LAG_S, 0.25 * (ts[-1] - ts[0])) / dt))
    period = int(math.ceil(1.0 / (peak * dt))) + 1
    coherent = float(np.max(r[lag:lag + period])) >= LIMIT_CYCLE_COHERENCE
    band = spectrum.copy()
    band[np.abs(freqs - peak) > LIMIT_CYCLE_BAND_HZ] = 0.0
    analytic = np.zeros(n, dtype=complex)      # positive frequencies doubled, DC once
    analytic[:band.size] = 2.0 * band
    analytic[0] = band[0]
    if n % 2 == 0:
        analytic[band.size - 1] = band[-1]
    envelope = np.abs(np.fft.ifft(analytic))
    edge = n // 20
    envelope, te = envelope[edge:n - edge], ts[edge:n - edge]
    cv = float(np.std(envelope)) / float(np.mean(envelope))
    # The log-envelope's straight line, its scatter and the rate's standard error (the
    # envelope's samples are correlated over about 1 / (2 band) s, which sets how many
    # of them are independent).
    tc = te - te.mean()
    log_env = np.log(np.maximum(envelope, 1e-300))
    rate, offset = np.polyfit(tc, log_env, 1)
    scatter = float(np.std(log_env - (rate * tc + offset)))
    independent = max(3.0, (te[-1] - te[0]) * 2.0 * LIMIT_CYCLE_BAND_HZ)
    stderr = scatter / (float(np.std(tc)) * math.sqrt(independent))
    fifth = max(1, envelope.size // 5)
    ratio = float(np.mean(envelope[-fifth:])) / max(float(np.mean(envelope[:fifth])), 1e-300)
    clean = scatter <= TREND_FIT_SCATTER and abs(rate) >= max(TREND_MIN_RATE,
                                                              TREND_SIGNIFICANCE * stderr)
    kind = "steady"
    if coherent and rate > 0.0 and (clean or ratio >= TREND_RATIO):
        kind = "growing"
    elif coherent and rate < 0.0 and (clean or ratio <= 1.0 / TREND_RATIO):
        kind = "decaying"
    return OscillationTrend(peak, float(rate), kind, coherent, cv)


def limit_cycle(t, u, window: tuple[float, float] | None = None,
                ripple: float | None = None,
                trend: OscillationTrend | None = None) -> tuple[float, float] | None:
    """A limit cycle of a signal over the window -- a sustained, phase-coherent oscillation,
    or one that grows -- if it holds one.

    A limit cycle (the cable loop oscillating between the torque limits, say) is told apart
    from a torque that merely passes on a broadband disturbance, rings at a lightly damped
    mode that noise keeps excited, or rings down after a step, by what its envelope does
    (:func:`oscillation_trend`):

    * an oscillation that **grows** over the window is flagged, whatever its amplitude
      there: the loop is unstable and the torque limit will bound it (the Monte Carlo arms
      104 and 199 of ``case_b_montecarlo.toml`` under PID grow from 0.6 N m at 1 s to a
      cycle between the limits at 4.5 s);
    * one that **decays** is not a limit cycle, however large (it is reported as ringing,
      with its rate: :func:`ringing_note`);
    * one whose amplitude is **steady** is a limit cycle when the three tests hold:

      1. **size**: the ripple (:func:`torque_ripple`, the RMS above
         :data:`RIPPLE_CUTOFF_HZ`) is at least :data:`LIMIT_CYCLE_MIN_RIPPLE`;
      2. **coherence**: the content above the cutoff keeps its phase. Its normalised
         autocorrelation (unbiased, 1 at lag 0) reaches at least
         :data:`LIMIT_CYCLE_COHERENCE` within one period of the strongest frequency after a
         lag of :data:`LIMIT_CYCLE_LAG_S` (a quarter of the window if that is shorter).
         Measured on this project's runs: the cable loop's limit cycles stay at 0.46-1.0
         there (the lower values where noise or a slow disturbance modulates their
         frequency by +-1 Hz); a 22 Hz mode driven by white or held Gaussian noise stays
         below 0.16 at a damping ratio of 0.1-0.2 and below 0.34 at 0.05 (a mode that
         lightly damped is nearly a cycle);
      3. **constant amplitude**: the envelope of the content within
         :data:`LIMIT_CYCLE_BAND_HZ` of that frequency, over the window less 5 % at each
         end, has a coefficient of variation (standard deviation over mean) below
         :data:`LIMIT_CYCLE_ENVELOPE_CV`. A narrow-band Gaussian process has a Rayleigh
         envelope, whose coefficient of variation is ``sqrt(4/pi - 1) = 0.52``. Measured on
         this project's runs: the cable loop's cycles stay at 0.00-0.35 (the upper values
         under Case C's noise); closed loops that Case C's noise keeps ringing at their
         lightly damped mode (and that settle without it) at 0.48-0.85.

    Parameters
    ----------
    t : array_like
        Times (s), uniformly spaced (a recording).
    u : array_like
        Samples (N m for a joint torque).
    window : (float, float), optional
        The samples inside ``[t0, t1]``.
    ripple : float, optional
        :func:`torque_ripple` of ``u`` over the window, where the caller has it already
        (None: computed here).
    trend : OscillationTrend, optional
        :func:`oscillation_trend` of ``u`` over the window, where the caller has it already
        (None: computed here).

    Returns
    -------
    (float, float) or None
        ``(frequency, ripple)``: the strongest frequency above the cutoff (Hz) and the
        ripple (unit of ``u``); None if the signal holds no limit cycle, or the window has
        fewer than 16 samples.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    idx = np.flatnonzero(window_mask(t, window))
    if idx.size < 16:
        return None
    ts, seg = t[idx[0]:idx[-1] + 1], u[idx[0]:idx[-1] + 1]
    if ripple is None:
        ripple = torque_ripple(ts, seg)
    if trend is None:
        trend = oscillation_trend(ts, seg)
    if trend is None:
        return None
    if trend.kind == "growing":
        return trend.frequency, ripple
    if trend.kind == "decaying" or not ripple >= LIMIT_CYCLE_MIN_RIPPLE:
        return None
    if not (trend.coherent and trend.envelope_cv < LIMIT_CYCLE_ENVELOPE_CV):
        return None
    return trend.frequency, ripple


#: :func:`limit_cycle_note`: the fraction of the metrics window at the torque limit from
#: which a torque that holds no limit cycle is flagged as riding its limit (bang-bang
#: chatter, or a saturated drift): a tenth of the window.
SATURATED_FLAG_FRACTION = 0.1


def _number(torque: Mapping, key: str) -> float | None:
    value = torque.get(key)
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def torque_flag(torque: Mapping) -> str | None:
    """What is not smooth about one torque: ``"limit cycle"`` (:func:`limit_cycle` saw one),
    ``"at the limit"`` (no cycle, but at the limit for at least
    :data:`SATURATED_FLAG_FRACTION` of the window), or None (smooth).

    Parameters
    ----------
    torque : mapping
        One torque's entry of :func:`compute_metrics` (``limit_cycle_hz``,
        ``saturated_fraction``).
    """
    if _number(torque, "limit_cycle_hz") is not None:
        return "limit cycle"
    sat = _number(torque, "saturated_fraction")
    if sat is not None and sat >= SATURATED_FLAG_FRACTION:
        return "at the limit"
    return None


def variant_flag(result: Mapping) -> str | None:
    """The flag of a variant's metrics (:func:`compute_metrics`): ``"limit cycle"`` if a
    torque limit-cycles, else ``"at the limit"`` if one rides its limit, else None."""
    flags = {torque_flag(t) for t in (result.get("torques") or {}).values()
             if isinstance(t, Mapping)}
    return next((f for f in ("limit cycle", "at the limit") if f in flags), None)


def limit_cycle_note(torque: Mapping, unit: str = "N m") -> str | None:
    """The flag of one torque's metrics, or None when it is smooth.

    ``"limit cycle 22.2 Hz, ripple 4.8 N m, at the limit 40 % of the time"`` when
    :func:`limit_cycle` saw one; ``"at the limit 86 % of the time, ripple 4.7 N m"`` when
    the torque holds no cycle but spends at least :data:`SATURATED_FLAG_FRACTION` of the
    window at its limit (an irregular bang-bang chatter, say).

    Parameters
    ----------
    torque : mapping
        One torque's entry of :func:`compute_metrics` (``limit_cycle_hz``,
        ``ripple_rms``, ``saturated_fraction``).
    unit : str
        The torque's unit, for the text.

    Returns
    -------
    str or None
    """
    flag = torque_flag(torque)
    if flag is None:
        return None
    hz, ripple, sat = (_number(torque, k) for k in ("limit_cycle_hz", "ripple_rms",
                                                    "saturated_fraction"))
    rip = "" if ripple is None else f"ripple {ripple:.2g} {unit}"
    if flag == "limit cycle":
        text = f"limit cycle {hz:.3g} Hz"
        rate = _number(torque, "oscillation_rate_per_s")
        if rate is not None and rate > 0.0:
            text += f", growing at {rate:.2g} /s"
        text += f", {rip}" if rip else ""
        if sat is not None and sat > 0.0:
            text += f", at the limit {100.0 * sat:.0f} % of the time"
        return text
    return f"at the limit {100.0 * sat:.0f} % of the time" + (f", {rip}" if rip else "")


def ringing_note(torque: Mapping, unit: str = "N m") -> str | None:
    """What a torque's decaying oscillation is, or None when it holds none.

    ``"ringing 21.5 Hz decaying at 0.17 /s (half-life 4.1 s), ripple 0.69 N m"``: an
    oscillation whose envelope decays over the window (:func:`oscillation_trend`) is no
    limit cycle, however large; this says how fast it dies out. Said of a ringing whose
    ripple is at least :data:`LIMIT_CYCLE_MIN_RIPPLE` (the size a cycle is flagged from):
    a smooth loop's residue rings down too.

    Parameters
    ----------
    torque : mapping
        One torque's entry of :func:`compute_metrics` (``oscillation_hz``,
        ``oscillation_rate_per_s``, ``ripple_rms``).
    unit : str
        The torque's unit, for the text.
    """
    hz, rate, ripple = (_number(torque, k) for k in ("oscillation_hz",
                                                     "oscillation_rate_per_s",
                                                     "ripple_rms"))
    if (hz is None or rate is None or not rate < 0.0 or ripple is None
            or not ripple >= LIMIT_CYCLE_MIN_RIPPLE or torque_flag(torque) is not None):
        return None
    text = (f"ringing {hz:.3g} Hz decaying at {-rate:.2g} /s "
            f"(half-life {math.log(2.0) / -rate:.2g} s)")
    return text + (f", ripple {ripple:.2g} {unit}" if ripple is not None else "")


def step_start(reference) -> int | None:
    """Index at which a step reference reaches its final value, or None if not a step.

    A step is a signal that is constant, or constant at one value and then at another.

    Parameters
    ----------
    reference : array_like
        Reference samples.

    Returns
    -------
    int or None
        0 for a constant reference (a step applied at the first sample); the first index
        of the final level for a two-level signal; None for anything else (ramps,
        trajectories), for which step metrics do not apply.
    """
    r = np.asarray(reference, dtype=float)
    if r.size == 0 or not np.all(np.isfinite(r)):
        return None
    tol = 1e-12 * max(1.0, float(np.max(np.abs(r))))
    differs = np.flatnonzero(np.abs(r - r[-1]) > tol)
    if differs.size == 0:
        return 0
    k = int(differs[-1]) + 1
    before = r[:k]
    if np.all(np.abs(before - before[0]) <= tol):
        return k
    return None


def _column(data: np.ndarray, name: str, key: str) -> np.ndarray:
    names = data.dtype.names or ()
    if name not in names:
        raise ScenarioError([Problem("<recorded data>", key,
                                     f"signal {name!r} is not in the recorded data "
                                     f"(columns: {', '.join(names)})")])
    return np.asarray(data[name], dtype=float)


def compute_metrics(data: np.ndarray, metrics: Metrics) -> dict:
    """Compute the ``[metrics]`` of one recorded run.

    Parameters
    ----------
    data : numpy structured array
        The recorded result: a ``time`` column (s) and one column per ``instance.variable``.
    metrics : Metrics
        Error signals, window, torque signals, settling band and unit.

    Returns
    -------
    dict
        ``{"unit": str, "window": [t0, t1] or None, "errors": {name: {key: float}}, "torques":
        {signal: {key: float}}}`` with the keys of :data:`TORQUE_METRICS`. An error signal with
        a window or a unit of its own is measured over that window and reported in that unit
        (``errors[name]["window"]``, ``errors[name]["unit"]``). Error keys are those of
        :data:`ERROR_METRICS`: RMSE, max/mean absolute error and the integrals over the window,
        in ``unit`` (errors are multiplied by ``unit_scale``); overshoot (%) and settling time
        (s after the step) over the whole record from the step, NaN when the reference is not a
        step; a window without samples (a run stopped early) gives NaN. Peak torque is over the
        whole record, unscaled (N m for joint torques); the chatter of a torque
        (:func:`torque_reversals`, :func:`torque_chatter_rms`), its ripple
        (:func:`torque_ripple`), the fraction of the window at the limit
        (:func:`saturated_fraction` at ``metrics.saturation_level``, NaN without one) and the
        fundamental of a limit cycle (:func:`limit_cycle`, Hz; NaN when there is none) over the
        window, at the recording interval; the frequency (Hz) and the envelope's rate (1/s,
        > 0 growing, < 0 decaying) of an oscillation that grows or decays over the window
        (:func:`oscillation_trend`; NaN for one that holds its amplitude, or none).

    Raises
    ------
    ScenarioError
        If a signal named in ``metrics`` is not a column of ``data``.
    """
    t = _column(data, "time", "time")
    errors: dict[str, dict[str, float]] = {}
    for i, sig in enumerate(metrics.errors):
        window = metrics.window_of(sig)
        scale, _ = metrics.unit_of(sig)
        mask = window_mask(t, window)
        r = scale * _column(data, sig.reference, f"metrics.errors[{i}].reference")
        y = scale * _column(data, sig.measured, f"metrics.errors[{i}].measured")
        e = r - y
        values = {
            "rmse": rmse(e[mask]),
            "max_abs_error": max_abs_error(e[mask]),
            "mean_abs_error": mean_abs_error(e[mask]),
            "iae": iae(t, e, window),
            "ise": ise(t, e, window),
            "itae": itae(t, e, window),
            "itse": itse(t, e, window),
            "overshoot_percent": math.nan,
            "settling_time": math.nan,
        }
        values["dominant_hz"], values["dominant_amplitude"] = dominant_oscillation(t, e,
                                                                                  window)
        k = step_start(r)
        if k is not None:
            target, initial = float(r[-1]), float(y[k])
            values["overshoot_percent"] = overshoot(y[k:], target, initial)
            values["settling_time"] = settling_time(t[k:], y[k:], target, initial,
                                                    metrics.settling_band)
        if sig.window is not None:
            values["window"] = list(sig.window)
        if sig.unit is not None:
            values["unit"] = sig.unit
        errors[sig.name] = values
    torques = {}
    for i, name in enumerate(metrics.torques):
        u = _column(data, name, f"metrics.torques[{i}]")
        ripple = torque_ripple(t, u, metrics.window)
        trend = oscillation_trend(t, u, metrics.window)
        cycle = limit_cycle(t, u, metrics.window, ripple, trend)
        judged = trend is not None and trend.kind != "steady"
        torques[name] = {"peak_abs": peak_abs(u),
                         "reversals_per_s": torque_reversals(t, u, metrics.window),
                         "chatter_rms": torque_chatter_rms(t, u, metrics.window),
                         "ripple_rms": ripple,
                         "saturated_fraction": saturated_fraction(
                             t, u, metrics.saturation_level, metrics.window),
                         "limit_cycle_hz": math.nan if cycle is None else cycle[0],
                         "oscillation_hz": trend.frequency if judged else math.nan,
                         "oscillation_rate_per_s": trend.rate if judged else math.nan}
    return {"unit": metrics.unit_label,
            "window": None if metrics.window is None else list(metrics.window),
            "errors": errors, "torques": torques}


def _cell(value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if math.isinf(value):
        return "not settled" if value > 0 else "-inf"
    return f"{value:.4g}"


#: The terminal table's shorter labels (it fits 100 columns); the report has the long ones.
_SHORT_LABELS = {
    "mean_abs_error": "mean |e| [{u}]",
    "dominant_hz": "dominant osc. [Hz]",
    "dominant_amplitude": "its amplitude [{u}]",
    "chatter_rms": "chatter [N m]",
    "ripple_rms": "ripple >5 Hz [N m]",
    "saturated_fraction": "at limit [fraction]",
    "oscillation_hz": "ringing/growth [Hz]",
    "oscillation_rate_per_s": "envelope rate [1/s]",
}

#: The width (characters) :func:`format_table` fits its lines to by default.
TABLE_WIDTH = 100


def _wrap(text: str, width: int, indent: str = "") -> list[str]:

    return textwrap.wrap(text, width, subsequent_indent=indent, break_on_hyphens=False,
                         break_long_words=True) or [""]


def _head_lines(name: str, width: int) -> list[str]:
    """A column heading over lines of at most ``width`` characters, broken after ``_``."""
    parts = [p + "_" for p in name.split("_")]
    parts[-1] = parts[-1][:-1]
    lines = [""]
    for part in parts:
        while len(part) > width:               # a part too long is cut, not overflowed
            if lines[-1]:
                lines.append("")
            lines[-1], part = part[:width], part[width:]
            lines.append("")
        if lines[-1] and len(lines[-1]) + len(part) > width:
            lines.append("")
        lines[-1] += part
    return [line for line in lines if line] or [""]


def _rows(metrics_by_variant: Mapping[str, Mapping], variants: Sequence[str]):
    """``(signal, label, key, cells)`` per metric row, signals in the variants' order."""
    def union(section: str) -> list[str]:
        names: list[str] = []
        for result in metrics_by_variant.values():
            for name in result.get(section, {}):
                if name not in names:
                    names.append(name)
        return names

    unit = next(iter(metrics_by_variant.values())).get("unit", "")
    for name in union("errors"):
        own = next((r["errors"][name]["unit"] for r in metrics_by_variant.values()
                    if "unit" in r.get("errors", {}).get(name, {})), unit)
        for key, label in ERROR_METRICS.items():
            values = [metrics_by_variant[v].get("errors", {}).get(name, {}).get(key)
                      for v in variants]
            yield name, _SHORT_LABELS.get(key, label).format(u=own), values
    for name in union("torques"):
        for key, label in TORQUE_METRICS.items():
            values = [metrics_by_variant[v].get("torques", {}).get(name, {}).get(key)
                      for v in variants]
            yield name, _SHORT_LABELS.get(key, label), values


def _is_zero(value) -> bool:
    return isinstance(value, (int, float)) and value == 0.0


def _is_missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _summary_lines(zero: Mapping[str, list[str]], missing: Mapping[str, list[str]],
                   whole: Sequence[str], width: int) -> list[str]:
    """The rows left out of the table, one line each (folded): those that are 0 in every
    variant, and those that do not apply ("-") in any."""
    out = []

    def said(rows: Mapping[str, list[str]]) -> str:
        # Signals with the same rows left out are named together.
        by_rows: dict[tuple, list[str]] = {}
        for signal, labels in rows.items():
            by_rows.setdefault(tuple(labels), []).append(signal)
        return "; ".join(f"{', '.join(signals)}: {', '.join(labels)}"
                         for labels, signals in by_rows.items())

    if whole:
        out += _wrap(f"zero in every variant, every metric: {', '.join(whole)}", width,
                     "  ")
    if zero:
        out += _wrap(f"zero in every variant: {said(zero)}", width, "  ")
    if missing:
        out += _wrap(f"does not apply (-) in any variant: {said(missing)}", width, "  ")
    return out


def format_table(metrics_by_variant: Mapping[str, Mapping],
                 labels: Mapping[str, str] | None = None,
                 flags: Mapping[str, str] | None = None,
                 width: int = TABLE_WIDTH) -> str:
    """A plain-text table comparing variants, one column per variant, that fits ``width``
    columns.

    Parameters
    ----------
    metrics_by_variant : mapping of str to dict
        Column name (a variant's name, or its label) -> result of :func:`compute_metrics`.
    labels : mapping, optional
        Column name -> the variant's label, listed above the table.
    flags : mapping, optional
        Column name -> a flag printed under its heading (``FAILED``); a column whose
        torques hold a limit cycle is flagged ``limit cycle``, one whose torques ride their
        limit ``at limit``.
    width : int
        The most characters a line may have (default :data:`TABLE_WIDTH`).

    Returns
    -------
    str
        A title; the columns' labels; per signal a heading line and its metrics, one row
        each; "-" marks a metric that does not apply (e.g. overshoot of a trajectory) and
        "not settled" a response still outside the band at the end. Rows that are 0 in
        every variant, or "-" in every variant, are summarised in one line each, signals
        that are 0 throughout in one line; columns that do not fit are folded into
        blocks, the names broken after ``_``; the limit cycles are listed below
        (:func:`limit_cycle_lines`).
    """
    variants = list(metrics_by_variant)
    if not variants:
        return "(no metrics)"
    labels = dict(labels or {})
    flags = dict(flags or {})
    for v in variants:
        what = {"limit cycle": "limit cycle", "at the limit": "at limit"}.get(
            variant_flag(metrics_by_variant[v]))
        if what is not None:
            flags[v] = " ".join(filter(None, (flags.get(v), what)))
    window = next(iter(metrics_by_variant.values())).get("window")
    shown: list[tuple[str, str, list[str]]] = []
    zero: dict[str, list[str]] = {}
    missing: dict[str, list[str]] = {}
    counts: dict[str, int] = {}
    for signal, label, values in _rows(metrics_by_variant, variants):
        counts[signal] = counts.get(signal, 0) + 1
        if all(_is_zero(x) or _is_missing(x) for x in values) and any(map(_is_zero, values)):
            zero.setdefault(signal, []).append(label)
        elif all(map(_is_missing, values)):
            missing.setdefault(signal, []).append(label)
        else:
            shown.append((signal, label, [_cell(x) for x in values]))
    whole = [s for s in counts if s not in {row[0] for row in shown}
             and len(zero.get(s, ())) > 0]
    for s in whole:
        zero.pop(s, None)
        missing.pop(s, None)

    title = ("metrics over the whole run" if window is None
             else f"metrics over [{window[0]:g}, {window[1]:g}] s")
    title += ("; overshoot and settling from the step; peak |u| over the whole run; torque "
              "reversals and chatter at the recording interval")
    out = _wrap(title, width, "  ")
    if labels:
        out += _wrap("variants: " + "; ".join(f"{v} = {labels.get(v, v)}" for v in variants),
                     width, "  ")
    left = max([len(label) for _, label, _ in shown] + [len("metric")]) + 2
    col = 11
    heads = {v: _head_lines(v, max(col, min(len(v), 16))) for v in variants}
    widths = {v: max([len(h) for h in heads[v]] + [len(c) for _, _, cells in shown
                                                     for c in cells] + [len(flags.get(v, ""))])
              for v in variants}
    # As many columns per block as fit the width; the blocks follow each other.
    blocks: list[list[int]] = [[]]
    used = left
    for i, v in enumerate(variants):
        if blocks[-1] and used + 2 + widths[v] > width:
            blocks.append([])
            used = left
        blocks[-1].append(i)
        used += 2 + widths[v]
    for block in blocks:
        names = [variants[i] for i in block]
        depth = max(len(heads[v]) for v in names)
        for k in range(depth):
            cells = [(heads[v][k] if k < len(heads[v]) else "").rjust(widths[v])
                     for v in names]
            out.append(("signal, metric" if k == depth - 1 else "").ljust(left)
                       + "  ".join(cells).rstrip())
        if any(v in flags for v in names):
            out.append(" " * left + "  ".join(flags.get(v, "").rjust(widths[v])
                                              for v in names).rstrip())
        out.append("-" * min(width, left + sum(2 + widths[v] for v in names) - 2))
        signal = None
        for sig, label, cells in shown:
            if sig != signal:
                out.append(sig[:width])
                signal = sig
            out.append(("  " + label).ljust(left)
                       + "  ".join(cells[i].rjust(widths[variants[i]]) for i in block).rstrip())
    out += _summary_lines(zero, missing, whole, width)
    for line in limit_cycle_lines(metrics_by_variant):
        out += _wrap(line, width, "  ")
    return "\n".join(out)


def limit_cycle_lines(metrics_by_variant: Mapping[str, Mapping]) -> list[str]:
    """One line per variant whose torques are not smooth, for the reader to see.

    Parameters
    ----------
    metrics_by_variant : mapping of str to dict
        Variant label -> result of :func:`compute_metrics`.

    Returns
    -------
    list of str
        ``"LIMIT CYCLE  label: ctrl1.tau limit cycle 22 Hz, ripple 4.8 N m, ..."`` (or
        ``"AT THE LIMIT  label: ..."`` for a torque that rides its limit without a cycle);
        then ``"DECAYING  label: ctrl1.tau ringing 21 Hz decaying at 0.17 /s ..."`` for a
        variant whose torques ring down over the window (:func:`ringing_note`: no limit
        cycle); empty when every torque is smooth and none rings.
    """
    out, ringing = [], []
    for label, result in metrics_by_variant.items():
        torques = result.get("torques", {})
        notes = [f"{name} {note}" for name, torque in torques.items()
                 if (note := limit_cycle_note(torque)) is not None]
        if notes:
            head = variant_flag(result).upper()
            out.append(f"{head}  {label}: " + "; ".join(notes)
                       + " (its errors measure this, not tracking)")
        rings = [f"{name} {note}" for name, torque in torques.items()
                 if (note := ringing_note(torque)) is not None]
        if rings:
            ringing.append(f"DECAYING  {label}: " + "; ".join(rings) + " (not a limit cycle)")
    return out + ringing
