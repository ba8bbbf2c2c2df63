"""
The compiled back-end of the coupled step.

It marshals the stepper's state into the records of :func:`.compiled.advance` and turns
its status into the stepper's errors. It offers what :class:`.backend_numpy.NumpyBackend`
offers: ``entry(op, kept)`` (what the cache keeps of an operator: the guideway's band
parts, factors of the effective matrix without pivoting where they are accurate, the rows;
see :class:`.compiled.KernelOperator`) and ``advance(...)`` (one step, committed through
the stepper).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import compiled, laws
from .operators import GuidewayOperator, kept_rows
from .step_io import fill_scalar_outputs, GapClosedError, N_MAGNETS, NonFiniteStateError


class KernelEntry(NamedTuple):
    """
    What the compiled back-end keeps of one guideway operator.

    The kernel's :class:`.compiled.KernelOperator` (``op``), and whether the guideway has
    a mid-span row (else its mid-span displacement is asked for after the step).
    """

    op: compiled.KernelOperator
    has_mid: bool


class CompiledBackend:
    """One compiled call per step (:mod:`.compiled`) for the stepper ``st``."""

    name = 'numba'
    #: how closely the unpivoted factors' ``S^-1 N`` must match LAPACK's (relative)
    factor_check_tol = 1e-10

    def __init__(self, st):
        self.st = st
        n, nv = st.guideway.n_dof, st.vehicle.n_dof
        ma = st.ma
        momentum = (laws.MomentumWeights(True, ma.b, ma.g1, ma.e1, ma.k, ma.alpha_m,
                                         ma.alpha_f) if st.momentum else
                    laws.MomentumWeights(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        newton = compiled.NewtonSettings(st.newton_max_iter, st._newton_abs_tol,
                                         st._affine_force, st.h_contact)
        # the momentum scheme's state, or arrays the kernel does not read (Newmark)
        self._unused = (np.zeros((3, n)), np.zeros((3, n)))
        self._work = np.zeros(compiled.work_size(N_MAGNETS))
        self._ints = np.zeros(5, dtype=np.int64)
        self._F = np.zeros(N_MAGNETS)
        self._no_currents = np.zeros(N_MAGNETS)
        self._mid = np.zeros(1)
        self._no_mid = (np.zeros(0, dtype=np.int64), np.zeros(0))
        self._no_pivots = np.zeros(0, dtype=np.int32)
        self._no_twist = np.full(1, -1, dtype=np.int64)  # factors from the top only
        self._const_factors = None  # the factors of constant matrices, once known
        self._momentum_templates = None  # (the parts' M template, V, combined)
        vehicle = compiled.VehicleArrays(
            st._Mv, st._Cv, st._Kv, st._gv, st._Sv_inv, st._SvB, st._Fv,
            np.ascontiguousarray(st.mdofs, dtype=np.int64))
        space = compiled.Workspace(np.zeros(4 * n), np.zeros(n), self._work, self._ints,
                                   self._mid)
        o = st.out
        outputs = compiled.Outputs(o.gap, o.guideway_deflection, o.gap_rate,
                                   o.magnet_velocity, o.magnet_acceleration, o.current,
                                   o.force)
        # the records that are fixed for the stepper, as compiled.advance's first arguments
        self._fixed = compiled.fields(st.weights, momentum, st.magnets.force_law,
                                      st.magnets.gains, newton, vehicle, space, outputs)
        self._spare_v = (np.zeros(nv), np.zeros(nv), np.zeros(nv))

    # ------------------------------------------------------------------ operators
    def entry(self, op: GuidewayOperator, kept: bool) -> KernelEntry:
        """
        Return the kernel's operator record for ``op``.

        One memory layout for every call (so that the kernel compiles once): factors in
        Fortran order, the rest C-ordered (the band parts already are). The unpivoted
        factors (faster to solve with, smaller to keep) are worth their own factorisation
        only for an operator that is kept (``kept``) or never changes.
        """
        st = self.st
        constant = st.builder.constant_lu is not None
        if kept:
            op = kept_rows(op)
        c = np.ascontiguousarray
        op = op._replace(idx=c(op.idx), vals=c(op.vals),
                         rate_rows=tuple(c(a) for a in op.rate_rows))
        factors = (self._factors(op) if kept or constant else
                   (np.asfortranarray(op.lu), np.ascontiguousarray(op.piv, dtype=np.int32)))
        return self._kernel_operator(op, st.guideway.band_parts(), factors)

    def _kernel_operator(self, op, parts, factors) -> KernelEntry:
        """
        Return the record of ``op`` with the given band parts and factors.

        The matrices are given by the guideway's :class:`~.guideway_base.BandParts`
        ``parts`` and the effective matrix by ``factors`` (``(lu, piv)``).
        """
        st = self.st
        gw = st.guideway
        mid = self._no_mid if op.mid_rows is None else (
            np.ascontiguousarray(op.mid_rows[0], dtype=np.int64),
            np.ascontiguousarray(op.mid_rows[1], dtype=float))
        templates, values = parts.templates, parts.values
        if len(templates) == 3:  # no G (read only by the momentum scheme): stand-ins
            templates = (*templates, templates[2])
            values = np.vstack([values, np.zeros((1, values.shape[1]))])
        elif st.momentum:
            # the kernel's history reads A1 = k M + C + V G and A2 = K - k V G (one band
            # pass instead of two); the templates at one speed are shared by every phase,
            # so they are combined once per speed
            k, V = st.ma.k, gw.V
            memo = self._momentum_templates
            if memo is None or memo[0] is not templates[0] or memo[1] != V:
                tM, tC, tK, tG = templates
                combined = (tM, np.array(k * tM + tC + V * tG, order='C'),
                            np.array(tK - k * V * tG, order='C'), tG)
                memo = self._momentum_templates = (tM, V, combined)
            templates = memo[2]
            values = np.array([values[0], k * values[0] + values[1] + V * values[3],
                               values[2] - k * V * values[3], values[3]], order='C')
        return KernelEntry(compiled.KernelOperator(
            *templates, parts.runs, parts.rows, parts.cols, values, gw.kl, gw.ku,
            *factors, self._no_twist, op.Fg, op.idx, op.vals, *op.rate_rows, *mid),
            op.mid_rows is not None)

    def _factors(self, op: GuidewayOperator):
        """
        Return the factors ``(lu, piv)`` the kernel solves with.

        The effective matrix factored without pivoting (:func:`compiled.band_lu_factor`,
        ``kl + ku + 1`` rows, empty ``piv``), if its multipliers stay below
        :data:`compiled.MAX_MULTIPLIER` and its response to the magnet forces ``S^-1 N``
        matches LAPACK's ``Xn`` to :attr:`factor_check_tol`; else LAPACK's partially
        pivoted ``lu, piv``. Matrices that never change are factored once.
        """
        st = self.st
        constant = st.builder.constant_lu is not None
        if constant and self._const_factors is not None:
            return self._const_factors
        gw = st.guideway
        S = np.array(st.builder.effective(op.M, op.C, op.K), order='F')
        growth = compiled.band_lu_factor(S, gw.kl, gw.ku)
        ok = 0.0 <= growth <= compiled.MAX_MULTIPLIER
        if ok:
            X = np.array(op.N, order='F')
            for k in range(X.shape[1]):
                compiled.band_lu_solve(S, gw.kl, gw.ku, self._no_pivots, X[:, k])
            ok = np.abs(X - op.Xn).max() <= self.factor_check_tol * np.abs(op.Xn).max()
        if ok:
            out = (S, self._no_pivots)
        else:
            out = (np.asfortranarray(op.lu), np.ascontiguousarray(op.piv, dtype=np.int32))
        if constant:
            self._const_factors = out
        return out

    # ------------------------------------------------------------------ step
    def advance(self, op: KernelEntry, z, t1, currents, step) -> None:
        """
        Advance one step in one compiled call, committed through ``st.commit``.

        ``op``: the :class:`KernelEntry`; ``z``: the irregularity (m) under the magnets at
        the step's end ``t1`` (s); ``currents``: the given coil currents (A), or None for
        the control law; ``step``: the stepper's :class:`~.stepper.StepMotion` (end time,
        position, speed, clipped given currents).
        """
        st = self.st
        u1, ud1, udd1 = st._spare
        q1, qd1, qdd1 = self._spare_v
        F = self._F
        F[:] = st._F
        ints = self._ints
        use_currents = currents is not None
        gm, gm1 = (st._m, st._m1) if st.momentum else self._unused
        compiled.advance(
            *self._fixed, *op.op,
            st.u, st.ud, st.udd, st.q, st.qd, st.qdd, gm,  # old (compiled.KernelState)
            u1, ud1, udd1, q1, qd1, qdd1, gm1,  # new
            # inputs (compiled.StepInputs)
            z, z if st._smooth else st.irregularity.dz_dX(step.s1 + st.offsets), step.V1,
            st.guideway.V if st.momentum else step.V1,
            currents if use_currents else self._no_currents, use_currents, F)
        status, iterations, clipped, unconverged, _ = ints.tolist()  # Python ints at once
        if status != compiled.OK:
            raise self._error(status, t1)
        self._spare_v = (st.q, st.qd, st.qdd)
        n_clip = step.n_given + clipped
        self._F = st.commit(step, (q1, qd1, qdd1), F, iterations, not unconverged, n_clip)
        if not st._smooth:  # a smooth guideway's stays zero
            st.out.irregularity[:] = z
        mid = float(self._mid[0] if op.has_mid else st.guideway.midspan_displacement(st.u))
        fill_scalar_outputs(st, n_clip, iterations, mid)

    def _error(self, status: int, t1: float):
        """Return the stepper's error for a status of :func:`compiled.advance` at ``t1`` (s)."""
        if status == compiled.SINGULAR_NEWTON:
            return NonFiniteStateError(t1, 'magnet force Newton matrix (singular)')
        if status == compiled.NONFINITE_FORCES:
            return NonFiniteStateError(t1, 'magnet forces or gaps')
        if status == compiled.GAP_CLOSED:
            h = compiled.gaps_of(self._work, N_MAGNETS).copy()
            k = int(self._ints[4])
            return GapClosedError(t1, k + 1, float(h[k]), h)
        return NonFiniteStateError(t1, 'vehicle or guideway state')
