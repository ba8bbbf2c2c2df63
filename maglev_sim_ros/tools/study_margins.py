"""
``study margins``: the subcommand of :mod:`.study` around :mod:`..core.studies.margins`.

Without ``--controller`` the loop is the built-in law in the core. With
``--controller 'COMMAND ...'`` every case runs the ``sim`` node (``python -m
maglev_sim_ros.ros.sim_node``, what ``ros2 run maglev_sim_ros sim`` runs) in lockstep with
``controller:=external``, the case's faults as its ``faults`` file and the study's scenario
as its ``scenario`` file, recording to ``DIR/runs/``; the recording is read back and judged
as the core's runs are. The study starts the controller from ``COMMAND`` (split as a shell
would) once, before the first case, and interrupts it after the last; with ``--attach`` the
controller is already running and only the node is started. Node and controller talk over
the environment's ROS domain (``ROS_DOMAIN_ID``).

The coils: ``--coil-tau`` s (default 5 ms, the current lag of ``study faults``; 0: ideal
coils), for the built-in law, the node and the linear prediction alike. The linear
prediction is the paper's law with the scenario's gains: for ``gap_controller``, whose
acceleration feedback is off by default, give ``--set magnet.k_a=0``.

Writes ``DIR/margins.json`` (the margins, the cases bounding each, every case run, the
linear prediction) and ``DIR/margins.png`` (each case's minimum gap against its extra
delay and its gain factor; unstable ones marked).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shlex
import subprocess
import sys
import time

import yaml

from .figures import pyplot
from .study_common import clean, save_figure, scenario_of, study_parameters, write_study

#: s of wall time a node's case may take beyond its simulated duration
CASE_TIMEOUT = 120.0


class NodeEvaluator:
    """
    Run one case as the ``sim`` node in lockstep beside an external controller.

    ``scenario``: the study's (:func:`..core.studies.margins.study_scenario`), written to
    ``out/runs/scenario.yaml`` for the node; ``duration`` (s); ``coil_tau`` (s, 0: ideal
    coils). Calling it with ``(delay_steps, gain)`` runs the node and returns
    :func:`..core.studies.margins.judge`'s dict with the recording's path.
    """

    def __init__(self, scenario, duration: float, coil_tau: float, out, keep_runs: bool):
        self.sc, self.duration, self.coil_tau = scenario, duration, coil_tau
        self.dir = Path(out) / 'runs'
        self.dir.mkdir(parents=True, exist_ok=True)
        self.keep = keep_runs
        self.scenario_file = self.dir / 'scenario.yaml'
        self.scenario_file.write_text(yaml.safe_dump(scenario.to_dict()), encoding='utf-8')

    def node_args(self, faults_file, record) -> list:
        """Return the node's command line for one case."""
        sim = self.sc.simulation
        params = {'scenario': self.scenario_file, 'mode': 'lockstep',
                  'controller': 'external', 'duration': self.duration, 'speed': sim.speed,
                  'dt': sim.dt, 'faults': faults_file, 'record': record,
                  'record_overwrite': 'true', 'on_fault': 'exit', 'lockstep_timeout': 30.0}
        if self.coil_tau > 0.0:
            params.update({'actuator.model': 'current_loop',
                           'actuator.current_time_constant': self.coil_tau})
        args = [sys.executable, '-m', 'maglev_sim_ros.ros.sim_node', '--ros-args']
        for k, v in params.items():
            args += ['-p', f'{k}:={v}']
        return args

    def __call__(self, delay_steps: int, gain: float) -> dict:
        from ..core.studies.margins import fault_list, judge
        from .analyze import Run
        name = f'delay{delay_steps}_gain{gain:.6g}'
        faults_file = self.dir / f'{name}.yaml'
        faults_file.write_text(yaml.safe_dump(
            {'faults': fault_list(delay_steps, gain, self.sc.simulation.dt)}), encoding='utf-8')
        record = self.dir / f'{name}.mcap'
        proc = subprocess.run(self.node_args(faults_file, record), stdin=subprocess.DEVNULL,
                              capture_output=True, text=True,
                              timeout=CASE_TIMEOUT + 20.0 * self.duration)
        if proc.returncode not in (0, 3):  # 3: contact or divergence (on_fault exit)
            raise RuntimeError(f'study margins: the node failed on case {name} (exit '
                               f'{proc.returncode}): {proc.stderr.strip()[-1500:]}')
        run = Run(record)
        gaps = run.series.get('gap')
        _, currents = run.feedback(2)
        if gaps is None or currents is None or len(gaps) < 2:
            raise RuntimeError(f'study margins: case {name} recorded no magnet states (is the '
                               f'controller answering in lockstep?)')
        m = self.sc.magnet
        error = 'contact or divergence (the node exited 3)' if proc.returncode == 3 else None
        out = judge(gaps[1:], currents[1:], gaps[0], (m.i_min, m.i_max), error)
        out['recording'] = str(record) if self.keep else None
        if not self.keep:
            record.unlink(missing_ok=True)
        return out


def _start_controller(command: str, out) -> subprocess.Popen:
    log = open(Path(out) / 'controller.log', 'w', encoding='utf-8')
    try:
        proc = subprocess.Popen(shlex.split(command), stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT)
    except OSError as exc:
        raise SystemExit(f'study margins: cannot start the controller {command!r}: '
                         f'{exc.strerror}') from None
    finally:
        log.close()
    return proc


def _plot(res, out) -> None:
    fig, (ax_d, ax_g) = pyplot().subplots(1, 2, figsize=(11, 4))
    for ax, key, label in ((ax_d, 'delay_steps', 'extra command delay, steps'),
                           (ax_g, 'gain', 'gain factor on the command change')):
        cases = [c for c in res['runs'] if (c['gain'] == 1.0) == (key == 'delay_steps')]
        for unstable, marker in ((False, 'o'), (True, 'x')):
            sel = [c for c in cases if c['unstable'] == unstable]
            ax.plot([c[key] for c in sel], [1e3 * max(c['min_gap_m'], 0.0) for c in sel],
                    marker, ms=8, ls='none', label='unstable' if unstable else 'stable')
        ax.set_xlabel(label)
        ax.set_ylabel('minimum gap, mm')
        ax.legend(fontsize=8)
    ax_g.set_xscale('log')
    lin = res['linear']
    for v in (lin['gain_margin_low'], lin['gain_margin_high']):
        if v:
            ax_g.axvline(v, color='grey', ls=':', lw=1)
    if lin['first_unstable_delay_steps'] is not None:
        ax_d.axvline(lin['first_unstable_delay_steps'], color='grey', ls=':', lw=1)
    ax_d.set_title('dotted: the linear single magnet', fontsize=9)
    save_figure(fig, out, 'margins')


def cmd_margins(args) -> int:
    """Find the margins, write their JSON and figure, print them."""
    from ..core.sensing.actuator import ActuatorParams
    from ..core.studies.margins import DURATION, QUICK_DURATION, margins_study, study_scenario
    if args.attach and not args.controller:
        raise SystemExit('study margins: --attach needs --controller (the running one)')
    if args.coil_tau < 0:
        raise SystemExit('study margins: --coil-tau must be >= 0 s')
    t0 = time.perf_counter()
    sc = scenario_of(args)
    actuator = (ActuatorParams(model='current_loop', current_time_constant=args.coil_tau)
                if args.coil_tau > 0 else ActuatorParams())
    os.makedirs(args.out, exist_ok=True)
    evaluate, proc = None, None
    if args.controller:
        evaluate = NodeEvaluator(study_scenario(sc), QUICK_DURATION if args.quick else DURATION,
                                 args.coil_tau, args.out, args.keep_runs)
        if not args.attach:
            proc = _start_controller(args.controller, args.out)
    try:
        res, parameters = margins_study(sc, actuator, args.quick, evaluate, args.coil_tau)
    finally:
        if proc is not None:
            from ..ros.processes import interrupt
            interrupt(proc, 5.0)
    parameters.update({'controller': args.controller or 'built-in', 'attach': args.attach,
                       'coil_tau_s': args.coil_tau})
    wall = time.perf_counter() - t0
    write_study(args.out, 'margins', study_parameters(args, sc, parameters, wall), res)
    _plot(res, args.out)
    print(json.dumps(clean(dict({k: v for k, v in res.items() if k not in ('runs', 'bounds')},
                                runs=len(res['runs']), wall_s=wall))))
    return 0


def add_parser(sub, common) -> None:
    """
    Register ``margins`` on the ``study`` subparsers ``sub``.

    ``common`` adds the usual options (--out, --quick, --set, --scenario).
    """
    p = sub.add_parser('margins', help="a controller's delay and gain margins by bisection "
                       '(the built-in law, or an external one against the node in lockstep)')
    common(p)
    p.add_argument('--controller', default=None, metavar="'COMMAND ...'",
                   help="an external controller's command line, e.g. 'gap_controller "
                        "--ros-args -p lockstep:=true' (default: the built-in law)")
    p.add_argument('--attach', action='store_true',
                   help='the controller is already running: start only the node')
    p.add_argument('--coil-tau', type=float, default=0.005, metavar='S',
                   help="the coils' current time constant, s (default 0.005; 0: ideal)")
    p.add_argument('--keep-runs', action='store_true',
                   help="keep every case's recording in DIR/runs/ (node cases)")
    p.set_defaults(func=cmd_margins)
