"""
``study explain``: the runs that decide the report's open differences from the paper.

Each group of runs tests one candidate cause of a difference between the paper's Figs. 8-12
and ours (``docs/REPRODUCTION.md``); the report (``tools/report_explain.py``) turns its
numbers into a verdict. All runs are the paper studies' cases (Shanghai preset, the moving
frame, peaks over a window of spans after settling spans, :func:`.paper.window_case`)
evaluated by :func:`explain_case`, which also returns the peaks at the car body's ends and
runs the variants below. Groups (:func:`explain_study`):

``ends``
    The car-body acceleration at its ends, ``a_c +- x theta''`` (down +, the pitch
    acceleration nose-down +) at ``x`` = :data:`END_POINTS` (m: the first and last magnets'
    positions and the car body's half length), beside the centre's: for the Fig. 9b
    plateaus (``k_s`` 1e4 and 1e8 N/m), the Fig. 11 ratios (the resonant sine against the
    smooth guideway at 200/300/400 km/h) and the Fig. 12 case (50 m, 1-3 mm, 300 km/h).
``in_phase``
    Every magnet sees the sine at the car-body centre (:class:`InPhaseIrregularity`)
    instead of at its own position: the Fig. 11 ratios and the Fig. 12 limit at 50 m.
``start_up``
    The sine switched on at t = 0 on a vehicle in its smooth-guideway equilibrium (no
    run-in, no equilibrium on the sine), peaks from t = 0 over :data:`START_SPANS` spans:
    50 m, 1-3 mm; and the Fig. 8 (speed) and Fig. 9a (``k_p``) curves with peaks from t = 0.
``k_s_plateau``
    The value at ``k_s`` = 1e8 N/m under small changes: ``k_a`` 0, ``k_v`` 20 and 80 A s/m,
    285 and 315 km/h; and the ``k_s`` curve on whole decades.
``minimum``
    The Fig. 8 curve over 200-400 km/h (25 km/h) as it is, with the span tuned to the paper's
    9.3 Hz (EI scaled by (9.3 / f_1)^2), with one element of travel a step
    (dt = 0.25 m / V), and with the Rayleigh frequencies 9.3 and 12.5 read as rad/s.
``speed_mix``
    50 m, 1-3 mm at 253 km/h, the speed at which 50 m is the resonant wavelength
    (``2 pi V / omega_t1``).
``harmonics``
    Eq. 13 for n = 2: a sine at the paper's ``lambda_2 = 2 pi V / (2 omega_t1)`` (and beside
    it), against a profile of two harmonics (:class:`HarmonicsIrregularity`) whose second
    harmonic is at the resonant wavelength.
``mode``
    The smooth guideway at the critical speed V_c1 (Eq. 11): the centre's and the ends'
    peaks and the dominant frequency of each, against the bounce and pitch modes.

Quick (``--quick``): fewer points per group (one speed for the ratios, two amplitudes, two
speeds of the Fig. 8 variants, two changes at k_s = 1e8 N/m and no whole-decade grid),
windows of 2 + 4 spans; for tests.
"""

from __future__ import annotations

import math

import numpy as np

from .checks import vehicle_eigen
from .paper import COMFORT_LIMIT, window_case
from .sweep import run_cases
from ..guideway.irregularity import Irregularity, RunInIrregularity, SineIrregularity
from ..params import Scenario

#: m from the car-body centre: the first and last magnets' positions and the half length
END_POINTS = (10.85, 12.4)
#: spans of the start-up transient's window (peaks from t = 0)
START_SPANS = 6.0
WINDOW, QUICK_WINDOW = (8.0, 16.0), (2.0, 4.0)
AMPLITUDES = (1e-3, 2e-3, 3e-3)


class InPhaseIrregularity(Irregularity):
    """
    The profile ``base`` seen by every magnet at the car-body centre, ``z(s)``.

    Called with the magnets' land positions ``X = s + offsets`` (the stepper's only call),
    it returns ``base.z(s)`` for each: the eight magnets in one phase.
    """

    def __init__(self, base: Irregularity, offsets):
        self.base = base
        self.offsets = np.asarray(offsets, dtype=float)
        self.kind = base.kind

    def _centre(self, X):
        return np.full(self.offsets.shape, float(np.mean(np.asarray(X) - self.offsets)))

    def z(self, X):
        return self.base.z(self._centre(X))

    def dz_dX(self, X):
        return self.base.dz_dX(self._centre(X))


class HarmonicsIrregularity(Irregularity):
    """``z = A_z (sin(2 pi X / lambda) + sin(4 pi X / lambda))``: two harmonics, m."""

    kind = 'harmonics'

    def __init__(self, A_z: float, lambda_z: float):
        self.parts = (SineIrregularity(A_z, lambda_z), SineIrregularity(A_z, lambda_z / 2))

    def z(self, X):
        return self.parts[0].z(X) + self.parts[1].z(X)

    def dz_dX(self, X):
        return self.parts[0].dz_dX(X) + self.parts[1].dz_dX(X)


def _dominant_hz(a, dt: float) -> float:
    """Return the frequency (Hz) of the largest component of ``a`` (mean removed)."""
    if len(a) < 8:
        return math.nan
    spec = np.abs(np.fft.rfft((a - np.mean(a)) * np.hanning(len(a))))
    f = np.fft.rfftfreq(len(a), dt)
    return float(f[1 + int(np.argmax(spec[1:]))])


def explain_case(case: dict) -> dict:
    """
    Run one case: a :func:`.paper.window_case` with ``variant`` (module docstring).

    ``variant``: None, ``'in_phase'`` (the scenario's irregularity at the centre),
    ``'switch_on'`` (the scenario's sine from t = 0 on the smooth equilibrium) or
    ``'harmonics'`` (:class:`HarmonicsIrregularity` of ``A_z``, ``lambda_z``, with a run-in
    of one span). Returns the speed (km/h), ``centre_m_s2`` and ``ends_m_s2`` (the largest
    of :data:`END_POINTS` both ways) peaks, ``end_points_m_s2`` (each end point's), the
    dominant frequencies of the centre's and the front end's acceleration (Hz), ``min_gap_m``
    and ``error``.
    """
    from ..simulation import make_stepper, run
    from ..step.equilibrium import StaticEquilibriumError
    from ..step.stepper import SimulationError
    sc, variant = case['scenario'], case.get('variant')
    L, V, dt = sc.guideway.L, sc.simulation.speed, sc.simulation.dt
    settle = case['settle_spans'] * L / V
    out = {'speed_kmh': V * 3.6, 'variant': variant, 'centre_m_s2': None, 'ends_m_s2': None,
           'end_points_m_s2': None, 'centre_hz': None, 'end_hz': None, 'min_gap_m': None,
           'error': None}
    try:
        build = sc
        if variant in ('switch_on', 'harmonics'):  # the start on the smooth guideway
            build = sc.with_values(**{'irregularity.kind': 'none'})
        build = build.with_values(**{'simulation.duration': settle + case['spans'] * L / V})
        st = make_stepper(build)
        front = st.s + float(np.max(st.offsets))
        if variant == 'in_phase':
            st.irregularity = InPhaseIrregularity(st.irregularity, st.offsets)
        elif variant == 'switch_on':
            ir = sc.irregularity
            st.irregularity = SineIrregularity(ir.A_z, ir.lambda_z)
        elif variant == 'harmonics':
            st.irregularity = RunInIrregularity(
                HarmonicsIrregularity(case['A_z'], case['lambda_z']), front, L)
        res = run(build, stepper=st)
    except (SimulationError, StaticEquilibriumError) as exc:
        out['error'] = f'{type(exc).__name__}: {exc}'
        return out
    keep = res.t >= settle - 1e-12
    a, th = res.car_body_acceleration[keep], res.car_body_pitch_acceleration[keep]
    ends = {f'{x:g}': float(max(np.max(np.abs(a + x * th)), np.max(np.abs(a - x * th))))
            for x in END_POINTS}
    out.update({'centre_m_s2': float(np.max(np.abs(a))), 'ends_m_s2': max(ends.values()),
                'end_points_m_s2': ends, 'centre_hz': _dominant_hz(a, dt),
                'end_hz': _dominant_hz(a + END_POINTS[0] * th, dt),
                'min_gap_m': float(np.min(res.gap[keep]))})
    return out


def amplitude_at_limit(amps, peaks) -> float | None:
    """Return where the least-squares line through ``(A_z, peak)`` reaches the limit (m)."""
    ok = [(A, p) for A, p in zip(amps, peaks) if p is not None]
    if len(ok) < 2:
        return None
    a1, a0 = np.polyfit([A for A, _ in ok], [p for _, p in ok], 1)
    return float((COMFORT_LIMIT - a0) / a1) if a1 > 0 else None


class _Cases:
    """The study's cases, each with its group and name, run at once on one runner."""

    def __init__(self, window):
        self.window = window
        self.cases = []

    def add(self, group: str, name: str, sc: Scenario, window=None, **extra) -> None:
        settle, spans = window or self.window
        self.cases.append(dict(window_case(sc, settle, spans), group=group, name=name,
                               **extra))

    def run(self, runner) -> dict:
        done = run_cases(explain_case, self.cases, runner, desc='explain')
        out = {}
        for case, r in zip(self.cases, done):
            out.setdefault(case['group'], {})[case['name']] = r
        return out


def _sine(sc: Scenario, A_z: float, lam: float) -> Scenario:
    """Return ``sc`` with a sine of ``A_z`` (m) and ``lam`` (m), run in over one span."""
    return sc.with_values(**{'irregularity.kind': 'sine', 'irregularity.A_z': A_z,
                             'irregularity.lambda_z': lam,
                             'irregularity.run_in': sc.guideway.L})


def _kmh(sc: Scenario, v: float) -> Scenario:
    return sc.with_values(**{'simulation.speed': v / 3.6})


def explain_study(scenario: Scenario, runner=None, quick: bool = False) -> tuple:
    """
    Run every group (module docstring); return ``(results, parameters)``.

    ``results``: per group, per case name, :func:`explain_case`'s dict, and ``derived``:
    the figures the report reads (limits, ratios, minima, spreads).
    """
    window = QUICK_WINDOW if quick else WINDOW
    eig = vehicle_eigen(scenario)
    omega = eig['vehicle_omega_rad_s'][0]
    speeds = (200.0, 300.0, 400.0)
    amps = AMPLITUDES[:2] if quick else AMPLITUDES
    c = _Cases(window)
    sc300 = _kmh(scenario, 300.0)
    # ends: Fig. 9b plateaus, Fig. 11 ratios, Fig. 12 case
    for k_s in (1e4, 1e8):
        c.add('ends', f'k_s={k_s:g}', sc300.with_values(**{'vehicle.k_s': k_s}))
    for v in speeds if not quick else (300.0,):
        lam = 2 * math.pi * v / 3.6 / omega
        c.add('ends', f'smooth@{v:g}', _kmh(scenario, v))
        c.add('ends', f'resonant@{v:g}', _sine(_kmh(scenario, v), 1e-4, lam))
        c.add('in_phase', f'resonant@{v:g}', _sine(_kmh(scenario, v), 1e-4, lam),
              variant='in_phase')
    for A in amps:
        c.add('ends', f'50m@{A * 1e3:g}mm', _sine(sc300, A, 50.0))
        c.add('in_phase', f'50m@{A * 1e3:g}mm', _sine(sc300, A, 50.0), variant='in_phase')
        c.add('start_up', f'50m@{A * 1e3:g}mm',
              _sine(sc300, A, 50.0).with_values(**{'irregularity.run_in': 0.0}),
              window=(0.0, START_SPANS), variant='switch_on')
        c.add('speed_mix', f'50m@{A * 1e3:g}mm',
              _sine(_kmh(scenario, 3.6 * 50.0 * omega / (2 * math.pi)), A, 50.0))
    # start-up: Fig. 8 and Fig. 9a with peaks from t = 0
    v_grid = np.arange(100.0, 601.0, 100.0 if quick else 25.0)
    for v in v_grid:
        c.add('start_up', f'speed@{v:g}', _kmh(scenario, v), window=(0.0, sum(window)))
    kp_grid = np.logspace(2, 8, 4 if quick else 25)
    for k in kp_grid:
        c.add('start_up', f'k_p={k:.4g}', sc300.with_values(**{'vehicle.k_p': k}),
              window=(0.0, sum(window)))
    # the k_s = 1e8 plateau's sensitivity
    hi = sc300.with_values(**{'vehicle.k_s': 1e8})
    changes = (('as it is', {}), ('k_a=0', {'magnet.k_a': 0.0}),
               ('k_v=20', {'magnet.k_v': 20.0}), ('k_v=80', {'magnet.k_v': 80.0}),
               ('285 km/h', {'simulation.speed': 285 / 3.6}),
               ('315 km/h', {'simulation.speed': 315 / 3.6}))
    for name, change in changes[::3] if quick else changes:
        c.add('k_s_plateau', name, hi.with_values(**change))
    for k in () if quick else np.logspace(2, 8, 7):
        c.add('k_s_plateau', f'decade k_s={k:g}', sc300.with_values(**{'vehicle.k_s': k}))
    # the Fig. 8 minimum under the paper's possible choices
    g = scenario.guideway
    f1 = math.pi / (2 * g.L ** 2) * math.sqrt(g.EI / g.rho_A)  # the span's first mode, Hz
    variants = {'as it is': {}, 'span at 9.3 Hz': {'guideway.EI': g.EI * (9.3 / f1) ** 2},
                'dt = 0.25 m / V': None,
                'Rayleigh in rad/s': {'guideway.f_1': g.f_1 / (2 * math.pi),
                                      'guideway.f_2': g.f_2 / (2 * math.pi)}}
    for v in (250.0, 350.0) if quick else np.arange(200.0, 401.0, 25.0):
        for name, changes in variants.items():
            sc = _kmh(scenario, v)
            if changes is None:
                changes = {'simulation.dt': g.element_length / (v / 3.6)}
            c.add('minimum', f'{name}@{v:g}', sc.with_values(**changes))
    # Eq. 13, n = 2
    lam1 = 2 * math.pi * 300 / 3.6 / omega
    for lam in (0.85 * lam1 / 2, lam1 / 2, 1.15 * lam1 / 2):
        c.add('harmonics', f'sine@{lam:.4g}', _sine(sc300, 1e-4, lam))
    for lam in (0.85 * 2 * lam1, 2 * lam1, 1.15 * 2 * lam1):
        c.add('harmonics', f'two harmonics@{lam:.4g}', sc300, variant='harmonics',
              A_z=1e-4, lambda_z=lam)
    c.add('harmonics', 'smooth', sc300)
    c.add('mode', 'V_c1', _kmh(scenario, eig['critical_speed_kmh']))
    res = c.run(runner)
    res['derived'] = _derived(res, amps, speeds if not quick else (300.0,), omega)
    params = {'window': list(window), 'start_spans': START_SPANS, 'end_points_m': END_POINTS,
              'amplitudes_m': list(amps), 'omega_t1_rad_s': omega,
              'lowest_modes_rad_s': eig['vehicle_omega_rad_s'][:2],
              'first_mode': eig['first_mode'], 'span_f1_hz': f1,
              'critical_speed_kmh': eig['critical_speed_kmh']}
    return res, params


def _get(r, key='centre_m_s2'):
    return None if r is None else r.get(key)


def _derived(res: dict, amps, speeds, omega) -> dict:
    """Return the figures the report's rows read (module docstring)."""
    e, ip, su = res['ends'], res['in_phase'], res['start_up']
    d = {'ratio_centre': {}, 'ratio_ends': {}, 'ratio_in_phase': {}}
    for v in speeds:
        sm, rs = e[f'smooth@{v:g}'], e[f'resonant@{v:g}']
        for key, num, den in (('ratio_centre', rs, sm), ('ratio_ends', rs, sm)):
            field = 'ends_m_s2' if key == 'ratio_ends' else 'centre_m_s2'
            d[key][f'{v:g}'] = _ratio(_get(num, field), _get(den, field))
        d['ratio_in_phase'][f'{v:g}'] = _ratio(_get(ip[f'resonant@{v:g}']),
                                               _get(sm))
    names = [f'50m@{A * 1e3:g}mm' for A in amps]
    d['limit_centre_m'] = amplitude_at_limit(amps, [_get(e[n]) for n in names])
    d['limit_ends_m'] = amplitude_at_limit(amps, [_get(e[n], 'ends_m_s2') for n in names])
    d['limit_in_phase_m'] = amplitude_at_limit(amps, [_get(ip[n]) for n in names])
    d['limit_start_up_m'] = amplitude_at_limit(amps, [_get(su[n]) for n in names])
    d['limit_speed_mix_m'] = amplitude_at_limit(amps, [_get(res['speed_mix'][n])
                                                       for n in names])
    d['plateaus'] = {k: {'centre': _get(e[f'k_s={k}']),
                         'ends': _get(e[f'k_s={k}'], 'ends_m_s2')} for k in ('10000', '1e+08')}
    plateau = [_get(r) for n, r in res['k_s_plateau'].items() if not n.startswith('decade')]
    plateau = [p for p in plateau if p is not None]
    d['k_s_1e8_spread_m_s2'] = [min(plateau), max(plateau)] if plateau else None
    d['minimum_kmh'] = {}
    for name in {n.split('@')[0] for n in res['minimum']}:
        pts = sorted((float(n.split('@')[1]), _get(r)) for n, r in res['minimum'].items()
                     if n.split('@')[0] == name and _get(r) is not None)
        if pts:
            v, a = min(pts, key=lambda p: p[1])
            d['minimum_kmh'][name] = {'speed_kmh': v, 'accel_m_s2': a}
    sp = sorted((float(n.split('@')[1]), _get(r)) for n, r in su.items()
                if n.startswith('speed@') and _get(r) is not None)
    if sp:
        peak = max(sp, key=lambda p: p[1])
        above = [p for p in sp if p[0] > peak[0]]
        d['start_up_speed'] = {'peak_kmh': peak[0], 'peak_m_s2': peak[1],
                               'minimum_kmh': min(above, key=lambda p: p[1])[0]
                               if above else None}
    sm = _get(res['harmonics']['smooth'])
    d['harmonics_ratio'] = {n: _ratio(_get(r), sm) for n, r in res['harmonics'].items()
                            if n != 'smooth'}
    d['omega_t1_rad_s'] = omega
    return d


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b
