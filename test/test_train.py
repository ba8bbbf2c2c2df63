"""
Whole trains: several sections on one guideway, from the layout to the coupled step.

A train is ``vehicle.sections`` vehicles of Table 1 in a row (``core/vehicle/layout.py``),
each with its own magnets on the one guideway. Checked: the layout and its names; the
parameters' rules; one section is the single vehicle bit for bit; a six-section train's
static equilibrium carries its weight and stays put; a train of constant forces crosses
hinged spans as the modal series says; the moving frame follows the land-fixed model for a
three-section train; a leading section with no span in common with the trailing one rides
as the single vehicle does, and one that shares its spans does not.
"""

import hashlib

from maglev_sim_ros.core.guideway.fem import LandFixedGuideway
from maglev_sim_ros.core.guideway.mem.frame import MovingFrameGuideway
from maglev_sim_ros.core.params import load_scenario, ParameterError, VehicleParams
from maglev_sim_ros.core.simulation import make_guideway, make_stepper, start_position
from maglev_sim_ros.core.step.outputs import rows_value
from maglev_sim_ros.core.step.stepper import CoupledStepper
from maglev_sim_ros.core.studies import closed_form as cf
from maglev_sim_ros.core.studies.checks import compare_solvers
from maglev_sim_ros.core.studies.moving_force import run_moving_forces
from maglev_sim_ros.core.vehicle.model import VehicleModel
import numpy as np
import pytest

BASE = load_scenario('transrapid_shanghai')
SINGLE = VehicleParams()


def _train(n, **values):
    """Return the Shanghai scenario with a train of ``n`` sections and ``values``."""
    return BASE.with_values(**{'vehicle.sections': n, **values})


# ---------------------------------------------------------------------------- the layout
def test_a_train_is_its_sections_in_a_row_with_names_that_say_section_and_magnet():
    lay = VehicleParams(sections=3, section_length=25.5).layout
    one = SINGLE.layout
    assert (lay.n_sections, lay.n_bogies, lay.n_magnets, lay.n_dof) == (3, 12, 24, 54)
    assert lay.section_names == ('section_1', 'section_2', 'section_3')
    assert lay.magnet_names[:2] == ('section_1/magnet_1', 'section_1/magnet_2')
    assert lay.magnet_names[-1] == 'section_3/magnet_8'
    assert np.array_equal(lay.section_offsets, [25.5, 0.0, -25.5])
    for j, x in enumerate(lay.section_offsets):  # each section the single vehicle, shifted
        np.testing.assert_allclose(lay.magnet_offsets[8 * j:8 * j + 8], x + one.magnet_offsets,
                                   rtol=0, atol=1e-12)
    assert np.array_equal(lay.car_body_dofs, [[0, 1], [18, 19], [36, 37]])
    assert np.array_equal(lay.car_dofs, [0, 1])
    assert lay.dof_names[18:21] == ('section_2/y_c', 'section_2/theta_c', 'section_2/y_b1')
    assert np.array_equal(lay.magnet_section, np.repeat([0, 1, 2], 8))
    assert lay.length == pytest.approx(2 * 25.5 + one.length)
    ten = VehicleParams(model='10dof', sections=2).layout
    assert (ten.n_dof, ten.n_magnets, len(ten.bogie_dofs)) == (20, 16, 0)
    assert np.array_equal(ten.car_body_dofs, [[0, 1], [10, 11]])


def test_one_section_keeps_the_single_vehicles_names_and_layout():
    lay = SINGLE.layout
    assert lay.n_sections == 1 and lay.section_names == ('section_1',)
    assert lay.magnet_names == tuple(f'magnet_{k}' for k in range(1, 9))
    assert lay.dof_names[:3] == ('y_c', 'theta_c', 'y_b1') and lay.n_dof == 18
    assert lay.section_offsets.tolist() == [0.0]


@pytest.mark.parametrize('values, rule', [
    ({'sections': 0}, 'sections: must be an integer in 1-10'),
    ({'sections': 11}, 'sections: must be an integer in 1-10'),
    ({'sections': 2.0}, 'sections: must be an integer in 1-10'),
    ({'sections': True}, 'sections: must be an integer in 1-10'),
    ({'sections': 2, 'section_length': 21.7}, "section_length: must exceed one section's"),
    ({'sections': 2, 'coupling_k': -1.0}, 'coupling_k: must be >= 0'),
    ({'sections': 2, 'coupling_c': float('nan')}, 'coupling_c: must be finite'),
    ({'sections': 2, 'coupling_k': float('inf')}, 'coupling_k: must be finite'),
])
def test_bad_train_parameters_are_refused_naming_the_rule(values, rule):
    with pytest.raises(ParameterError, match=rule):
        VehicleParams(**values)


def test_the_train_preset_is_six_sections_of_the_paper_vehicle():
    sc = load_scenario('shanghai_train')
    v = sc.vehicle
    assert (v.sections, v.section_length, v.coupling_k, v.coupling_c) == (6, 25.5, 0.0, 0.0)
    assert v.replace(sections=1, section_length=25.5) == BASE.vehicle.replace(
        section_length=25.5)
    assert v.total_mass == pytest.approx(6 * SINGLE.total_mass, rel=1e-15)


# ---------------------------------------------------------------------------- the core step
def _digest(scenario, steps=300):
    st = make_stepper(scenario)
    h = hashlib.sha256()
    for _ in range(steps):
        out = st.step()
        h.update(out.per_magnet.tobytes())
        h.update(np.array([out.car_body_acceleration, out.midspan_displacement]).tobytes())
    return h.hexdigest(), out


def test_one_section_is_the_single_vehicle_bit_for_bit():
    """A section length and a coupling mean nothing to one section: the same bits."""
    ref, out = _digest(BASE)
    same, _ = _digest(BASE.with_values(**{'vehicle.section_length': 40.0,
                                          'vehicle.coupling_k': 1.0e6,
                                          'vehicle.coupling_c': 1.0e4}))
    assert same == ref
    assert out.section_acceleration.tolist() == [out.car_body_acceleration]


@pytest.mark.parametrize('coupling', [0.0, 5.0e6])
def test_a_six_section_trains_static_equilibrium_carries_its_weight_and_stays(coupling):
    sc = _train(6, **{'vehicle.coupling_k': coupling, 'simulation.speed': 0.0})
    st = make_stepper(sc)
    W = sc.vehicle.total_mass * sc.vehicle.g
    assert abs(st.out.force.sum() / W - 1.0) < 1e-9
    q0, gap0 = st.q.copy(), st.out.gap.copy()
    for _ in range(200):
        out = st.step()
    assert np.max(np.abs(st.q - q0)) < 1e-9  # m (rad)
    assert np.max(np.abs(out.gap - gap0)) < 1e-9
    assert np.max(np.abs(out.section_acceleration)) < 1e-6  # m/s^2
    vm = VehicleModel(sc.vehicle)
    q_s = vm.static_state()
    F = vm.magnet_force_vector(np.full(48, W / 48))  # the magnets' share, up
    assert np.max(np.abs(vm.K @ q_s - vm.gravity_force - F)) < 1e-9 * W  # N: it balances


def test_coupled_car_bodies_are_a_chain_of_hinged_bodies():
    """Coupled at one point each, three car bodies keep four rigid motions, not six."""
    free = VehicleModel(VehicleParams(sections=3))
    tied = VehicleModel(VehicleParams(sections=3, coupling_k=5.0e6, coupling_c=1.0e4))
    assert free.rigid_modes().shape[1] == 6 and tied.rigid_modes().shape[1] == 4
    for vm in (free, tied):
        assert np.max(np.abs(vm.K @ vm.rigid_modes())) < 1e-6  # rigid motions cost nothing
    rank = np.linalg.matrix_rank
    assert rank(free.K) == free.n_dof - 6 and rank(tied.K) == tied.n_dof - 4
    # the coupling's spring joins car 1's rear end and car 2's front end (one point)
    d = tied._springs[-1][1] - tied._springs[-1][0]
    lay = tied.layout
    x = 0.5 * (lay.section_offsets[1] + lay.section_offsets[2])
    expected = np.zeros(tied.n_dof)
    (i1, t1), (i2, t2) = lay.car_body_dofs[1], lay.car_body_dofs[2]
    expected[[i1, t1, i2, t2]] = [-1.0, -(x - lay.section_offsets[1]), 1.0,
                                  x - lay.section_offsets[2]]
    np.testing.assert_allclose(d, expected, rtol=0, atol=1e-12)


# ---------------------------------------------------------------- constant forces, hinged spans
HINGED = BASE.guideway.replace(k_b=1.0e20, k_c=0.0, n_spans=7)
EI, RHO_A, L = HINGED.EI, HINGED.rho_A, HINGED.L


def _train_of_forces_closed_form(t, offsets, P, V, s0, j):
    """Mid-span deflection of span ``j`` (m) by superposing each force's modal series."""
    w = np.zeros_like(t)
    for a in offsets:
        t_in = (j * L - (s0 + a)) / V  # when the force enters the span
        tau = t - t_in
        on = tau >= 0.0
        w[on] += cf.moving_force_deflection(L / 2, tau[on], P, V, EI, RHO_A, L)
    return w


def _static_peak(offsets, P, s_grid):
    """Return the largest quasi-static mid-span deflection of a span under the train (m)."""
    best = 0.0
    for s in s_grid:
        x = s + offsets
        on = (x > 0.0) & (x < L)
        best = max(best, float(np.sum(cf.simply_supported_point_load(L / 2, x[on], P, EI, L))))
    return best


@pytest.mark.slow
@pytest.mark.parametrize('solver', ['fem', 'mem'])
def test_a_train_of_constant_forces_crossing_hinged_spans_matches_the_modal_series(solver):
    """
    Three sections' 24 magnet loads at 300 km/h over undamped hinged spans.

    Measured DAF errors against the modal series: land-fixed 1.4e-4, moving frame 1.3e-4
    (dt = T / 4000 both; -5.9e-6 at T / 8000).
    """
    vp = VehicleParams(sections=3)
    offsets = np.asarray(vp.magnet_offsets)
    P = vp.total_mass * vp.g / vp.n_magnets
    V, j = 300 / 3.6, 3
    s0 = j * L - offsets.max()  # the front magnet at span j's left support
    T = (L + offsets.max() - offsets.min()) / V  # until the rear magnet leaves it
    if solver == 'fem':
        model = LandFixedGuideway(HINGED, element_length=0.5, rayleigh=(0.0, 0.0))
        dt, integ = T / 4000, {}
    else:
        model = MovingFrameGuideway(HINGED, magnet_offsets=offsets, element_length=0.5,
                                    rayleigh=(0.0, 0.0))
        dt, integ = T / 4000, {'rho_inf': 0.9, 'scheme': 'momentum'}
    xm = j * L + L / 2
    probe = {'mid': lambda m, u, v, a: float(rows_value(m.rows(np.array([xm - m.s])), u)[0])}
    n = int(round(T / dt))
    res = run_moving_forces(model, np.full(len(offsets), P), offsets, V, dt, n, s0=s0,
                            record=probe, **integ)
    mid = np.asarray(res.extra['mid'])
    ref = _train_of_forces_closed_form(np.asarray(res.t), offsets, P, V, s0, j)
    w_st = _static_peak(offsets, P, np.linspace(-offsets.max(), L - offsets.min(), 4001))
    daf, daf_cf = mid.max() / w_st, ref.max() / w_st
    print(f'{solver}: DAF {daf:.5f}, modal series {daf_cf:.5f}, error {daf / daf_cf - 1:.2e}')
    assert daf_cf > 1.0
    assert abs(daf / daf_cf - 1.0) < 0.005
    assert np.max(np.abs(mid - ref)) < 0.01 * ref.max()


# ---------------------------------------------------------------- against the land-fixed model
@pytest.mark.slow
def test_a_three_section_train_in_the_moving_frame_follows_the_land_fixed_model():
    """
    Every section's car-body acceleration and the mid-span displacement within 2 %.

    The corners of the grid 100 / 300 / 500 km/h by k_c 0, 1e7, 1e11 (1 s each): measured on
    the whole grid, the worst is 1.5 % (the middle section, k_c = 1e11, 500 km/h, with the
    250 m domain of a train on stiff joints), one of the corners the suite runs.
    """
    from maglev_sim_ros.core.studies.sweep import Runner
    cases = compare_solvers(_train(3), (100.0, 500.0), (0.0, 1.0e11),
                            duration=1.0, runner=Runner(jobs=2))  # the results: serial's
    for c in cases:
        print(c['speed_kmh'], c['k_c'], c['rel_err_section_accel'], c['rel_err_midspan_disp'])
        assert len(c['rel_err_section_accel']) == 3
        assert max(c['rel_err_section_accel']) < 0.02, c
        assert c['rel_err_midspan_disp'] < 0.02, c
        assert c['peak_car_body_accel_m_s2'] > 0.01


# ---------------------------------------------------------------- the leading section alone
def _leading_history(scenario, s0, steps):
    """Gaps of the first eight magnets and the leading car body's acceleration, per step."""
    st = CoupledStepper(scenario, make_guideway(scenario, travel=steps * scenario.simulation.dt
                                                * scenario.simulation.speed + L), s0)
    gaps, acc = [], []
    for _ in range(steps):
        out = st.step()
        gaps.append(out.gap[:8].copy())
        acc.append(out.car_body_acceleration)
    return np.array(gaps), np.array(acc)


def test_a_leading_section_sharing_no_span_with_the_next_rides_as_the_single_vehicle():
    """
    Hinged spans on rigid bearings, no coupling: only a shared span ties two sections.

    Sections 75 m apart (three spans) never load a span together: the leading section's
    history is the single vehicle's to round-off. At 25.5 m the next section loads the
    spans the leading one is on, and the histories part.
    """
    values = {'simulation.solver': 'fem', 'simulation.speed': 300 / 3.6,
              'simulation.duration': 0.6, 'guideway.k_c': 0.0, 'guideway.k_b': 1.0e20}
    single = BASE.with_values(**values)
    s_single = start_position(single)
    steps = 600
    g1, a1 = _leading_history(single, s_single, steps)
    far = _train(2, **values, **{'vehicle.section_length': 3 * L})
    g2, a2 = _leading_history(far, s_single - far.vehicle.layout.section_offsets[0], steps)
    assert np.max(np.abs(g2 - g1)) < 1e-12  # m
    assert np.max(np.abs(a2 - a1)) < 1e-7 * np.max(np.abs(a1))  # measured 1.0e-8
    near = _train(2, **values, **{'vehicle.section_length': 25.5})
    g3, a3 = _leading_history(near, s_single - near.vehicle.layout.section_offsets[0], steps)
    assert np.max(np.abs(a3 - a1)) > 0.01 * np.max(np.abs(a1))


def test_a_six_section_train_reuses_each_phase_of_a_span_like_one_section():
    """The operator cache holds a span's phases of the longer mesh (300 at 300 km/h, 1 ms)."""
    st = make_stepper(_train(6))
    for _ in range(700):  # two spans and a third's start
        st.step()
    info = st.operator_cache_info()
    assert info.limit >= 300 and info.size == 300, info
    assert st.n_operator_reuses == 400  # every step after the first span's


def test_the_linear_single_magnet_of_a_train_is_one_sections_share():
    """The latency study's linear model: each magnet carries its own section's share."""
    from maglev_sim_ros.core.studies.linear_magnet import chain_matrices, critical_latency
    one, six = chain_matrices(BASE), chain_matrices(_train(6))
    for a, b in zip(one, six):
        assert np.array_equal(a, b)
    assert critical_latency(_train(6), 1e-3, 5e-3) == critical_latency(BASE, 1e-3, 5e-3)
