"""
``study``: run the paper's checks and parameter studies from the command line.

Every subcommand that takes ``--out DIR`` writes ``DIR/<name>.json`` as
``{"study": ..., "parameters": {...}, "results": {...}}`` (``parameters`` holds the whole
scenario, the study's grids, the runner, the package version and the wall time) and a PNG
plot beside it.

    study sim [--scenario NAME] [--solver mem|fem] [--duration S] [--speed-kmh V]
              [--speed-profile FILE|NAME [--max-acceleration A] [--max-deceleration D]]
    study trip --out DIR [--profile shanghai_trip] [--quick]
    study eigen | moving-force | compare | energy --out DIR [--quick]
    study verify | speed-sweep | suspension | coupling | wavelength | amplitude --out DIR
    study paper --out DIR          (all of the above but energy, then DIR/REPORT.md)
    study sweep --param NAME --values V [V ...] --out DIR [--speed-kmh V]
    study latency | train | faults --out DIR [--quick]
    study sim --faults FILE        (the run through sensors and coils with a fault schedule)

Options every study takes: ``--quick`` (coarse grids, for tests), ``--jobs N`` (local
processes; default all cores; 1: serial), ``--scheduler tcp://host:port`` (a Dask distributed
cluster instead), ``--set NAME=VALUE`` (any scenario parameter by dotted name, repeatable; a
study's own swept parameter overrides it), ``--scenario NAME`` (preset or YAML path). Results
are bit-identical whatever the runner (:mod:`maglev_sim_ros.core.studies.sweep`). A progress bar
shows on a terminal.

Installed as a console script (``lib/maglev_sim_ros/study``), so a ROS 2 user can also run
``ros2 run maglev_sim_ros study ...``. ``study trip``, ``study latency`` and ``study train``
are registered from :mod:`.trip_study`, :mod:`.study_latency` and :mod:`.study_train`;
what the subcommands share (the scenario from the options, the runner, the JSON and PNG
files) is :mod:`.study_common`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from . import (study_explain, study_faults, study_latency, study_margins, study_train,
               trip_study)
from .figures import pyplot
from .study_common import (clean, package_version, runner_of, save_figure, scenario_of,
                           study_parameters, write_study)
from ..core.step.outputs import SimulationError


# ---------------------------------------------------------------------------- sim
def _faulted_run(sc, path):
    """Run ``sc`` through the faults study's loop with the faults of the YAML file ``path``."""
    from ..core.sensing.faults import FaultSchedule
    from ..core.simulation import make_stepper, run
    from ..core.studies.faults import faulted_loop
    faults = FaultSchedule.from_file(path, sc.vehicle.layout.magnet_names)
    result = run(sc, loop=faulted_loop(make_stepper(sc), faults))
    return result, [{'t_s': t, 'event': kind, 'fault': what}
                    for t, kind, _, what in faults.events]


def cmd_sim(args) -> int:
    from ..core.simulation import kpis, run
    sc = scenario_of(args)
    if args.speed_profile:
        sc, result = trip_study.profile_run(sc, args)
    elif args.faults:
        result, events = _faulted_run(sc, args.faults)
    else:
        result = run(sc)
    settle = min(args.settle, sc.simulation.duration)
    summary = result.summary(settle_time=settle)
    summary['kpis'] = kpis(sc, result, settle_time=settle)
    if args.faults:
        summary['fault_events'] = events
    summary.update({'scenario': sc.name, 'solver': sc.simulation.solver,
                    'speed_kmh': sc.simulation.speed * 3.6, 'dt_s': sc.simulation.dt})
    if args.out:
        write_study(args.out, 'sim', study_parameters(args, sc, {}, summary['wall_s']), summary)
        plt = pyplot()
        fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        sections = result.section_acceleration.shape[1]
        for j in range(sections):  # the one car body, or every section's of a train
            ax[0].plot(result.t, result.section_acceleration[:, j],
                       label=f'section {j + 1}' if sections > 1 else None)
        if sections > 1:
            ax[0].legend(fontsize=7, ncol=min(sections, 5))
        ax[0].set_ylabel('car-body acc. (m/s², down +)')
        ax[1].plot(result.t, result.gap * 1e3)
        ax[1].set_ylabel('gaps (mm)')
        ax[2].plot(result.t, result.midspan_displacement * 1e3)
        ax[2].set_ylabel('mid-span disp. (mm, down +)')
        ax[2].set_xlabel('t (s)')
        save_figure(fig, args.out, 'sim')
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
    from ..core.studies.checks import vehicle_eigen
    t0 = time.perf_counter()
    sc = scenario_of(args)
    res = vehicle_eigen(sc)
    write_study(args.out, 'eigen', study_parameters(args, sc, {}, time.perf_counter() - t0), res)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    om = np.array(res['vehicle_omega_rad_s'])
    ax.bar(np.arange(1, len(om) + 1), om)
    ax.set_yscale('log')
    ax.set_xlabel('mode')
    ax.set_ylabel('omega (rad/s)')
    ax.set_title('vehicle modes (Eq. 10); first: %.3f rad/s, %s' % (om[0], res['first_mode']))
    save_figure(fig, args.out, 'eigen')
    print(json.dumps({'omega_t1_rad_s': om[0], 'first_mode': res['first_mode'],
                      'critical_speed_kmh': res['critical_speed_kmh']}))
    return 0


# ---------------------------------------------------------------------------- moving force
def cmd_moving_force(args) -> int:
    from ..core.studies.checks import moving_force_study
    t0 = time.perf_counter()
    sc = scenario_of(args)
    res, parameters = moving_force_study(sc, quick=args.quick)
    write_study(args.out, 'moving-force',
                study_parameters(args, sc, parameters, time.perf_counter() - t0), res)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(res['alpha'], res['daf_exact'], 'k-', label='closed form (modal series)')
    for key, style in (('daf_fem', 'o'), ('daf_mem', 'x')):
        if key in res:
            ax.plot(res['alpha'], res[key], style, label=key[4:].upper())
    ax.set_xlabel('alpha = V / (2 f1 L)')
    ax.set_ylabel('dynamic amplification of mid-span deflection')
    ax.legend()
    save_figure(fig, args.out, 'moving-force')
    print(json.dumps(res))
    return 0


# ---------------------------------------------------------------------------- energy
def cmd_energy(args) -> int:
    from ..core.studies.checks import energy_study
    t0 = time.perf_counter()
    res, parameters = energy_study(quick=args.quick)
    parameters.update(quick=bool(args.quick), package_version=package_version(),
                      wall_time_s=time.perf_counter() - t0)
    write_study(args.out, 'energy', parameters, res)
    plt = pyplot()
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
    from ..core.studies.checks import compare_solvers
    t0 = time.perf_counter()
    sc = scenario_of(args)
    if args.quick:
        speeds, k_cs, duration = (300.0,), (0.0, 1.0e7), 0.6
    else:
        speeds, k_cs, duration = (100.0, 300.0, 500.0), (0.0, 1.0e7, 1.0e11), 1.5
    runner = runner_of(args)
    cases = compare_solvers(sc, speeds, k_cs, duration=duration, runner=runner)
    parameters = {'duration_s': duration, 'dt_s': sc.simulation.dt,
                  'metric': 'max |mem - fem| over the run / max |fem| (car-body acceleration, '
                            'mid-span displacement of the span under the car-body centre)'}
    wall = time.perf_counter() - t0
    write_study(args.out, 'compare', study_parameters(args, sc, parameters, wall, runner),
                {'cases': cases})
    plt = pyplot()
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
    save_figure(fig, args.out, 'compare')
    print(json.dumps({'cases': cases}))
    return 0


# ---------------------------------------------------------------------------- the paper's figures
def _plot_verify(res, ax):
    t = np.array(res['time_s'])
    ax.plot(t, np.array(res['midspan_disp_fem_m']) * 1e3, 'k-', label='land-fixed FEM')
    mem = np.array(res['midspan_disp_mem_m']) * 1e3
    ax.plot(t[:len(mem)], mem, 'C1--', label='moving frame (MEM)')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('mid-span displacement (mm, down +)')
    ax.set_title('Fig. 7: Tongji test line, 25 km/h, dt = 0.036 s')
    ax.legend()


def _plot_speed(res, ax):
    ax.plot(res['speed_kmh'], res['max_car_body_accel_m_s2'], 'o-', ms=3)
    ax.axvline(res['critical_speed_kmh'], color='grey', ls='--', label='V_c1 (Eq. 11)')
    if res.get('minimum_speed_kmh'):
        ax.axvline(res['minimum_speed_kmh'], color='C2', ls=':', label='minimum above V_c1')
    ax.set_xlabel('speed (km/h)')
    ax.set_ylabel('max car-body acceleration (m/s²)')
    ax.set_title('Fig. 8')
    ax.legend()


def _plot_suspension(res, axes):
    for ax, name in zip(axes, ('k_p', 'k_s')):
        ax.semilogx(res[f'{name}_N_m'], res[f'max_accel_vs_{name}_m_s2'], 'o-', ms=3)
        ax.set_xlabel(f'{name} (N/m)')
        ax.set_ylabel('max car-body acceleration (m/s²)')
        ax.set_title(f'Fig. 9: {name}')


def _plot_coupling(res, axes):
    axes[0].semilogx(res['k_c_N_m_rad'], res['max_car_body_accel_m_s2'], 'o-', ms=3)
    axes[0].set_ylabel('max car-body acceleration (m/s²)')
    axes[1].semilogx(res['k_c_N_m_rad'], np.array(res['max_midspan_disp_m'], dtype=float) * 1e3,
                     'o-', ms=3)
    axes[1].set_ylabel('max mid-span displacement (mm)')
    for ax in axes:
        ax.set_xlabel('k_c (N m/rad)')
        ax.set_title('Fig. 10')


def _plot_wavelength(res, axes):
    for ax, v in zip(axes, res['speeds_kmh']):
        r = res[f'{v:g}']
        ax.plot(r['wavelength_m'], r['max_car_body_accel_m_s2'], 'o-', ms=3, label='A_z 0.1 mm')
        ax.axhline(r['smooth_max_car_body_accel_m_s2'], color='k', ls=':', label='smooth')
        ax.axvline(r['predicted_wavelength_m'], color='grey', ls='--',
                   label='2 pi V / omega_t1')
        ax.set_xlabel('lambda_z (m)')
        ax.set_ylabel('max car-body acc. (m/s²)')
        ax.set_title(f'Fig. 11: {v:g} km/h')
        ax.legend(fontsize=7)


def _plot_amplitude(res, ax):
    for lam in res['wavelengths_m']:
        r = res[f'{lam:g}']
        ax.plot(np.array(r['amplitude_m']) * 1e3, r['max_car_body_accel_m_s2'], 'o-', ms=3,
                label=f'lambda_z {lam:g} m')
    ax.axhline(0.6, color='r', ls='--', label='comfort limit 0.6 m/s²')
    ax.set_xlabel('A_z (mm)')
    ax.set_ylabel('max car-body acceleration (m/s²)')
    ax.set_title('Fig. 12: 300 km/h')
    ax.legend(fontsize=7)


def _plot_window(res, ax):
    keys = ['%g+%g' % tuple(w) for w in res['windows']]
    speeds = list(res[keys[0]]['ratio_to_smooth'])
    x = np.arange(len(speeds))
    width = 0.8 / len(keys)
    for j, key in enumerate(keys):
        ax.bar(x + j * width, [res[key]['ratio_to_smooth'][v] for v in speeds], width,
               label=f'{key} spans')
    ax.axhline(2.0, color='k', ls=':', label='paper: about 2')
    ax.set_xticks(x + 0.4 - width / 2, [f'{v} km/h' for v in speeds])
    ax.set_ylabel('peak at 2 pi V / omega_t1 over smooth')
    ax.set_title('Fig. 11 ratio against the window (settle + measured spans)')
    ax.legend(fontsize=7)


def _study(name, fn_name, default_scenario, plot, layout=(1, 1), size=(7, 4)):
    """
    Return the subcommand ``name``: ``core.paper_studies.<fn_name>`` on the runner.

    The command writes the study's JSON and its PNG (``plot`` on a ``layout`` grid of axes,
    ``size`` in inches) and returns the exit code.
    """
    def command(args) -> int:
        from ..core.studies import paper as paper_studies
        t0 = time.perf_counter()
        sc = scenario_of(args, default_scenario)
        runner = runner_of(args)
        res, study_params = getattr(paper_studies, fn_name)(sc, runner, quick=args.quick)
        wall = time.perf_counter() - t0
        write_study(args.out, name, study_parameters(args, sc, study_params, wall, runner), res)
        plt = pyplot()
        fig, axes = plt.subplots(*layout, figsize=size)
        plot(res, axes)
        save_figure(fig, args.out, name)
        print(f'study {name}: {wall:.1f} s wall; {os.path.join(args.out, name)}.json')
        return 0
    return command


STUDIES = {
    'verify': ('verify_study', 'tongji_test_line', _plot_verify, (1, 1), (7, 4),
               'Tongji test line, moving frame against land-fixed (Fig. 7)'),
    'speed-sweep': ('speed_sweep_study', 'transrapid_shanghai', _plot_speed, (1, 1), (7, 4),
                    'peak car-body acceleration against speed, 100-600 km/h (Fig. 8)'),
    'suspension': ('suspension_study', 'transrapid_shanghai', _plot_suspension, (1, 2),
                   (10, 4), 'against k_p and k_s, 1e2-1e8 N/m (Fig. 9)'),
    'coupling': ('coupling_study', 'transrapid_shanghai', _plot_coupling, (1, 2), (10, 4),
                 'against the coupling stiffness k_c, 1e4-1e14 N m/rad (Fig. 10)'),
    'wavelength': ('wavelength_study', 'transrapid_shanghai', _plot_wavelength, (1, 3),
                   (13, 4), 'against the sine wavelength at 200/300/400 km/h (Fig. 11)'),
    'amplitude': ('amplitude_study', 'transrapid_shanghai', _plot_amplitude, (1, 1), (7, 4),
                  'against the sine amplitude at 1/5/25/50 m (Fig. 12)'),
    'window': ('window_investigation', 'transrapid_shanghai', _plot_window, (1, 1), (7, 4),
               'the Fig. 11 ratio and the Fig. 12 limit case against the time window'),
}


# ---------------------------------------------------------------------------- paper
def cmd_paper(args) -> int:
    """Every study, then ``REPORT.md`` (:mod:`maglev_sim_ros.tools.report`)."""
    from . import report
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    walls = {}
    steps = [('eigen', cmd_eigen), ('moving-force', cmd_moving_force),
             ('compare', cmd_compare)]
    steps += [(name, _study(name, *spec[:5])) for name, spec in STUDIES.items()]
    steps.append(('explain', study_explain.cmd_explain))
    for name, fn in steps:
        t1 = time.perf_counter()
        sub = argparse.Namespace(**vars(args))
        if name == 'verify':
            sub.scenario = None  # Tongji's own preset; --set still applies
        fn(sub)
        walls[name] = time.perf_counter() - t1
    total = time.perf_counter() - t0
    load = (load0, os.getloadavg()[0])
    import resource
    usage = (resource.getrusage(resource.RUSAGE_SELF),
             resource.getrusage(resource.RUSAGE_CHILDREN))
    cpu = sum(u.ru_utime + u.ru_stime for u in usage)
    runner = runner_of(args).describe()
    sc = scenario_of(args)
    write_study(args.out, 'paper', study_parameters(args, sc, {'runner': runner}, total),
                {'walls_s': walls, 'total_s': total, 'load_average': load, 'cpu_s': cpu,
                 'cpu_count': os.cpu_count()})
    path = report.write_report(args.out)
    print(f'study paper: {total:.1f} s wall (load average {load[0]:.2f} -> {load[1]:.2f}); '
          f'{path}')
    return 0


# ---------------------------------------------------------------------------- any parameter
def cmd_sweep(args) -> int:
    from ..core.studies.paper import parameter_sweep
    t0 = time.perf_counter()
    sc = scenario_of(args)
    values = [None if v.lower() in ('none', 'null', 'inf') else float(v) for v in args.values]
    runner = runner_of(args)
    res = parameter_sweep(sc, args.param, values, runner=runner)
    parameters = {'speed_kmh': sc.simulation.speed * 3.6, 'dt_s': sc.simulation.dt,
                  'parameter': args.param}
    wall = time.perf_counter() - t0
    write_study(args.out, 'sweep', study_parameters(args, sc, parameters, wall, runner), res)
    plt = pyplot()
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
    save_figure(fig, args.out, 'sweep')
    print(json.dumps(clean(res)))
    return 0


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f'must be an integer >= 1, got {text!r}')
    return n


def _common(p, scenario: str = 'transrapid_shanghai', out_required: bool = True) -> None:
    p.add_argument('--scenario', default=None,
                   help=f'preset name in config/ or a YAML path (default {scenario})')
    p.add_argument('--out', required=out_required, help='output directory')
    p.add_argument('--quick', action='store_true', help='coarse grids and short runs (tests)')
    p.add_argument('--jobs', type=_jobs, default=None,
                   help='local worker processes (default: all cores; 1: serial)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786, instead of '
                        'local processes')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='set a scenario parameter, e.g. guideway.k_c=1e9 (repeatable)')


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='study', description=__doc__.split('\n')[0])
    sub = p.add_subparsers(dest='command', required=True)

    s = sub.add_parser('sim', help='run a scenario with the built-in controller, print a summary')
    _common(s, out_required=False)
    s.add_argument('--solver', choices=('mem', 'fem'), help='guideway solver')
    s.add_argument('--duration', type=float, help='simulated time, s')
    s.add_argument('--speed-kmh', type=float, help='speed, km/h')
    s.add_argument('--settle', type=float, default=0.5,
                   help='time before peaks are taken, s (default 0.5)')
    s.add_argument('--faults', metavar='FILE',
                   help='a YAML fault schedule (core/sensing/faults.py): the run goes '
                        'through the sensed loop (digital law, 5 ms current lag) with '
                        'those sensor and coil faults')
    trip_study.add_sim_options(s)
    s.set_defaults(func=cmd_sim)
    trip_study.add_parsers(sub, _common)

    e = sub.add_parser('eigen', help='vehicle natural frequencies (Eq. 10), critical speed')
    _common(e)
    e.set_defaults(func=cmd_eigen)

    m = sub.add_parser('moving-force', help='constant force crossing a simply supported span')
    _common(m)
    m.set_defaults(func=cmd_moving_force)
    y = sub.add_parser('energy', help='free hinged span travelling through the moving mesh: '
                       'physical energy over 2 s')
    y.add_argument('--out', required=True)
    y.add_argument('--quick', action='store_true', help='0.5 s instead of 2 s')
    y.set_defaults(func=cmd_energy)
    c = sub.add_parser('compare', help='moving-frame solver against the land-fixed one')
    _common(c)
    c.set_defaults(func=cmd_compare)

    for name, (fn_name, scenario, plot, layout, size, help_text) in STUDIES.items():
        w = sub.add_parser(name, help=help_text)
        _common(w, scenario)
        w.set_defaults(func=_study(name, fn_name, scenario, plot, layout, size))

    study_latency.add_parser(sub, _common)  # sensors and coils
    study_train.add_parser(sub, _common)  # trains of several sections
    study_faults.add_parser(sub, _common)  # sensor and coil faults, KPIs, verdicts
    study_margins.add_parser(sub, _common)  # delay and gain margins of a controller
    study_explain.add_parser(sub, _common)  # the runs behind the report's differences

    pp = sub.add_parser('paper', help='every study above, then DIR/REPORT.md against the '
                                      "paper's findings")
    _common(pp)
    pp.set_defaults(func=cmd_paper)

    a = sub.add_parser('sweep', help='peak responses against any scenario parameter')
    _common(a)
    a.add_argument('--param', required=True, help='dotted name, e.g. guideway.k_c')
    a.add_argument('--values', required=True, nargs='+',
                   help="values in SI units (none: the parameter's None, e.g. continuous)")
    a.add_argument('--speed-kmh', type=float, help='speed, km/h')
    a.add_argument('--solver', choices=('mem', 'fem'), help='guideway solver')
    a.set_defaults(func=cmd_sweep)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:  # ParameterError, StepInputError and other refused inputs
        print(f'study: {exc}', file=sys.stderr)
        return 2
    except SimulationError as exc:  # contact, divergence: the run's fault, one line
        print(f'study: the run faulted: {exc}', file=sys.stderr)
        return 3


if __name__ == '__main__':
    sys.exit(main())
