"""
The coupled vehicle on the moving-frame guideway against the land-fixed reference.

Metric (as in ``study compare``): the largest difference of a history over the run, as a
fraction of the land-fixed run's peak, for the car-body acceleration and the mid-span
displacement of the span under the car-body centre. Both runs start from the same static
equilibrium at the same position.
"""

from maglev_sim_ros.core.params import load_scenario
from maglev_sim_ros.core.simulation import make_stepper, run
from maglev_sim_ros.core.studies.checks import compare_solvers, history_error
import numpy as np
import pytest


def shanghai(**values):
    return load_scenario('transrapid_shanghai').with_values(**values)


# measured (1 s runs): k_c <= 1e7 below 0.1 %, k_c = 1e11 up to 1.3 % (500 km/h)
@pytest.mark.parametrize('speed_kmh', [100.0, 300.0, 500.0])
@pytest.mark.parametrize('k_c, tol', [(0.0, 0.005), (1.0e7, 0.005),
                                      pytest.param(1.0e11, 0.02, marks=pytest.mark.slow)])
def test_18dof_vehicle_matches_land_fixed(speed_kmh, k_c, tol):
    (case,) = compare_solvers(shanghai(), (speed_kmh,), (k_c,), duration=1.0)
    assert case['rel_err_car_body_accel'] < tol
    assert case['rel_err_midspan_disp'] < tol
    assert case['peak_car_body_accel_m_s2'] > 0.01  # the run is not trivially quiet


@pytest.mark.parametrize('accel', [8.0, -8.0])
def test_changing_speed_matches_land_fixed(accel):
    """Accelerating from 200 km/h and braking from 400 km/h at 8 m/s^2 for 1 s."""
    V0 = 200 / 3.6 if accel > 0 else 400 / 3.6
    (case,) = compare_solvers(shanghai(), (V0 * 3.6,), (1.0e7,), duration=1.0,
                              speed_profile=lambda t, V: V + accel * t)
    assert case['rel_err_car_body_accel'] < 0.005
    assert case['rel_err_midspan_disp'] < 0.005


def test_speed_change_term_matters():
    """
    Dropping the moving frame's -A w_x term would show.

    The accelerating run differs from the constant-speed one by far more than the MEM-FEM agreement
    above.
    """
    sc = shanghai(**{'simulation.duration': 1.0, 'simulation.solver': 'mem'})
    steady = run(sc)
    accel = run(sc, speed_profile=lambda t: sc.simulation.speed + 8.0 * t)
    assert history_error(accel.midspan_displacement, steady.midspan_displacement) > 0.01


def _tongji(dt, duration, **values):
    """Tongji runs, moving frame and land-fixed, from the same equilibrium."""
    sc = load_scenario('tongji_test_line').with_values(**{
        'simulation.dt': dt, 'simulation.duration': duration, **values})
    return {s: run(sc.with_values(**{'simulation.solver': s})) for s in ('mem', 'fem')}


def _peak_error(a, b):
    return abs(np.max(np.abs(a)) / np.max(np.abs(b)) - 1.0)


@pytest.mark.parametrize('dt, duration', [(0.036, 20.0), (0.002, 6.0)])
def test_tongji_test_line(dt, duration):
    """
    The paper's verification case.

    10-DOF vehicle, 25 km/h, 50 elements per span, at the paper's dt = 0.036 s for its 20 s
    and at 2 ms for 6 s (the whole 20 s at 2 ms gave the same agreement, for four times the
    time of the suite's longest core test).

    The Tongji girder's damping is mass-proportional only (the fitted stiffness-proportional
    coefficient is negative and clipped to 0), so the joints' enrichment is undamped: the
    moving frame's default momentum scheme keeps it stable (docs/mem.md section 6; Newmark
    does not, next test). Mid-span and car-body acceleration histories and their peaks
    within 2 % of the land-fixed run (measured at 0.036 s over 20 s: 0.20 % and 0.96 %,
    peaks 0.11 % and 0.17 %; at 2 ms below 0.01 %).
    """
    res = _tongji(dt, duration)
    mem, fem = res['mem'], res['fem']
    assert history_error(mem.midspan_displacement, fem.midspan_displacement) < 0.02
    assert history_error(mem.car_body_acceleration, fem.car_body_acceleration) < 0.02
    assert _peak_error(mem.midspan_displacement, fem.midspan_displacement) < 0.02
    assert _peak_error(mem.car_body_acceleration, fem.car_body_acceleration) < 0.02
    # the span under the vehicle deflects by a fraction of a millimetre
    assert 2e-4 < np.max(mem.midspan_displacement) < 1e-3


def test_tongji_test_line_does_not_grow_over_60_s():
    """
    The paper's step, 60 s (about 60 spans).

    The moving frame's difference from the land-fixed run over the last 20 s is no larger than over
    the first 20 s (measured 0.19 % and 0.98 % against 0.20 % and 0.96 %), and the gap stays at its
    nominal 10 mm (the Newmark form closed it at 7.1 s).
    """
    res = _tongji(0.036, 60.0)
    mem, fem = res['mem'], res['fem']
    first, last = mem.t <= 20.0, mem.t >= 40.0
    for name in ('midspan_displacement', 'car_body_acceleration'):
        a, b = getattr(mem, name), getattr(fem, name)
        peak = np.max(np.abs(b))
        e_first = np.max(np.abs(a - b)[first]) / peak
        e_last = np.max(np.abs(a - b)[last]) / peak
        assert e_last < 0.02 and e_last < 1.1 * e_first, (name, e_first, e_last)
        assert np.max(np.abs(a[last])) < 1.01 * np.max(np.abs(a[first])), name
    assert np.min(mem.gap) > 0.0099


def test_undamped_joint_enrichment_needs_numerical_dissipation():
    """
    Known limit of the Newmark form, pinned (``simulation.mem_scheme: newmark``).

    Tongji at dt = 2 ms with plain average acceleration drifts away from the land-fixed run
    (measured 109 % of the car-body peak over 4 s); the default momentum scheme stays below
    0.01 % (previous tests).
    """
    sc = load_scenario('tongji_test_line').with_values(**{'simulation.dt': 0.002,
                                                          'simulation.duration': 4.0,
                                                          'simulation.mem_scheme': 'newmark'})
    fem = run(sc.with_values(**{'simulation.solver': 'fem'}))
    newmark = run(sc.with_values(**{'simulation.solver': 'mem'}))
    assert history_error(newmark.car_body_acceleration, fem.car_body_acceleration) > 0.2


def test_time_step_convergence_second_order():
    """Car-body acceleration error against dt = 0.125 ms falls at order ~2 (Newmark)."""
    sc = shanghai(**{'simulation.duration': 0.4, 'simulation.solver': 'mem',
                     'irregularity.kind': 'sine', 'irregularity.A_z': 1e-4,
                     'irregularity.lambda_z': 10.0})
    ref = run(sc.with_values(**{'simulation.dt': 0.000125}))
    errs, dts = [], [0.002, 0.001, 0.0005]
    for dt in dts:
        r = run(sc.with_values(**{'simulation.dt': dt}))
        stride = int(round(dt / 0.000125))
        errs.append(history_error(r.car_body_acceleration,
                                  ref.car_body_acceleration[::stride]))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 1.7 < slope < 2.5, (errs, slope)


@pytest.mark.parametrize('k_c', [0.0, 1.0e7])
def test_gap_rate_matches_land_fixed_across_joints(k_c):
    """
    The published gap rate.

    As magnets cross joints the moving frame's enrichment shape travels with the joint; its own
    rate must be in the gap rate (measured without it: 59 % of the peak off for a few steps at
    every crossing).
    """
    sc = shanghai(**{'guideway.k_c': k_c, 'simulation.duration': 0.6})
    res = {}
    for solver in ('mem', 'fem'):
        st = make_stepper(sc.with_values(**{'simulation.solver': solver}))
        rates = []
        for _ in range(600):
            rates.append(st.step().gap_rate.copy())
        res[solver] = np.array(rates)
    peak = np.max(np.abs(res['fem']))
    assert np.max(np.abs(res['mem'] - res['fem'])) < 0.02 * peak
