"""
What a step gives back.

The outputs record, its filling from the stepper's state, and the errors a step raises
(:mod:`.stepper` re-exports them all).
"""

from __future__ import annotations

import numpy as np

from . import laws

N_MAGNETS = 8


class SimulationError(RuntimeError):
    """The simulated state became physically invalid; carries the time ``t`` (s)."""

    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.t = t


class GapClosedError(SimulationError):
    """A magnet touched the guideway: gap at or below the contact gap."""

    def __init__(self, t: float, magnet: int, gap: float, gaps: np.ndarray):
        super().__init__(f't = {t:.6f} s: magnet {magnet} gap {gap * 1e3:.3f} mm closed '
                         f'(contact); gaps mm = {np.round(gaps * 1e3, 3).tolist()}', t)
        self.magnet = magnet
        self.gap = gap
        self.gaps = np.array(gaps)


class NonFiniteStateError(SimulationError):
    """The state became NaN or infinite."""

    def __init__(self, t: float, what: str):
        super().__init__(f't = {t:.6f} s: non-finite {what}', t)
        self.what = what


class StepInputError(ValueError):
    """A step input (currents, speed) was refused; the state is unchanged."""


class StepOutputs:
    """
    What one step produces. Arrays are reused by the next step: copy what you keep.

    Per magnet (1 front ... 8 rear): ``gap`` (m), ``gap_rate`` (m/s), ``magnet_velocity`` and
    ``magnet_acceleration`` (absolute vertical, m/s and m/s^2, down +), ``current`` (A),
    ``force`` (N, attracting +), ``guideway_deflection`` (m, down +, under the magnet),
    ``irregularity`` (m). Car body: ``car_body_bounce`` (m), ``car_body_pitch`` (rad,
    nose-down +), ``car_body_acceleration`` (m/s^2, down +), ``car_body_pitch_acceleration``
    (rad/s^2). ``midspan_displacement`` (m, down +) of the span under the car-body centre.
    ``t`` (s), ``position`` (m, car-body centre along the line), ``speed`` (m/s),
    ``longitudinal_acceleration`` (m/s^2). ``currents_clipped``: entries clipped this step.
    ``per_magnet``: the eight per-magnet arrays as the rows of one array (in the order of
    :attr:`PER_MAGNET`), so that a check of them all is one reduction; ``flat``: the same
    values as one row (a view).
    """

    PER_MAGNET = ('gap', 'gap_rate', 'magnet_velocity', 'magnet_acceleration', 'current',
                  'force', 'guideway_deflection', 'irregularity')
    #: the scalar outputs (floats), in one order for everything that copies them
    SCALARS = ('t', 'position', 'speed', 'longitudinal_acceleration', 'car_body_bounce',
               'car_body_pitch', 'car_body_acceleration', 'car_body_pitch_acceleration',
               'midspan_displacement')
    __slots__ = ('t', 'position', 'speed', 'longitudinal_acceleration', 'car_body_bounce',
                 'car_body_pitch', 'car_body_acceleration', 'car_body_pitch_acceleration',
                 'midspan_displacement', 'currents_clipped', 'newton_iterations',
                 'per_magnet', 'flat') + PER_MAGNET

    def __init__(self):
        self.flat = np.zeros(len(self.PER_MAGNET) * N_MAGNETS)
        self.per_magnet = self.flat.reshape(len(self.PER_MAGNET), N_MAGNETS)
        for name, row in zip(self.PER_MAGNET, self.per_magnet):
            setattr(self, name, row)
        for name in self.SCALARS:
            setattr(self, name, 0.0)
        self.currents_clipped = 0
        self.newton_iterations = 0

    def as_dict(self) -> dict:
        """Return a copy as plain Python values (lists for the per-magnet arrays)."""
        out = {}
        for name in self.__slots__:
            if name in ('per_magnet', 'flat'):
                continue
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


def fill_outputs(st, F, current, n_clipped, iterations=0, interface=None) -> None:
    """
    Every output of ``st.out`` from the committed state of the stepper ``st``.

    ``F`` (N) and ``current`` (A) per magnet; ``interface``: the step's own ``(gap,
    deflection, irregularity)`` under the magnets (m), else they are evaluated from the
    state (:func:`.laws.gap`).
    """
    o = st.out
    gw = st.guideway
    md = st.mdofs
    X = st.s + st.offsets
    rows, rate_rows = st._rows, st._rate_rows
    if rows is None:
        rows, rate_rows = gw.rows(st.offsets), gw.rate_rows(st.offsets)
    if interface is None:
        o.guideway_deflection[:] = np.einsum('kp,kp->k', rows[1], st.u[rows[0]])
        o.irregularity[:] = st.irregularity.z(X)
        o.gap[:] = laws.gap(st.h0, st.q[md], o.guideway_deflection, o.irregularity)
    else:  # the step's own gap, deflection and irregularity under the magnets
        o.gap[:], o.guideway_deflection[:], o.irregularity[:] = interface
    wdot = gw.deflection_rate_at(st.u, st.ud, st.offsets, rate_rows)
    o.gap_rate[:] = st.qd[md] - wdot - st.V * st.irregularity.dz_dX(X)
    o.magnet_velocity[:] = st.qd[md]
    o.magnet_acceleration[:] = st.qdd[md]
    o.current[:] = current
    o.force[:] = F
    fill_scalar_outputs(st, n_clipped, iterations)


def fill_scalar_outputs(st, n_clipped, iterations, midspan=None) -> None:
    """Return the scalar outputs of ``st.out``; ``midspan`` (m) if the caller has it already."""
    o = st.out
    o.t, o.position, o.speed, o.longitudinal_acceleration = st.t, st.s, st.V, st.A
    o.car_body_bounce, o.car_body_pitch = float(st.q[0]), float(st.q[1])
    o.car_body_acceleration = float(st.qdd[0])
    o.car_body_pitch_acceleration = float(st.qdd[1])
    if midspan is None:
        mid = st._mid_rows
        midspan = float(st.guideway.midspan_displacement(st.u) if mid is None
                        else mid[1] @ st.u[mid[0]])
    o.midspan_displacement = midspan
    o.currents_clipped = n_clipped
    o.newton_iterations = iterations
