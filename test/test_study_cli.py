"""
The ``study`` command line: real processes, JSON read back, plots written.

``eigen``, ``moving-force`` and ``compare`` are checked on the JSON of the session's ``study
paper --quick`` run (fixture ``paper_quick``, ``conftest.py``), which calls them through the
same functions; every subcommand's own parser is checked in process.
"""

import inspect
import json
import os
import subprocess
import sys

from maglev_sim_ros.tools import study as study_tool
import numpy as np
import pytest


def study(*args, timeout=600):
    return subprocess.run([sys.executable, '-m', 'maglev_sim_ros.tools.study', *args],
                          capture_output=True, text=True, timeout=timeout)


def read(out, name):
    with open(os.path.join(out, f'{name}.json'), encoding='utf-8') as fh:
        doc = json.load(fh)
    assert doc['study'] == name and set(doc) == {'study', 'parameters', 'results'}
    assert os.path.getsize(os.path.join(out, f'{name}.png')) > 5000
    return doc


def test_eigen(paper_quick):
    res = read(str(paper_quick), 'eigen')['results']
    omega = res['vehicle_omega_rad_s']
    # magnets held by k_eq: no rigid-body zeros, 18 modes
    assert omega == sorted(omega) and len(omega) == 18 and omega[0] > 1.0
    assert omega[0] == pytest.approx(8.84, rel=0.01)
    assert 'pitch' in res['first_mode'] and 'car' in res['first_mode']
    assert res['critical_speed_kmh'] == pytest.approx(127, rel=0.01)


def test_moving_force_quick(paper_quick):
    res = read(str(paper_quick), 'moving-force')['results']
    assert res['alpha'][0] == pytest.approx(0.1) and res['alpha'][-1] >= 1.0
    for exact, fem in zip(res['daf_exact'], res['daf_fem']):
        assert fem == pytest.approx(exact, rel=0.01)
    assert len(res['daf_mem']) == len(res['daf_exact'])
    for exact, mem in zip(res['daf_exact'], res['daf_mem']):
        assert mem == pytest.approx(exact, rel=0.01)


@pytest.mark.slow
def test_energy_keeps_physical_energy_over_2_s(tmp_path):
    """
    ``study energy``: a hinged span vibrating freely in the moving mesh keeps its energy.

    Undamped, travelling through the moving mesh at 150 m/s for 2 s, with the moving frame's
    momentum scheme (rho_inf = 0.9, dt = 0.5 ms), 0.5 m and 0.25 m elements: physical energy
    (material-velocity kinetic + strain + bearings) within 1 % (the issue's targets: 4 % at
    0.5 m, 1 % at 0.25 m; measured 0.08 % and 0.24 %). The verification case of the moving
    frame's time integration (``free_vibration_energy(el, duration=2.0, dt=5e-4,
    record_every=10)``, which ``energy_study`` runs); the JSON has the documented keys and the
    plot is written.
    """
    proc = study('energy', '--out', str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    doc = read(str(tmp_path), 'energy')
    p = doc['parameters']
    assert p['speed_m_s'] == 150.0 and p['dt_s'] == 5.0e-4 and p['quick'] is False
    assert 'rho_inf = 0.9' in p['integrator']
    res = doc['results']
    assert res['element_length_m'] == [0.5, 0.25]
    assert res['duration_s'] == 2.0
    assert len(res['max_energy_error']) == 2
    assert res['t_s'][-1] == pytest.approx(2.0) and len(res['t_s']) == 401  # every 5 ms
    for err, ratio in zip(res['max_energy_error'], res['energy_ratio']):
        assert 0.0 < err < 0.01
        assert err == pytest.approx(np.max(np.abs(np.asarray(ratio) - 1.0)))
        assert len(ratio) == len(res['t_s'])


@pytest.mark.parametrize('args, words', [
    (('--scenario', 'MISSING'), 'not found'),
    (('--speed-kmh', '2000'), 'exceeds'),
    (('--solver', 'fem', '--duration', '0'), 'finite duration'),
    (('--duration', '-1'), 'SimulationParams.duration: must be >= 0'),
])
def test_refused_inputs_exit_2_with_one_line(tmp_path, args, words):
    args = tuple(str(tmp_path / 'missing.yaml') if a == 'MISSING' else a for a in args)
    proc = study('sim', *args)
    assert proc.returncode == 2
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_compare_quick(paper_quick):
    cases = read(str(paper_quick), 'compare')['results']['cases']
    assert len(cases) == 2
    for c in cases:
        assert set(c) >= {'speed_kmh', 'k_c', 'rel_err_car_body_accel', 'rel_err_midspan_disp',
                          'mem_wall_s', 'fem_wall_s'}
        assert c['rel_err_car_body_accel'] < 0.005 and c['rel_err_midspan_disp'] < 0.005


def test_coupling_stiffness_sweep_reproduces_fig_10(tmp_path):
    """
    Fig. 10.

    A stiff coupling lowers the car-body acceleration by about 30 % and the mid-span displacement
    by about 50 % against the hinged-like k_c = 1e7 (300 km/h). Measured here: -25 % and -50 %; the
    transition lies between 1e8 and 1e11.
    """
    proc = study('sweep', '--param', 'guideway.k_c', '--values', '1e7', '1e9', '1e12',
                 '--out', str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    res = read(str(tmp_path), 'sweep')['results']
    acc, mid = res['max_car_body_accel_m_s2'], res['max_midspan_disp_m']
    assert acc[0] > acc[1] > acc[2] and mid[0] > mid[1] > mid[2]
    assert 0.18 < 1 - acc[2] / acc[0] < 0.35
    assert 0.40 < 1 - mid[2] / mid[0] < 0.60


@pytest.mark.parametrize('command', ['eigen', 'moving-force', 'compare', *study_tool.STUDIES,
                                     'paper'])
def test_each_study_subcommand_parses_its_options(tmp_path, capsys, command):
    """
    The subcommands ``study paper`` runs, each through its own parser.

    ``paper_quick`` calls their functions from ``cmd_paper``, past their parsers. Each parser
    takes the common options and dispatches to its own study's function; run in process, a
    refused ``--set`` ends the command where it builds its scenario: exit 2, one line.
    """
    argv = [command, '--out', str(tmp_path), '--quick', '--jobs', '2', '--set', 'nothing=1']
    args = study_tool.build_parser().parse_args(argv)
    assert (args.out, args.quick, args.jobs, args.set) == (str(tmp_path), True, 2, ['nothing=1'])
    own = {'eigen': study_tool.cmd_eigen, 'moving-force': study_tool.cmd_moving_force,
           'compare': study_tool.cmd_compare, 'paper': study_tool.cmd_paper}
    if command in own:
        assert args.func is own[command]
    else:  # a study of STUDIES: the command _study made for this name
        names = inspect.getclosurevars(args.func).nonlocals
        assert (names['name'], names['fn_name']) == (command, study_tool.STUDIES[command][0])
    assert study_tool.main(argv) == 2
    err = capsys.readouterr().err
    assert "unknown parameter 'nothing'" in err and len(err.strip().splitlines()) == 1
    assert os.listdir(tmp_path) == []
