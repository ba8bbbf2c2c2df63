"""
Command and guideway faults (core/sensing/faults.py, core/guideway/defects.py).

A command fault changes exactly the commands of the magnets it names, while it lasts: with
ideal coils the currents are the commands, so a delayed, lost or scaled command is read
off the currents step by step. A guideway fault is a rigid-body shape of the girders: its
irregularity is the closed form, and a magnet crossing a raised joint sees its gap close
by the joint's height within one step.
"""

from maglev_sim_ros.core.guideway.defects import GuidewayDefects
from maglev_sim_ros.core.guideway.irregularity import NoIrregularity
from maglev_sim_ros.core.params import load_scenario
from maglev_sim_ros.core.sensing.actuator import ActuatorParams
from maglev_sim_ros.core.sensing.faults import FaultSchedule
from maglev_sim_ros.core.sensing.sensed_loop import SensedLoop
from maglev_sim_ros.core.simulation import make_stepper
import numpy as np
import pytest

SC = load_scenario('transrapid_shanghai')
NAMES = SC.vehicle.layout.magnet_names
START, DURATION, STEPS = 0.02, 0.03, 80  # s, s, steps of 1 ms


def _loop(*faults, actuator=None, scenario=SC):
    names = scenario.vehicle.layout.magnet_names
    sched = FaultSchedule.from_list(list(faults), names) if faults else None
    return SensedLoop(make_stepper(scenario), actuator=actuator or ActuatorParams(),
                      faults=sched)


def _controller(loop):
    """
    Return a gap controller of the paper's law without acceleration feedback, plus a wobble.

    It is a function of the step number giving that step's command (A) from the sensed
    state the step before: the loop stays levitated, and every magnet's command differs.
    """
    g = loop.stepper.magnets.gains
    phase = np.arange(loop.n_magnets)

    def command(j):
        s = loop.sensed_out
        return (g.i0 + g.k_h * (s.gap - g.h0) + g.k_v * s.magnet_velocity
                + 0.4 * np.sin(0.3 * j + phase))
    return command


def _run(loop, n=STEPS):
    """Return ``(t, current, command)`` of every step under :func:`_controller`."""
    rows, command = [], _controller(loop)
    for j in range(n):
        c = command(j)
        out = loop.step(command=c)
        rows.append((out.t, out.current.copy(), c))
    return rows


def _window(t):
    return START - 1e-9 < t < START + DURATION - 1e-9


@pytest.mark.parametrize('kind, value', [('command_delay', 0.004), ('command_loss', None),
                                         ('command_gain', 0.5)])
def test_a_command_fault_changes_only_the_commands_it_names_while_it_lasts(kind, value):
    fault = {'kind': kind, 'magnets': [3, 6], 'start_s': START, 'duration_s': DURATION}
    if value is not None:
        fault['value'] = value
    loop = _loop(fault)
    i_eq = loop.true_out.current.copy()
    rows = _run(loop)
    cmds = [r[2] for r in rows]
    m, seen, held = [2, 5], 0, None
    for n, (t, cur, _) in enumerate(rows):
        rest = np.ones(len(NAMES), dtype=bool)
        rest[m] = False
        assert np.array_equal(cur[rest], cmds[n][rest]), t
        if not _window(t):
            assert np.array_equal(cur, cmds[n]), t
            last = cur[m]
            continue
        seen += 1
        if kind == 'command_delay':  # 4 steps late, from the history kept before the fault
            assert np.array_equal(cur[m], cmds[n - 4][m]), t
        elif kind == 'command_loss':
            held = last if held is None else held
            assert np.array_equal(cur[m], held), t  # the last command before the loss
        else:
            assert np.allclose(cur[m], i_eq[m] + 0.5 * (cmds[n][m] - i_eq[m]), rtol=0,
                               atol=1e-12), t
    assert seen == round(DURATION / 1e-3)


def test_a_command_delay_from_the_start_gives_the_equilibrium_command_first():
    loop = _loop({'kind': 'command_delay', 'value': 0.003, 'start_s': 0.0})
    i_eq = loop.true_out.current.copy()
    rows = _run(loop, 10)
    cmds = [r[2] for r in rows]
    for n in range(3):
        assert np.array_equal(rows[n][1], i_eq)
    for n in range(3, 10):
        assert np.array_equal(rows[n][1], cmds[n - 3])


def test_a_voltage_sag_limits_the_coils_supply_and_needs_voltage_coils():
    volt = ActuatorParams(model='voltage')
    sag = _loop({'kind': 'voltage_sag', 'value': 0.25, 'magnets': [1], 'start_s': 0.0},
                actuator=volt)
    free = _loop(actuator=volt)
    u0 = sag.command_state().copy()
    for j in range(20):
        push = u0 + 600.0 * (1 if j % 2 else -1)  # beyond a quarter of the 800 V supply
        cut = push.copy()
        cut[0] = np.clip(cut[0], -200.0, 200.0)
        a, b = sag.step(command=push), free.step(command=cut)
        assert np.array_equal(a.current, b.current), j  # the supply cut at 200 V, only there
        assert not np.array_equal(push, cut)
    with pytest.raises(ValueError, match='voltage_sag: needs coils driven by voltage'):
        _loop({'kind': 'voltage_sag', 'value': 0.5, 'start_s': 0.0})


def test_the_defects_are_the_girders_rigid_shapes_in_closed_form():
    L, d = 25.0, 2e-3
    g = GuidewayDefects(NoIrregularity(), L)
    X = np.linspace(100.0, 200.0, 4001)  # spans 5-8
    assert np.array_equal(g.z(X), np.zeros_like(X))
    g.switch('j', 'joint_step', 6, d, True)  # span 6: X 125-150, its end raised by d
    on6 = (X >= 125.0) & (X < 150.0)
    assert np.allclose(g.z(X), np.where(on6, -d * (X - 125.0) / L, 0.0), rtol=0, atol=1e-15)
    assert np.allclose(g.dz_dX(X), np.where(on6, -d / L, 0.0), rtol=0, atol=1e-15)
    g.switch('j', 'joint_step', 6, d, False)
    g.switch('b', 'bearing_settlement', 6, d, True)  # the support at 150 m lowered by d
    hat = np.clip(1.0 - np.abs(X - 150.0) / L, 0.0, None)
    assert np.allclose(g.z(X), d * hat, rtol=0, atol=1e-15)
    assert g.z(np.array([150.0]))[0] == pytest.approx(d, abs=1e-15)
    mid = (X[1:] + X[:-1]) / 2  # the slope is the profile's derivative
    assert np.allclose(g.dz_dX(mid), np.diff(g.z(X)) / np.diff(X), rtol=0, atol=1e-12)
    g.clear()
    assert g.active == 0 and not g.z(X).any()


def test_a_raised_joint_closes_each_magnets_gap_by_its_height_as_the_magnet_crosses_it():
    loop = _loop()
    s0, V, dt = loop.stepper.s, SC.simulation.speed, SC.simulation.dt
    offsets = loop.stepper.offsets
    span = int(np.ceil((s0 + offsets.max()) / SC.guideway.L)) + 1  # ahead of the front
    joint = span * SC.guideway.L
    d = 2e-3
    loop = _loop({'kind': 'joint_step', 'span': span, 'value': d, 'start_s': 0.0})
    n = int((joint - s0 - offsets.min()) / (V * dt)) + 5  # the rear magnet across too
    prev, jumps = loop.true_out, {}
    prev_gap, prev_z = prev.gap.copy(), prev.irregularity.copy()
    for _ in range(n):
        out = loop.step()
        X = loop.stepper.s + offsets
        crossed = (X >= joint) & (X - V * dt < joint)
        for k in np.flatnonzero(crossed):
            jumps[k] = (out.gap[k] - prev_gap[k], out.irregularity[k] - prev_z[k])
        # over the tilted girder, the profile's closed form
        on = (X >= joint - SC.guideway.L) & (X < joint)
        assert np.allclose(out.irregularity, np.where(on, -d * (X - joint + SC.guideway.L)
                                                      / SC.guideway.L, 0.0),
                           rtol=0, atol=1e-15)
        prev_gap, prev_z = out.gap.copy(), out.irregularity.copy()
    assert sorted(jumps) == list(range(len(NAMES)))
    for k, (dgap, dz) in jumps.items():
        assert dz == pytest.approx(d, rel=0.02)  # from -d (the raised end) to 0
        assert dgap == pytest.approx(-d, rel=0.1), k  # the gap closes by about d at once
    events = [e[1] for e in loop.faults.events]
    assert events == ['start']


def test_sections_name_their_magnets_and_bad_command_or_guideway_faults_are_refused():
    train = load_scenario('shanghai_train')
    names = train.vehicle.layout.magnet_names
    per = train.vehicle.layout.section_magnets
    s = FaultSchedule.from_list([{'kind': 'command_loss', 'sections': [2, 6],
                                  'start_s': 0.0}], names)
    assert s.faults[0].magnets == tuple(range(per, 2 * per)) + tuple(range(5 * per, 6 * per))
    for item, words in [
            ({'kind': 'command_loss', 'sections': [7], 'start_s': 0}, 'no section 7'),
            ({'kind': 'command_loss', 'sections': [1], 'magnets': [1], 'start_s': 0},
             'not both'),
            ({'kind': 'joint_step', 'value': 0.001, 'start_s': 0}, 'span must be'),
            ({'kind': 'joint_step', 'value': 0.001, 'span': 3, 'magnets': [1],
              'start_s': 0}, 'names a span'),
            ({'kind': 'command_gain', 'value': 1.0, 'span': 3, 'start_s': 0}, 'only a guideway'),
            ({'kind': 'voltage_sag', 'value': 1.5, 'start_s': 0}, 'fraction'),
            ({'kind': 'command_delay', 'value': -0.001, 'start_s': 0}, '>= 0')]:
        with pytest.raises(ValueError, match=words):
            FaultSchedule.from_list([item], names)
    with pytest.raises(ValueError, match='whole'):
        _loop({'kind': 'command_delay', 'value': 0.0015, 'start_s': 0.0})
