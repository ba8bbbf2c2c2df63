"""
Ride comfort of an acceleration history: ISO 2631-1's weighted r.m.s. and MTVV, Sperling's Wz.

Vertical acceleration ``a`` (m/s^2, either sign convention: every index is of magnitudes)
sampled every ``dt`` (s).

ISO 2631-1:1997 (whole-body vibration, vertical, seated/standing/recumbent: weighting W_k)
    The weighting is the product of a band limit (second-order Butterworth high-pass at
    f1 = 0.4 Hz, low-pass at f2 = 100 Hz), an acceleration-velocity transition
    (f3 = f4 = 12.5 Hz, Q4 = 0.63) and an upward step (f5 = 2.37 Hz, Q5 = 0.91,
    f6 = 3.35 Hz, Q6 = 0.91), the standard's Annex A (the parameters as ISO 8041 lists
    them). :func:`wk_response` is its complex frequency response; at the one-third-octave
    centres 0.5-80 Hz its magnitude is within 0.12 dB of the standard's Table 3 factors
    (``test_comfort.py``). :func:`weighted_acceleration` applies it to a history in the
    frequency domain (the history's FFT times the response: exact at every bin, for any
    ``dt``; components above the Nyquist frequency ``1 / (2 dt)`` are not in the history
    and so not weighted). ``a_w`` (m/s^2) is the weighted history's r.m.s. (Eq. 1 of the
    standard); the **MTVV** (maximum transient vibration value, m/s^2) the largest of its
    running r.m.s. over ``tau = 1 s`` (Eq. 3, linear integration over the second up to
    each sample; the history is taken as zero before it starts).
Sperling's ride index Wz (vertical)
    For a component of amplitude ``A`` (cm/s^2) at ``f`` (Hz):
    ``Wz = 0.896 (A^3 F(f) / f)^(1/10)`` with the vertical weighting
    ``F(f) = 0.588 sqrt((1.911 f^2 + (0.25 f^2)^2) / ((1 - 0.277 f^2)^2
    + (1.563 f - 0.0368 f^3)^2))``; a spectrum's components add as
    ``Wz = (sum Wz_i^10)^(1/10)`` (as railway vehicle dynamics texts give it, e.g. V. K.
    Garg and R. V. Dukkipati, *Dynamics of Railway Vehicle Systems*, Academic Press 1984).
    :func:`sperling_wz` takes the amplitudes of the history's one-sided FFT (no window) from
    0.5 to 30 Hz, the band the index is used over. Wz 1 is very good, 2 good, 2.5 almost
    good, 3 satisfactory, 4 acceptable, 4.5 not acceptable for passengers.
"""

from __future__ import annotations

import functools

import numpy as np

#: ISO 2631-1 W_k (Annex A; ISO 8041's table of parameters), Hz and quality factors
WK = {'f1': 0.4, 'q1': 1 / np.sqrt(2.0), 'f2': 100.0, 'q2': 1 / np.sqrt(2.0),
      'f3': 12.5, 'f4': 12.5, 'q4': 0.63, 'f5': 2.37, 'q5': 0.91, 'f6': 3.35, 'q6': 0.91}
#: the running r.m.s.'s integration time of the MTVV, s (ISO 2631-1, 6.3.2)
MTVV_TAU = 1.0
#: the band Sperling's index is summed over, Hz
SPERLING_BAND = (0.5, 30.0)


def _history(a, dt: float) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 1 or len(a) < 2:
        raise ValueError(f'an acceleration history must be one row of at least 2 samples, '
                         f'got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError('an acceleration history must be finite (no NaN or inf)')
    if not dt > 0 or not np.isfinite(dt):
        raise ValueError(f'dt must be a finite time step > 0 s, got {dt!r}')
    return a


def wk_response(f) -> np.ndarray:
    """Return W_k's complex frequency response at ``f`` (Hz, array; 1 at its plateau)."""
    p = WK
    s = 2j * np.pi * np.asarray(f, dtype=float)
    w = {k: 2 * np.pi * v for k, v in p.items() if k.startswith('f')}
    high = s ** 2 / (s ** 2 + w['f1'] / p['q1'] * s + w['f1'] ** 2)
    low = w['f2'] ** 2 / (s ** 2 + w['f2'] / p['q2'] * s + w['f2'] ** 2)
    transition = (1 + s / w['f3']) / (1 + s / (p['q4'] * w['f4']) + (s / w['f4']) ** 2)
    step = ((1 + s / (p['q5'] * w['f5']) + (s / w['f5']) ** 2)
            / (1 + s / (p['q6'] * w['f6']) + (s / w['f6']) ** 2) * (w['f5'] / w['f6']) ** 2)
    return high * low * transition * step


@functools.lru_cache(maxsize=4)
def _wk_bins(n: int, dt: float) -> np.ndarray:
    """
    Return W_k's response at the FFT bins of ``n`` samples ``dt`` s apart (read-only).

    Kept for the last few lengths: a trailing window of fixed length (the ``sim`` node's
    diagnostics) is weighted again and again, and the response is most of the cost.
    """
    w = wk_response(np.fft.rfftfreq(n, dt))
    w.setflags(write=False)
    return w


def weighted_acceleration(a, dt: float) -> np.ndarray:
    """Return the W_k-weighted history of ``a`` (m/s^2, sampled every ``dt`` s)."""
    a = _history(a, dt)
    return np.fft.irfft(np.fft.rfft(a) * _wk_bins(len(a), float(dt)), n=len(a))


def running_rms(x, dt: float, tau: float = MTVV_TAU) -> np.ndarray:
    """Return the r.m.s. of ``x`` over the ``tau`` s up to each sample (zero before it starts)."""
    x = _history(x, dt)
    c = np.cumsum(x * x)  # c[k]: the sum of squares up to sample k
    n = max(1, int(round(tau / dt)))
    if n < len(c):  # from sample k - n + 1 to k; up to sample n - 1, from the start
        c[n:] -= c[:len(c) - n].copy()
    return np.sqrt(c / n)


def sperling_weighting(f) -> np.ndarray:
    """Return Sperling's vertical weighting ``F(f)`` at ``f`` (Hz)."""
    f = np.asarray(f, dtype=float)
    return 0.588 * np.sqrt((1.911 * f ** 2 + (0.25 * f ** 2) ** 2)
                           / ((1 - 0.277 * f ** 2) ** 2 + (1.563 * f - 0.0368 * f ** 3) ** 2))


def sperling_wz(a, dt: float, band=SPERLING_BAND) -> float:
    """Return Sperling's vertical ride index Wz of ``a`` (m/s^2, every ``dt`` s)."""
    a = _history(a, dt)
    n = len(a)
    f = np.fft.rfftfreq(n, dt)
    amp = np.abs(np.fft.rfft(a)) * 2.0 / n * 100.0  # one-sided amplitudes, cm/s^2
    if n % 2 == 0:
        amp[-1] /= 2.0  # the Nyquist bin is not doubled
    keep = (f >= band[0]) & (f <= band[1])
    terms = amp[keep] ** 3 * sperling_weighting(f[keep]) / f[keep]
    return float(0.896 * np.sum(terms) ** 0.1) if np.any(terms > 0) else 0.0


def ride_comfort(a, dt: float) -> dict:
    """
    Return the comfort indices of ``a`` (module docstring).

    ``a_w_m_s2`` (ISO 2631-1 W_k-weighted r.m.s.), ``mtvv_m_s2`` (its largest 1 s running
    r.m.s.), ``sperling_wz`` (dimensionless), ``duration_s`` (what they are over).
    """
    aw = weighted_acceleration(a, dt)
    return {'a_w_m_s2': float(np.sqrt(np.mean(aw * aw))),
            'mtvv_m_s2': float(np.max(running_rms(aw, dt))),
            'sperling_wz': sperling_wz(a, dt), 'duration_s': len(aw) * dt}
