"""
``study margins``: delay and gain margins by bisection, against the linearised single magnet.

The linear model's lower gain margin is the static one in closed form (the law's stiffness
``g k_h C_i`` must beat the magnet's negative ``C_h``). The built-in law without
acceleration feedback on ideal coils, the loop ``gap_controller`` closes in lockstep (one
step of delay), is bisected in the core: its delay margin is the linear model's and ``study
latency``'s critical latency, its gain margins are bracketed around the linear ones. Then
``gap_controller`` itself, a real process answering the ``sim`` node in lockstep, is judged
on the two cases bounding the delay margin: the same verdicts and the same gaps.
"""

import json
import math
import subprocess

from maglev_sim_ros.core.params import load_scenario
from maglev_sim_ros.core.sensing.actuator import ActuatorParams
from maglev_sim_ros.core.studies import linear_magnet
from maglev_sim_ros.core.studies.margins import builtin_evaluator, study_scenario
from maglev_sim_ros.core.vehicle.magnet import MagnetModel
import pytest

SC = load_scenario('transrapid_shanghai').with_values(**{'magnet.k_a': 0.0})
DT = SC.simulation.dt


def test_the_linear_lower_gain_margin_is_the_static_stiffness_in_closed_form():
    mg = MagnetModel(SC.magnet, SC.vehicle)
    g_static = mg.C_h / (mg.C_i * SC.magnet.k_h)  # g k_h C_i = C_h: no net stiffness left
    lo, hi = linear_magnet.gain_margins(SC, DT, 1, 0.0)
    assert lo == pytest.approx(g_static, rel=2e-4)
    assert 5.0 < hi < 20.0  # the delayed loop's upper edge
    assert linear_magnet.spectral_radius(SC, DT, 1, 0.0, 0.99 * lo) > 1.0
    assert linear_magnet.spectral_radius(SC, DT, 1, 0.0, 1.01 * lo) < 1.0
    # with the acceleration feedback on ideal coils the delayed loop has no margin at all
    assert all(math.isnan(x) for x in linear_magnet.gain_margins(
        load_scenario('transrapid_shanghai'), DT, 1, 0.0))


def test_study_margins_of_the_law_gap_controller_runs_agree_with_the_linear_magnet(tmp_path):
    from test_study_cli import study
    proc = study('margins', '--out', str(tmp_path), '--quick', '--coil-tau', '0',
                 '--set', 'magnet.k_a=0', timeout=300)
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / 'margins.json').read_text())['results']
    lin = res['linear']
    # the critical latency of study latency (ideal coil) is one step of the loop's own
    # plus the first unstable extra delay
    crit = linear_magnet.critical_latency(study_scenario(SC), DT, 0.0)
    assert abs((1 + res['first_unstable_delay_steps']) * DT - crit) <= DT + 1e-12
    assert res['first_unstable_delay_steps'] == lin['first_unstable_delay_steps'] == 3
    assert res['delay_margin_steps'] == 2
    for side in ('low', 'high'):
        found, linear = res[f'gain_margin_{side}'], lin[f'gain_margin_{side}']
        assert found == pytest.approx(linear, rel=0.10), side
        stable = res[f'gain_stable_{side}']  # the bisection's bracket holds the linear edge
        assert min(found, stable) <= linear * 1.001 and max(found, stable) >= linear * 0.999
    bounds = res['bounds']
    assert [r['unstable'] for r in bounds['delay']] == [False, True]
    assert all(r['reason'] for r in res['runs'] if r['unstable'])
    assert (tmp_path / 'margins.png').stat().st_size > 0


@pytest.mark.ros
def test_gap_controller_over_dds_is_judged_as_the_law_in_the_core(tmp_path, monkeypatch):
    pytest.importorskip('rclpy')
    from maglev_sim_ros.ros.isolation import held_domain, interrupt
    from maglev_sim_ros.tools.study_margins import NodeEvaluator
    from test_ros_sim import _env, GAP_CONTROLLER
    env = _env(held_domain())
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    sc = study_scenario(SC)
    node = NodeEvaluator(sc, 0.6, 0.0, tmp_path, keep_runs=False)
    core = builtin_evaluator(sc, ActuatorParams(), 0.6)
    ctl = subprocess.Popen([str(GAP_CONTROLLER), '--ros-args', '-p', 'lockstep:=true'],
                           env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    try:
        for delay in (2, 3):  # the delay margin's bounds
            a, b = node(delay, 1.0), core(delay, 1.0)
            assert a['unstable'] == b['unstable'] == (delay == 3), (delay, a, b)
            assert a['steps'] == b['steps'] or a['unstable']
            if not a['unstable']:  # one loop: the same gaps over DDS as in the core
                assert a['min_gap_m'] == pytest.approx(b['min_gap_m'], abs=1e-9)
                assert a['max_current_a'] == pytest.approx(b['max_current_a'], abs=1e-6)
    finally:
        interrupt(ctl, 5.0)
        ctl.stderr.close()
    assert not list((tmp_path / 'runs').glob('*.mcap'))  # not kept unless asked
