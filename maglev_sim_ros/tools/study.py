"""``study``: run the paper's checks and parameter studies from the command line.

Every subcommand that takes ``--out DIR`` writes ``DIR/<name>.json`` as
``{"study": ..., "parameters": {...}, "results": {...}}`` and a PNG plot beside it.

    study sim [--scenario NAME] [--solver mem|fem] [--duration S] [--speed-kmh V]
    study eigen --out DIR
    study moving-force --out DIR [--quick]
    study energy --out DIR [--quick]
    study compare --out DIR [--quick]
    study speed-sweep --out DIR [--quick]
    study sweep --param NAME --values V [V ...] --out DIR [--speed-kmh V]

Installed as a console script (``lib/maglev_sim_ros/study``), so a ROS 2 user can also run
``ros2 run maglev_sim_ros study ...``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from ..core import params as params_mod


def _write(out_dir: str, name: str, parameters: dict, results: dict) -> str:
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f'{name}.json')
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump({'study': name, 'parameters': parameters, 'results': results}, fh, indent=2)
    return path


def _figure():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _scenario(args) -> params_mod.Scenario:
    sc = params_mod.load_scenario(args.scenario)
    changes = {}
    if getattr(args, 'solver', None):
        changes['simulation.solver'] = args.solver
    if getattr(args, 'duration', None) is not None:
        changes['simulation.duration'] = args.duration
    if getattr(args, 'speed_kmh', None) is not None:
        changes['simulation.speed'] = args.speed_kmh / 3.6
    return sc.with_values(**changes) if changes else sc


# ---------------------------------------------------------------------------- sim
def cmd_sim(args) -> int:
    from ..core.simulation import run
    sc = _scenario(args)
    result = run(sc)
    summary = result.summary(settle_time=min(args.settle, sc.simulation.duration))
    summary.update({'scenario': sc.name, 'solver': sc.simulation.solver,
                    'speed_kmh': sc.simulation.speed * 3.6, 'dt_s': sc.simulation.dt})
    if args.out:
        _write(args.out, 'sim', sc.to_dict(), summary)
        plt = _figure()
        fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        ax[0].plot(result.t, result.car_body_acceleration)
        ax[0].set_ylabel('car-body acc. (m/s², down +)')
        ax[1].plot(result.t, result.gap * 1e3)
        ax[1].set_ylabel('gaps (mm)')
        ax[2].plot(result.t, result.midspan_displacement * 1e3)
        ax[2].set_ylabel('mid-span disp. (mm, down +)')
        ax[2].set_xlabel('t (s)')
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, 'sim.png'), dpi=100)
    print('maglev_sim_ros: %s, %s solver, %.0f km/h, %.3g s simulated in %.2f s wall '
          '(real-time factor %.2f)' % (sc.name, sc.simulation.solver, summary['speed_kmh'],
                                       summary['simulated_s'], summary['wall_s'],
                                       summary['real_time_factor']))
    print('  peak car-body acceleration %.4f m/s^2 (comfort limit 0.6), min gap %.3f mm, '
          'peak mid-span displacement %.3f mm' % (
              summary['max_car_body_acceleration_m_s2'], summary['min_gap_m'] * 1e3,
              summary['max_midspan_displacement_m'] * 1e3))
    print(json.dumps(summary))
    return 0


# ---------------------------------------------------------------------------- eigen
def cmd_eigen(args) -> int:
    from ..core.studies import vehicle_eigen
    sc = params_mod.load_scenario(args.scenario)
    res = vehicle_eigen(sc)
    _write(args.out, 'eigen', {'vehicle': sc.vehicle.to_dict(), 'magnet': sc.magnet.to_dict(),
                               'L': sc.guideway.L}, res)
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4))
    om = np.array(res['vehicle_omega_rad_s'])
    ax.bar(np.arange(1, len(om) + 1), om)
    ax.set_yscale('log')
    ax.set_xlabel('mode')
    ax.set_ylabel('omega (rad/s)')
    ax.set_title('vehicle modes (Eq. 10); first: %.3f rad/s, %s' % (om[0], res['first_mode']))
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'eigen.png'), dpi=100)
    print(json.dumps({'omega_t1_rad_s': om[0], 'first_mode': res['first_mode'],
                      'critical_speed_kmh': res['critical_speed_kmh']}))
    return 0


# ---------------------------------------------------------------------------- moving force
def cmd_moving_force(args) -> int:
    from ..core.studies import moving_force_study
    sc = params_mod.load_scenario(args.scenario)
    res, parameters = moving_force_study(sc, quick=args.quick)
    _write(args.out, 'moving-force', parameters, res)
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(res['alpha'], res['daf_exact'], 'k-', label='closed form (modal series)')
    for key, style in (('daf_fem', 'o'), ('daf_mem', 'x')):
        if key in res:
            ax.plot(res['alpha'], res[key], style, label=key[4:].upper())
    ax.set_xlabel('alpha = V / (2 f1 L)')
    ax.set_ylabel('dynamic amplification of mid-span deflection')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'moving-force.png'), dpi=100)
    print(json.dumps(res))
    return 0


# ---------------------------------------------------------------------------- energy
def cmd_energy(args) -> int:
    from ..core.studies import energy_study
    res, parameters = energy_study(quick=args.quick)
    _write(args.out, 'energy', parameters, res)
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4))
    for el, ratio in zip(res['element_length_m'], res['energy_ratio']):
        ax.plot(res['t_s'], 100.0 * (np.asarray(ratio) - 1.0), label=f'{el:g} m elements')
    ax.set_xlabel('time, s')
    ax.set_ylabel('physical energy E / E0 - 1, %')
    ax.set_title('hinged span vibrating freely, travelling through the mesh at 150 m/s')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'energy.png'), dpi=100)
    print(json.dumps({k: res[k] for k in ('element_length_m', 'duration_s',
                                          'max_energy_error')}))
    return 0


# ---------------------------------------------------------------------------- compare
def cmd_compare(args) -> int:
    from ..core.studies import compare_solvers
    sc = params_mod.load_scenario(args.scenario)
    if args.quick:
        speeds, k_cs, duration = (300.0,), (0.0, 1.0e7), 0.6
    else:
        speeds, k_cs, duration = (100.0, 300.0, 500.0), (0.0, 1.0e7, 1.0e11), 1.5
    cases = compare_solvers(sc, speeds, k_cs, duration=duration)
    parameters = {'scenario': sc.name, 'duration_s': duration, 'dt_s': sc.simulation.dt,
                  'metric': 'max |mem - fem| over the run / max |fem| (car-body acceleration, '
                            'mid-span displacement of the span under the car-body centre)'}
    _write(args.out, 'compare', parameters, {'cases': cases})
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4))
    labels = ['%g km/h\nk_c %g' % (c['speed_kmh'], c['k_c']) for c in cases]
    x = np.arange(len(cases))
    ax.bar(x - 0.2, [c['rel_err_car_body_accel'] * 100 for c in cases], 0.4,
           label='car-body acceleration')
    ax.bar(x + 0.2, [c['rel_err_midspan_disp'] * 100 for c in cases], 0.4,
           label='mid-span displacement')
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel('MEM vs land-fixed FEM, % of peak')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'compare.png'), dpi=100)
    print(json.dumps({'cases': cases}))
    return 0


# ---------------------------------------------------------------------------- speed sweep
def cmd_speed_sweep(args) -> int:
    from ..core.studies import speed_sweep, vehicle_eigen
    sc = params_mod.load_scenario(args.scenario)
    if args.quick:
        speeds, dt = [100, 127, 150, 200, 300, 400, 500], 0.002
    else:
        speeds, dt = [100, 110, 120, 127, 135, 150, 175, 200, 250, 300, 350, 400, 450, 500,
                      550, 600], None
    res = speed_sweep(sc, speeds, dt=dt)
    res['critical_speed_kmh'] = vehicle_eigen(sc)['critical_speed_kmh']
    parameters = {'scenario': sc.name, 'dt_s': dt or sc.simulation.dt,
                  'k_c_N_m_rad': sc.guideway.k_c, 'irregularity': sc.irregularity.kind}
    _write(args.out, 'speed-sweep', parameters, res)
    plt = _figure()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(res['speed_kmh'], res['max_car_body_accel_m_s2'], 'o-')
    ax.axvline(res['critical_speed_kmh'], color='grey', ls='--', label='V_c1 (Eq. 11)')
    ax.set_xlabel('speed (km/h)')
    ax.set_ylabel('max car-body acceleration (m/s²)')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'speed-sweep.png'), dpi=100)
    print(json.dumps(res))
    return 0


# ---------------------------------------------------------------------------- any parameter
def cmd_sweep(args) -> int:
    from ..core.studies import parameter_sweep
    sc = _scenario(args)
    values = [None if v.lower() in ('none', 'null', 'inf') else float(v) for v in args.values]
    res = parameter_sweep(sc, args.param, values)
    parameters = {'scenario': sc.name, 'speed_kmh': sc.simulation.speed * 3.6,
                  'dt_s': sc.simulation.dt, 'parameter': args.param}
    _write(args.out, 'sweep', parameters, res)
    plt = _figure()
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    xs = [v for v in values if v is not None]
    acc = [a for v, a in zip(values, res['max_car_body_accel_m_s2']) if v is not None]
    mid = [d * 1e3 for v, d in zip(values, res['max_midspan_disp_m']) if v is not None]
    ax[0].plot(xs, acc, 'o-')
    ax[0].set_ylabel('max car-body acc. (m/s²)')
    ax[1].plot(xs, mid, 'o-')
    ax[1].set_ylabel('max mid-span disp. (mm)')
    ax[1].set_xlabel(args.param)
    if xs and min(xs) > 0 and max(xs) / min(xs) > 100:
        ax[1].set_xscale('log')
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'sweep.png'), dpi=100)
    print(json.dumps(res))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='study', description=__doc__.split('\n')[0])
    sub = p.add_subparsers(dest='command', required=True)

    s = sub.add_parser('sim', help='run a scenario with the built-in controller, print a summary')
    s.add_argument('--scenario', default='transrapid_shanghai',
                   help='preset name in config/ or a YAML path')
    s.add_argument('--solver', choices=('mem', 'fem'), help='guideway solver')
    s.add_argument('--duration', type=float, help='simulated time, s')
    s.add_argument('--speed-kmh', type=float, help='speed, km/h')
    s.add_argument('--settle', type=float, default=0.5,
                   help='time before peaks are taken, s (default 0.5)')
    s.add_argument('--out', help='directory for sim.json and sim.png')
    s.set_defaults(func=cmd_sim)

    e = sub.add_parser('eigen', help='vehicle natural frequencies (Eq. 10), critical speed')
    e.add_argument('--scenario', default='transrapid_shanghai')
    e.add_argument('--out', required=True)
    e.set_defaults(func=cmd_eigen)

    m = sub.add_parser('moving-force', help='constant force crossing a simply supported span')
    m.add_argument('--scenario', default='transrapid_shanghai')
    m.add_argument('--out', required=True)
    m.add_argument('--quick', action='store_true', help='fewer alphas, coarser steps')
    m.set_defaults(func=cmd_moving_force)
    y = sub.add_parser('energy', help='free hinged span travelling through the moving mesh: '
                       'physical energy over 2 s')
    y.add_argument('--out', required=True)
    y.add_argument('--quick', action='store_true', help='0.5 s instead of 2 s')
    y.set_defaults(func=cmd_energy)
    c = sub.add_parser('compare', help='moving-frame solver against the land-fixed one')
    c.add_argument('--scenario', default='transrapid_shanghai')
    c.add_argument('--out', required=True)
    c.add_argument('--quick', action='store_true', help='one speed, two k_c, a short run')
    c.set_defaults(func=cmd_compare)

    w = sub.add_parser('speed-sweep', help='peak car-body acceleration against speed (Fig. 8)')
    w.add_argument('--scenario', default='transrapid_shanghai')
    w.add_argument('--out', required=True)
    w.add_argument('--quick', action='store_true', help='7 speeds, dt = 2 ms')
    w.set_defaults(func=cmd_speed_sweep)

    a = sub.add_parser('sweep', help='peak responses against any scenario parameter')
    a.add_argument('--scenario', default='transrapid_shanghai')
    a.add_argument('--param', required=True, help='dotted name, e.g. guideway.k_c')
    a.add_argument('--values', required=True, nargs='+',
                   help='values in SI units (none: the parameter\'s None, e.g. continuous)')
    a.add_argument('--speed-kmh', type=float, help='speed, km/h')
    a.add_argument('--solver', choices=('mem', 'fem'), help='guideway solver')
    a.add_argument('--out', required=True)
    a.set_defaults(func=cmd_sweep)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:  # ParameterError, StepInputError and other refused inputs
        print(f'study: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
