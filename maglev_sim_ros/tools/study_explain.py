"""
``study explain``: the subcommand of :mod:`.study` around :mod:`..core.studies.explain`.

Writes ``DIR/explain.json`` (every run of every group, and the derived figures the report's
rows read, :mod:`.report_explain`) and ``DIR/explain.png``: the Fig. 12 case (peaks against
the amplitude at 50 m: centre, ends, magnets in one phase, start-up transient, the speed at
which 50 m is resonant), the Fig. 8 curve's variants, the Fig. 9a curve from t = 0 and the
k_s = 1e8 N/m value under small changes. ``study paper`` runs it with the other studies.
"""

from __future__ import annotations

import json
import time

from .figures import pyplot
from .study_common import clean, runner_of, save_figure, scenario_of, study_parameters, \
    write_study


def _plot(res, params, out) -> None:
    fig, ((a12, a8), (a9, ak)) = pyplot().subplots(2, 2, figsize=(12, 8))
    amps = params['amplitudes_m']
    names = [f'50m@{A * 1e3:g}mm' for A in amps]
    for group, key, label in (('ends', 'centre_m_s2', 'centre'), ('ends', 'ends_m_s2', 'ends'),
                              ('in_phase', 'centre_m_s2', 'magnets in one phase'),
                              ('start_up', 'centre_m_s2', 'start-up, from t = 0'),
                              ('speed_mix', 'centre_m_s2', '50 m resonant')):
        ys = [res[group][n][key] for n in names]
        a12.plot([1e3 * A for A in amps], ys, 'o-', label=label)
    a12.axhline(0.6, color='red', ls='--', lw=1)
    a12.axvline(2.0, color='grey', ls=':', lw=1)
    a12.set_xlabel('A_z, mm (lambda_z 50 m, 300 km/h)')
    a12.set_ylabel('peak car-body acceleration, m/s^2')
    a12.legend(fontsize=8)
    variants = sorted({n.split('@')[0] for n in res['minimum']})
    for v in variants:
        pts = sorted((float(n.split('@')[1]), r['centre_m_s2']) for n, r in
                     res['minimum'].items() if n.split('@')[0] == v)
        a8.plot([x for x, _ in pts], [y for _, y in pts], 'o-', label=v)
    pts = sorted((float(n.split('@')[1]), r['centre_m_s2']) for n, r in
                 res['start_up'].items() if n.startswith('speed@'))
    a8.plot([x for x, _ in pts], [y for _, y in pts], 'k:', label='from t = 0')
    a8.axvline(250.0, color='grey', ls=':', lw=1)
    a8.set_xlabel("speed, km/h (dotted: the paper's minimum)")
    a8.set_ylabel('peak car-body acceleration, m/s^2')
    a8.set_xlim(180, 420)
    a8.legend(fontsize=8)
    pts = sorted((float(n.split('=')[1]), r['centre_m_s2']) for n, r in res['start_up'].items()
                 if n.startswith('k_p='))
    a9.semilogx([x for x, _ in pts], [y for _, y in pts], 'o-', label='from t = 0')
    for k in (1e4, 1e6):
        a9.axvline(k, color='grey', ls=':', lw=1)
    a9.set_xlabel("k_p, N/m (dotted: the paper's 1e4 and 1e6)")
    a9.set_ylabel('peak car-body acceleration, m/s^2')
    a9.legend(fontsize=8)
    plateau = {n: r['centre_m_s2'] for n, r in res['k_s_plateau'].items()
               if not n.startswith('decade')}
    ak.bar(list(plateau), [v or 0.0 for v in plateau.values()])
    ak.axhline(0.15, color='red', ls='--', lw=1)
    ak.set_ylabel("peak at k_s = 1e8 N/m, m/s^2 (dashed: the paper's)")
    ak.tick_params(axis='x', labelrotation=30, labelsize=8)
    save_figure(fig, out, 'explain')


def cmd_explain(args) -> int:
    """Run every group, write the JSON and the figure, print the derived figures."""
    from ..core.studies.explain import explain_study
    t0 = time.perf_counter()
    sc = scenario_of(args)
    runner = runner_of(args)
    res, params = explain_study(sc, runner=runner, quick=args.quick)
    wall = time.perf_counter() - t0
    write_study(args.out, 'explain', study_parameters(args, sc, params, wall, runner), res)
    _plot(res, params, args.out)
    print(json.dumps(clean(dict(res['derived'], wall_s=wall))))
    return 0


def add_parser(sub, common) -> None:
    """
    Register ``explain`` on the ``study`` subparsers ``sub``.

    ``common`` adds the usual options (--out, --quick, --set, --scenario, --jobs).
    """
    p = sub.add_parser('explain', help="the runs that decide the report's open differences "
                       'from the paper (ends, magnets in one phase, start-up, ...)')
    common(p)
    p.set_defaults(func=cmd_explain)
