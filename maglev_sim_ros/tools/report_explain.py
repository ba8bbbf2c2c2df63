"""
The report's rows from ``study explain``: each open difference, its candidate causes, verdicts.

:func:`difference_rows` gives one row per candidate cause of the four differences from the
paper (Figs. 8, 9b, 11, 12): the run (the ``study explain`` group that holds it), what it
gave, and the verdict: ``confirmed`` (the run moves our figure to the paper's), ``refuted``
(it does not, or it breaks another figure that agrees now) or ``not diagnostic`` (the
figure moves across the paper's value under changes the paper does not fix).
:func:`finding_rows` gives the findings the report did not check before (Eq. 13 for
n >= 2, the Fig. 12 slopes, the V_c1 peak and its mode, the k_p S-curve's rise), from
``study explain`` and the paper studies' JSON.
"""

from __future__ import annotations

import math

#: the paper's values the verdicts compare with
PAPER = {'limit_m': 2e-3, 'ratio': 2.0, 'plateau_low': 0.01, 'plateau_high': 0.15,
         'minimum_kmh': 250.0}


def _mm(x) -> str:
    return 'n/a' if x is None else '%.2f mm' % (x * 1e3)


def _r(x) -> str:
    return 'n/a' if x is None else '%.2f' % x


def _near(x, target, rel) -> bool:
    return x is not None and abs(x / target - 1.0) <= rel


def array_filter(vehicle: dict, wavelength: float) -> float:
    """
    ``|mean_k exp(2 pi i x_k / wavelength)|`` over the magnet positions ``x_k`` (m).

    How much of a sine's bounce input the magnet array passes (1: all in phase).
    """
    import cmath

    from ..core.params import VehicleParams
    xs = VehicleParams().replace(**{k: vehicle[k] for k in ('model', 'magnet_spacing')
                                    if k in vehicle}).magnet_offsets  # the vehicle's own
    return abs(sum(cmath.exp(2j * math.pi * x / wavelength) for x in xs)) / len(xs)


def _fig12(limit) -> bool:
    """
    Return whether a Fig. 12 limit (m) gives the paper's recommendation "A_z < 2 mm".

    Read as the line's crossing of 0.6 m/s² rounded down to a whole millimetre: 2-3 mm.
    """
    return limit is not None and 2.0e-3 <= limit < 3.0e-3


def _kmh(x) -> str:
    return 'n/a' if x is None else '%.0f km/h' % x


def _ratios(d: dict, key: str) -> str:
    return ' / '.join(_r(v) for v in d[key].values()) + ' at ' + ' / '.join(
        d[key]) + ' km/h'


def difference_rows(ex: dict) -> list[tuple]:
    """Return ``(difference, candidate cause, run, result, verdict)`` rows (module doc)."""
    return _where_rows(ex) + _choice_rows(ex)


def _where_rows(ex: dict) -> list[tuple]:
    """Return the rows of which acceleration, where the magnets meet it, and the transient."""
    r, p = ex['results'], ex['parameters']
    d = r['derived']
    rows = []
    pl = d['plateaus']
    low_ends = pl['10000']['ends']
    ends_fig9 = _near(low_ends, PAPER['plateau_low'], 0.3)
    ends_fig12 = _fig12(d['limit_ends_m'])
    rows.append((
        'Fig. 12 limit (3.39 against 2 mm); Fig. 9b upper plateau; Fig. 11 ratios',
        "the paper plots the car body's ends, not its centre (centre +- %s m, with the "
        'pitch acceleration)' % ' and +- '.join('%g' % x for x in p['end_points_m']),
        '`study explain`, group `ends`',
        'limit at 50 m, 300 km/h: centre %s, ends %s; Fig. 9b plateaus at the ends %.4f '
        '(k_s 1e4) and %.3f m/s² (1e8), at the centre %.4f and %.3f; Fig. 11 ratios at the '
        'ends %s (centre %s)' % (
            _mm(d['limit_centre_m']), _mm(d['limit_ends_m']), low_ends,
            pl['1e+08']['ends'], pl['10000']['centre'], pl['1e+08']['centre'],
            _ratios(d, 'ratio_ends'), _ratios(d, 'ratio_centre')),
        'confirmed' if ends_fig9 and ends_fig12 else
        "refuted: the ends %s Fig. 9's lower plateau of 0.01 m/s² (%.1f times it) and "
        'move the Fig. 12 limit %s, to %s' % (
            'break' if not ends_fig9 else 'keep', low_ends / PAPER['plateau_low'],
            "to the paper's" if ends_fig12 else "past the paper's", _mm(d['limit_ends_m']))))
    ip = d['ratio_in_phase']
    ip_ok = _fig12(d['limit_in_phase_m']) and all(
        v is not None and v >= 1.8 for v in ip.values())
    rows.append((
        'Fig. 12 limit; Fig. 11 ratio at 200 km/h (1.6 against 2)',
        'every magnet sees the irregularity at the car-body centre (one phase), not at its '
        'own position',
        '`study explain`, group `in_phase`',
        'limit at 50 m %s; Fig. 11 ratios %s' % (
            _mm(d['limit_in_phase_m']), _ratios(d, 'ratio_in_phase')),
        "confirmed: both move to the paper's (the paper does not say where its magnets "
        'meet the profile)' if ip_ok else 'refuted'))
    su = d.get('start_up_speed') or {}
    su_lim = d['limit_start_up_m']
    rows.append((
        'Fig. 12 limit; Fig. 8 minimum; Fig. 9a', "the paper's peaks include a start-up "
        'transient (the sine switched on at t = 0, no run-in, peaks from t = 0)',
        '`study explain`, group `start_up`',
        'limit at 50 m over %g spans from t = 0: %s; smooth-guideway curve from t = 0: '
        'peak at %s, minimum above it at %s' % (
            p['start_spans'], _mm(su_lim), _kmh(su.get('peak_kmh')),
            _kmh(su.get('minimum_kmh'))),
        'confirmed' if _fig12(su_lim) else
        'refuted: the transient %s the limit (%s against %s)' % (
            'hardly moves' if _near(su_lim, d['limit_centre_m'] or math.nan, 0.15)
            else 'moves', _mm(su_lim), _mm(d['limit_centre_m']))))
    return rows


def _choice_rows(ex: dict) -> list[tuple]:
    """Return the rows of the sensitivity, the Fig. 8 variants and the speed mix-up."""
    r, p = ex['results'], ex['parameters']
    d = r['derived']
    pl = d['plateaus']
    rows = []
    spread = d['k_s_1e8_spread_m_s2']
    covers = spread is not None and spread[0] <= PAPER['plateau_high'] <= spread[1]
    rows.append((
        'Fig. 9b upper plateau (0.199 against about 0.15 m/s²)',
        "the value at k_s = 1e8 N/m is sensitive to what the paper leaves open (the law's "
        'k_a and k_v, the speed within 5 %, the grid)',
        '`study explain`, group `k_s_plateau`',
        'at k_s = 1e8 N/m: %s m/s² (%s)' % (
            ' / '.join(_r(v['centre_m_s2']) if v['centre_m_s2'] is None else
                       '%.3f' % v['centre_m_s2'] for n, v in r['k_s_plateau'].items()
                       if not n.startswith('decade')),
            ', '.join(n for n in r['k_s_plateau'] if not n.startswith('decade')))
        + _decades(r['k_s_plateau']),
        "not diagnostic: the spread %.3f-%.3f m/s² holds the paper's 0.15" % tuple(spread)
        if covers else "refuted: the spread %s m/s² stops %s short of the paper's 0.15%s" % (
            'n/a' if spread is None else '%.3f-%.3f' % tuple(spread),
            'n/a' if spread is None else '%.0f %%' % (100 * (spread[0] / 0.15 - 1)),
            '' if spread is None else ' (its width, %.0f %% of our value, exceeds the %.0f %% '
            'difference)' % (100 * (spread[1] - spread[0]) / pl['1e+08']['centre'],
                             100 * (pl['1e+08']['centre'] / PAPER['plateau_high'] - 1)))))
    mins = d['minimum_kmh']
    moved = [n for n, v in mins.items()
             if abs(v['speed_kmh'] - PAPER['minimum_kmh']) <= 25.0 and n != 'as it is']
    rows.append((
        'Fig. 8 minimum (316 against about 250 km/h)',
        "the span tuned to the paper's 9.3 Hz; one element of travel a step (dt = 0.25 m / "
        'V); the Rayleigh frequencies read as rad/s',
        '`study explain`, group `minimum` (200-400 km/h, 25 km/h)',
        'minimum at ' + ', '.join('%s: %.0f km/h (%.4f m/s²)' % (
            n, v['speed_kmh'], v['accel_m_s2']) for n, v in sorted(mins.items())),
        'confirmed for %s' % ', '.join(moved) if moved else
        'refuted: none moves the minimum within 25 km/h of 250 km/h'))
    rows.append((
        'Fig. 12 limit', 'a speed mix-up: the paper\'s "V_res = 59.2 m/s" for the resonant '
        'wavelength; 50 m run at the speed where 50 m is resonant (%.0f km/h)' % (
            3.6 * 50.0 * p['omega_t1_rad_s'] / (2 * math.pi)),
        '`study explain`, group `speed_mix`',
        'limit at 50 m: %s' % _mm(d['limit_speed_mix_m']),
        'confirmed for Fig. 12 (%s), which leaves Fig. 11 as it is' % _mm(
            d['limit_speed_mix_m']) if _fig12(d['limit_speed_mix_m']) else
        'refuted: %s' % _mm(d['limit_speed_mix_m'])))
    return rows


def finding_rows(ex: dict, studies: dict) -> list[tuple]:
    """Return ``(finding, paper, ours, verdict, why)`` rows of the findings (module doc)."""
    r, p = ex['results'], ex['parameters']
    d = r['derived']
    h = d['harmonics_ratio']
    sines = {n: v for n, v in h.items() if n.startswith('sine')}
    twos = {n: v for n, v in h.items() if n.startswith('two')}
    mid_s, mid_t = list(sines)[1], list(twos)[1]
    sine_peak = sines[mid_s] is not None and sines[mid_s] > 1.1 * max(
        v for n, v in sines.items() if n != mid_s)
    two_peak = twos[mid_t] is not None and twos[mid_t] > 1.05 * max(
        v for n, v in twos.items() if n != mid_t)
    rows = [(
        'Eq. 13 for n >= 2: V_res = n omega_t1 lambda_z / (2 pi)', 'resonance at every n',
        'ratio to the smooth guideway, 300 km/h: sines at %s m %s; two harmonics at %s m %s'
        % (', '.join(n.split('@')[1] for n in sines),
           ' / '.join(_r(v) for v in sines.values()),
           ', '.join(n.split('@')[1] for n in twos), ' / '.join(_r(v) for v in twos.values())),
        'differs' if not sine_peak else 'agrees',
        'a linear model driven by a pure sine responds at its frequency only, so a sine at '
        'lambda_1 / 2 (excitation at 2 omega_t1) is no resonance%s; a profile whose second '
        'harmonic is at lambda_1 (period 2 lambda_1) %s: resonance at n harmonics of a '
        'periodic profile is V_res = omega_t1 lambda_z / (2 pi n)' % (
            '' if not sine_peak else ' (yet it peaks here)',
            'peaks at 2 lambda_1' if two_peak else 'does not peak either'))]
    am = (studies.get('amplitude') or {}).get('results')
    if am:
        vehicle = studies['amplitude']['parameters']['scenario']['vehicle']
        V = am['speed_kmh'] / 3.6
        parts = []
        for lam in am['wavelengths_m']:
            e = am.get(f'{lam:g}', {})
            if 'slope_m_s2_per_m' in e:
                parts.append('%g m: %.3g m/s² per mm, array %.2f, %.1f Hz' % (
                    lam, e['slope_m_s2_per_m'] * 1e-3, array_filter(vehicle, lam), V / lam))
        rows.append((
            'Fig. 12: the slopes of the 1, 5 and 25 m lines', 'rising lines',
            '; '.join(parts), 'explained',
            'the slope is what the sine adds per mm; the magnet array passes the '
            'fraction `array` of a wave (the mean of exp(2 pi i x_k / lambda) over the '
            'magnets) and the suspension filters what it passes at V / lambda Hz: a line is '
            'flat where the array passes little of the wave or its frequency is far above '
            "the car body's 1.4 Hz modes"))
    sp = (studies.get('speed-sweep') or {}).get('results')
    mode = r['mode']['V_c1']
    om = p['lowest_modes_rad_s']
    if sp and mode['centre_m_s2'] is not None:
        rows.append((
            'Fig. 8: the V_c1 peak against the 0.6 m/s² limit, and its mode',
            'below the limit; the pitch mode', 'peak %.3f m/s² at %.1f km/h (%.0f %% of the '
            'limit); at the ends %.3f m/s²' % (
                sp['peak_accel_m_s2'], sp['peak_speed_kmh'],
                100 * sp['peak_accel_m_s2'] / 0.6, mode['ends_m_s2']),
            'agrees' if sp['peak_accel_m_s2'] < 0.6 else 'differs',
            "the car body's two lowest modes (Eq. 10) are at %.3f Hz (the %s, the first) and "
            "%.3f Hz, 0.5 %% apart: the centre's acceleration at V_c1 (at %.2f Hz, the "
            "ends' at %.2f Hz) cannot part them by frequency, but a pitch does not move the "
            'centre, so the centre shows the bounce; the ends, %.1f times the centre, show the '
            'pitch the paper names' % (
                om[0] / (2 * math.pi), p.get('first_mode', 'first mode'),
                om[1] / (2 * math.pi), mode['centre_hz'], mode['end_hz'],
                mode['ends_m_s2'] / mode['centre_m_s2'])))
    su = (studies.get('suspension') or {}).get('results')
    if su:
        text, lo, hi = _rise(su['k_p_N_m'], su['max_accel_vs_k_p_m_s2'])
        rows.append((
            'Fig. 9a: where the k_p S-curve rises', 'between 1e4 and 1e6 N/m',
            text + '; from t = 0: ' + _rise(*_start_up_kp(r['start_up']))[0],
            'agrees' if lo is not None and lo >= 1e4 and hi <= 1e6 * 1.01 else
            "the rise starts above 1e4 N/m, as the paper's lower plateau needs, and ends "
            'above its 1e6 N/m' if lo is not None and lo >= 1e4 else 'differs',
            "the 10 % and 90 % points of the rise between the plateaus, on the study's "
            'grid (quarter decades, refined around an interior maximum)'))
    return rows


def _decades(group: dict) -> str:
    """Return the whole-decade k_s curve's sentence ('' when the run has none)."""
    pts = [(n.split('=')[1], v['centre_m_s2']) for n, v in group.items()
           if n.startswith('decade') and v['centre_m_s2'] is not None]
    if not pts:
        return ''
    return '; on whole decades of k_s (%s N/m): %s m/s², an S without the resonance ' \
        'between them' % (', '.join(k for k, _ in pts), ' / '.join('%.3f' % a for _, a in pts))


def _start_up_kp(group: dict):
    pts = sorted((float(n.split('=')[1]), v['centre_m_s2']) for n, v in group.items()
                 if n.startswith('k_p=') and v['centre_m_s2'] is not None)
    return [k for k, _ in pts], [a for _, a in pts]


def _rise(ks, acc) -> tuple:
    """Return ``(text, k at 10 %, k at 90 %)`` of a curve's rise between its ends (N/m)."""
    pts = [(k, a) for k, a in zip(ks, acc) if a is not None]
    if len(pts) < 3:
        return 'n/a', None, None
    lo, hi = pts[0][1], pts[-1][1]
    if hi <= lo:
        return 'no rise', None, None
    start = next((k for k, a in pts if a - lo > 0.1 * (hi - lo)), None)
    end = next((k for k, a in pts if a - lo >= 0.9 * (hi - lo)), None)
    return ('rises from %.2g to %.2g N/m (%.4f to %.4f m/s²)' % (start, end, lo, hi),
            start, end)
