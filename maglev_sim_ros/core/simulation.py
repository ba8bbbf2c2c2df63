"""
Build a stepper from a scenario and run it: what the studies, the CLI and the node call.

Start position
    Both solvers start with the car-body centre at ``s0 = (n + 1/2) L`` (m), over the middle
    of a span, with ``n`` the number of spans the land-fixed model keeps clear behind the
    rear magnet (:data:`FEM_MARGIN_SPANS`). The moving-frame solver starts at the same ``s0``
    so that the two see the same supports at the same times.
Land-fixed route
    The land-fixed model needs the whole route meshed: its span count is the larger of
    ``GuidewayParams.n_spans`` and what the run's travel plus the vehicle and
    :data:`FEM_MARGIN_SPANS` spans at each end require.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np

from .params import Scenario
from .step.stepper import CoupledStepper

#: spans kept between the vehicle and each end of the land-fixed model
FEM_MARGIN_SPANS = 4


def start_position(scenario: Scenario) -> float:
    """Return the initial car-body position along the line, m (module docstring)."""
    L = scenario.guideway.L
    half = scenario.vehicle.length / 2
    n = FEM_MARGIN_SPANS + math.ceil(half / L)
    return (n + 0.5) * L


def fem_spans_needed(scenario: Scenario, travel: float) -> int:
    """Spans a land-fixed model needs for ``travel`` metres of car-body motion."""
    L = scenario.guideway.L
    s0 = start_position(scenario)
    front = s0 + travel + scenario.vehicle.length / 2
    return max(scenario.guideway.n_spans, math.ceil(front / L) + FEM_MARGIN_SPANS)


def make_guideway(scenario: Scenario, travel: float | None = None):
    """
    Return the guideway model named by ``scenario.simulation.solver``.

    ``travel`` (m): how far the land-fixed model must let the vehicle go; by default the
    scenario's ``speed * duration`` plus one span.
    """
    solver = scenario.simulation.solver
    if solver == 'fem':
        from .guideway.fem import LandFixedGuideway
        if travel is None:
            sim = scenario.simulation
            if sim.duration <= 0:
                raise ValueError('the land-fixed solver needs a finite duration (a route); '
                                 'use solver mem for open-ended runs')
            travel = sim.speed * sim.duration + scenario.guideway.L
        gp = scenario.guideway.replace(n_spans=fem_spans_needed(scenario, travel))
        return LandFixedGuideway(gp)
    from .guideway.mem.frame import MovingFrameGuideway
    return MovingFrameGuideway(scenario.guideway, scenario.vehicle)


def make_stepper(scenario: Scenario, travel: float | None = None,
                 kernel: str = 'auto') -> CoupledStepper:
    """
    Return a :class:`CoupledStepper` at the static equilibrium of the start position.

    ``kernel``: 'auto' (compiled where Numba is installed), 'numba' or 'numpy' (the
    reference path); see :mod:`.compiled`.
    """
    return CoupledStepper(scenario, make_guideway(scenario, travel), start_position(scenario),
                          kernel=kernel)


@dataclass
class RunResult:
    """Time histories of a run (SI units; see :class:`~.stepper.StepOutputs`)."""

    t: np.ndarray
    position: np.ndarray
    speed: np.ndarray
    car_body_acceleration: np.ndarray
    car_body_pitch_acceleration: np.ndarray
    midspan_displacement: np.ndarray
    gap: np.ndarray          # (n, n_magnets)
    current: np.ndarray      # (n, n_magnets)
    force: np.ndarray        # (n, n_magnets)
    guideway_deflection: np.ndarray  # (n, n_magnets)
    section_acceleration: np.ndarray  # (n, n_sections): every car body's, m/s^2 (down +)
    wall_time: float = 0.0
    counters: dict = field(default_factory=dict)

    def summary(self, settle_time: float = 0.0) -> dict:
        """
        Peaks after ``settle_time`` (s): what the paper's figures plot.

        The car body's peak is the largest of its sections' (one section: its car body's);
        a train adds ``max_section_acceleration_m_s2``, every section's (front first, m/s^2).
        """
        keep = self.t >= settle_time
        sim_time = float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0
        out = {
            'simulated_s': sim_time,
            'wall_s': self.wall_time,
            'real_time_factor': sim_time / self.wall_time if self.wall_time > 0 else math.inf,
            'max_car_body_acceleration_m_s2': float(np.max(np.abs(
                self.section_acceleration[keep]))),
            'max_midspan_displacement_m': float(np.max(np.abs(
                self.midspan_displacement[keep]))),
            'min_gap_m': float(np.min(self.gap[keep])),
            'max_gap_m': float(np.max(self.gap[keep])),
            'max_current_A': float(np.max(self.current[keep])),
            'settle_time_s': settle_time,
        }
        if self.section_acceleration.shape[1] > 1:  # a train: every section's car body
            out['max_section_acceleration_m_s2'] = np.max(
                np.abs(self.section_acceleration[keep]), axis=0).tolist()
        return out


def scenario_kpis(scenario: Scenario, dt: float, gap, current, acceleration) -> dict:
    """
    Return :func:`.metrics.kpi.run_kpis` of histories sampled every ``dt`` s.

    Judged by ``scenario``: its ``kpi`` block (gap margin, comfort limit) and its magnets'
    contact gap and current limits. ``gap``, ``current`` (n, magnets); ``acceleration``
    (n, sections) or (n,).
    """
    from .metrics.kpi import run_kpis
    mag, kp = scenario.magnet, scenario.kpi
    return run_kpis(dt, gap, current, acceleration, gap_margin=kp.gap_margin,
                    h_contact=mag.h_contact, i_min=mag.i_min, i_max=mag.i_max,
                    comfort_limit=kp.comfort_limit)


def running_kpis(scenario: Scenario, history: float = 300.0):
    """
    Return a :class:`.metrics.running.RunningKpis` judged as :func:`scenario_kpis` judges.

    Fed a step's outputs (:class:`.StepOutputs`) every ``scenario.simulation.dt``, for the
    scenario's vehicle (its magnets and sections); ``history``: the comfort history kept, s
    (at least two samples, at most :data:`.metrics.running.MAX_HISTORY` samples).
    """
    from .metrics.running import history_samples, RunningKpis
    from .step.outputs import StepOutputs
    mag, kp, dt = scenario.magnet, scenario.kpi, scenario.simulation.dt
    lay = scenario.vehicle.layout
    return RunningKpis(dt, StepOutputs.PER_MAGNET, lay.n_magnets, StepOutputs.PER_SECTION,
                       lay.n_sections, history_samples(history, dt),
                       gap_margin=kp.gap_margin, h_contact=mag.h_contact, i_min=mag.i_min,
                       i_max=mag.i_max, comfort_limit=kp.comfort_limit)


def kpis(scenario: Scenario, result: RunResult, settle_time: float = 0.0) -> dict:
    """Return the key figures of ``result``, a run of ``scenario``, after ``settle_time`` (s)."""
    keep = result.t >= settle_time
    return scenario_kpis(scenario, scenario.simulation.dt, result.gap[keep],
                         result.current[keep], result.section_acceleration[keep])


def run(scenario: Scenario, stepper: CoupledStepper | None = None,
        speed_profile=None, n_steps: int | None = None, loop=None) -> RunResult:
    """
    Run ``scenario`` with the built-in controller and return the histories.

    ``speed_profile``: optional callable ``t -> V`` (s -> m/s) giving the speed at the end of
    each step; otherwise the speed stays at ``scenario.simulation.speed``. ``loop``: a
    :class:`~.sensing.sensed_loop.SensedLoop` around the stepper (sensors, coils, faults)
    to step instead; the histories are its true outputs.
    """
    sim = scenario.simulation
    if n_steps is None:
        n_steps = int(round(sim.duration / sim.dt))
    if loop is not None:
        stepper = loop.stepper
    if stepper is None:
        travel = None
        if speed_profile is not None and sim.solver == 'fem':
            ts = np.arange(n_steps + 1) * sim.dt
            travel = float(np.trapezoid([speed_profile(t) for t in ts], ts)) + scenario.guideway.L
        stepper = make_stepper(scenario, travel)
    n = n_steps + 1
    hist = {k: np.zeros(n) for k in ('t', 'position', 'speed', 'car_body_acceleration',
                                     'car_body_pitch_acceleration', 'midspan_displacement')}
    arrays = {k: np.zeros((n, stepper.magnets.n_magnets))
              for k in ('gap', 'current', 'force', 'guideway_deflection')}
    arrays['section_acceleration'] = np.zeros((n, stepper.vehicle.layout.n_sections))

    def record(j, o):
        for k in hist:
            hist[k][j] = getattr(o, k)
        for k in arrays:
            arrays[k][j] = getattr(o, k)

    record(0, stepper.out)
    step = stepper.step if loop is None else loop.step
    t0 = time.perf_counter()
    for j in range(1, n):
        speed = None if speed_profile is None else speed_profile(j * sim.dt)
        record(j, step(speed=speed))
    wall = time.perf_counter() - t0
    return RunResult(**hist, **arrays, wall_time=wall,
                     counters={'steps': stepper.n_steps,
                               'currents_clipped': stepper.n_currents_clipped,
                               'newton_iterations': stepper.n_newton_iterations})
