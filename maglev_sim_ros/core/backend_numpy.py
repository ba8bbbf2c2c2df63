"""
The NumPy back-end of the coupled step: the reference implementation of its algebra.

After the guideway operator is known (:mod:`.operators`), one step is: the guideway's
history right-hand side (BLAS band products) and its solve (LAPACK ``dgbtrs``), the
vehicle's free response, Newton's method on the eight magnet forces (:mod:`.laws`' force
and control laws), the checks, and the new states by the laws' Newmark or momentum
weights. :mod:`.backend_numba` does the same in one compiled call; both offer
``entry(op, kept)`` (what the back-end keeps of an operator) and ``advance(...)``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack
from scipy.linalg.blas import daxpy as _axpy
from scipy.linalg.blas import dgbmv as _gbmv
from scipy.linalg.lapack import dgesv as _gesv

from . import laws
from .operators import GuidewayOperator, kept_rows
from .step_io import fill_outputs, GapClosedError, N_MAGNETS, NonFiniteStateError


class NumpyBackend:
    """The step's algebra with NumPy, BLAS and LAPACK for the stepper ``st``."""

    name = 'numpy'
    #: the operator cache's byte limit on this path: its records hold the bands, LAPACK's
    #: factors and ``S^-1 N`` (0.46 MB a phase of the Shanghai moving frame), so that a
    #: span's 300 phases at 300 km/h fit (the compiled step's 50 MB hold ~450 of its own)
    cache_bytes = 300e6

    def __init__(self, st):
        self.st = st
        st._cache.max_bytes = max(st._cache.max_bytes, self.cache_bytes)
        n = st.guideway.n_dof
        self._tmp, self._hist = np.zeros(n), np.zeros(n)
        self._eye = np.eye(N_MAGNETS)

    def entry(self, op: GuidewayOperator, kept: bool) -> GuidewayOperator:
        """
        Return ``op`` itself, or for the cache (``kept``) a copy of its own.

        The copy has its bands in Fortran order (BLAS dgbmv takes that as is; it copies a
        C-ordered band every call) and its rows copied.
        """
        if not kept:
            return op
        f = np.asfortranarray
        return kept_rows(op)._replace(M=f(op.M).copy(), C=f(op.C).copy(),
                                      K=f(op.K).copy(), G=f(op.G).copy())

    def advance(self, op: GuidewayOperator, z, t1, currents, step) -> None:
        """
        Advance one step, committed through ``st.commit``, and fill the outputs.

        With the operator ``op``, irregularity ``z`` (m) under the magnets at the step's
        end ``t1`` (s) and the given ``currents`` (A, or None: control law); ``step``: the
        stepper's :class:`~.stepper.StepMotion`. Raises :class:`NonFiniteStateError` or
        :class:`GapClosedError` (nothing committed).
        """
        st = self.st
        x0 = self._guideway_free_response(op)
        w0 = np.einsum('kp,kp->k', op.vals, x0[op.idx])
        q, qd, qdd = st.q, st.qd, st.qdd
        rv = st._gv + self._vehicle_history(q, qd, qdd)
        qfree = st._Sv_inv @ rv
        md = st.mdofs
        vh, ah = laws.rate_history(st.weights, q[md], qd[md], qdd[md])
        F, i_mag, clipped, it, converged = self._newton(op, qfree[md], w0, vh, ah, z,
                                                        currents, t1)
        y = qfree[md] - st._Fv @ F
        w = w0 + op.Fg @ F
        h = laws.gap(st.h0, y, w, z)
        if not (math.isfinite(F.sum()) and math.isfinite(h.sum())):
            raise NonFiniteStateError(t1, 'magnet forces or gaps')
        if np.any(h <= st.h_contact):
            k = int(np.argmin(h))
            raise GapClosedError(t1, k + 1, float(h[k]), h)
        q1 = qfree - st._SvB @ F
        qd1, qdd1 = laws.newmark_rates(st.weights, q1, q, qd, qdd)
        u1, ud1, udd1 = st._spare  # the guideway's spare state buffers, no new arrays
        np.dot(op.Xn, F, out=u1)
        u1 += x0
        if st.momentum:
            self._momentum_update(op, u1, ud1, F)
        else:
            ud1[:], udd1[:] = laws.newmark_rates(st.weights, u1, st.u, st.ud, st.udd)
        if not math.isfinite(q1.sum() + u1.sum() + ud1.sum()):
            raise NonFiniteStateError(t1, 'vehicle or guideway state')
        n_clip = step.n_given + int(np.count_nonzero(clipped))
        st.commit(step, (q1, qd1, qdd1), F, it, converged, n_clip)
        st._rows, st._rate_rows, st._mid_rows = (op.idx, op.vals), op.rate_rows, op.mid_rows
        fill_outputs(st, F, i_mag, n_clip, it, (h, w, z))

    def _newton(self, op, y0, w0, vh, ah, z, currents, t1):
        """
        Solve for the magnet forces (N) by Newton's method from the last step's.

        Returns ``(F, currents, clipped, iterations, converged)`` (N, A, bool per magnet).
        """
        st = self.st
        c = st.weights
        Fv, Fg = st._Fv, op.Fg
        F = st._F.copy()
        for it in range(1, st.newton_max_iter + 1):
            y = y0 - Fv @ F
            h = laws.gap(st.h0, y, w0 + Fg @ F, z)
            Fh, dF_dh, dF_dv, dF_da, i_mag, clipped = st.magnets.force_and_derivatives(
                h, c.a1 * y - vh, c.a0 * y - ah, currents)
            dF_dy = dF_dh + c.a1 * dF_dv + c.a0 * dF_da
            # F = phi(F): d(phi)/dF = -dF_dy Fv - dF_dh Fg
            J = self._eye + dF_dy[:, None] * Fv + dF_dh[:, None] * Fg
            lu8, piv8, delta, info = _gesv(J, Fh - F)
            if info != 0:
                raise NonFiniteStateError(t1, 'magnet force Newton matrix (singular)')
            F += delta
            if not math.isfinite(F.sum()) or np.abs(delta).max() <= st._newton_abs_tol:
                return F, i_mag, clipped, it, True
            if st._affine_force:
                # linear law: the force is affine in the state, so one Newton step is exact,
                # with given currents always, with the control law unless a current clips
                if currents is not None:
                    return F, i_mag, clipped, it, True
                if not clipped.any():
                    y = y0 - Fv @ F
                    h = laws.gap(st.h0, y, w0 + Fg @ F, z)
                    i_new, clip_new = st.magnets.control_current(
                        h - st.h0, c.a1 * y - vh, c.a0 * y - ah)
                    if not clip_new.any():
                        return F, i_new, clipped, it, True
        # a current that keeps switching between clipped and free: keep the last iterate
        # (its residual is bounded by the last correction); the stepper counts it
        return F, i_mag, clipped, it, False

    def _vehicle_history(self, q, qd, qdd):
        """Return the vehicle's history right-hand side (:func:`.laws.history_weights`)."""
        st = self.st
        bm0, bm1, bm2, bc0, bc1, bc2 = laws.history_weights(st.weights)
        r = st._Mv @ (bm0 * q + bm1 * qd + bm2 * qdd)
        r += st._Cv @ (bc0 * q + bc1 * qd + bc2 * qdd)
        if st.weights.af:
            r -= st.weights.af * (st._Kv @ q)
        return r

    def _guideway_free_response(self, op):
        """Return ``S^-1`` times the guideway's history right-hand side (a kept buffer)."""
        st = self.st
        gw = st.guideway
        if st.momentum:
            r = self._momentum_history(op, gw.V)
        else:
            r = self._guideway_history(op, st.u, st.ud, st.udd)
        x0, info = lapack.dgbtrs(op.lu, gw.kl, gw.ku, r, op.piv, overwrite_b=True)
        return x0

    def _guideway_history(self, op, u, v, a):
        """
        Return the guideway's Newmark history right-hand side (a kept buffer).

        Computed with BLAS dgbmv, which reads LAPACK's band layout and accumulates in
        place (``y = alpha A x + beta y``): two or three band products, no temporaries.
        """
        c = self.st.weights
        bm0, bm1, bm2, bc0, bc1, bc2 = laws.history_weights(c)
        kl, ku = self.st.guideway.kl, self.st.guideway.ku
        t, r = self._tmp, self._hist
        n = len(u)
        np.multiply(u, bm0, out=t)
        _axpy(v, t, a=bm1)
        _axpy(a, t, a=bm2)
        _gbmv(n, n, kl, ku, 1.0, op.M, t, beta=0.0, y=r, overwrite_y=1)
        np.multiply(u, bc0, out=t)
        _axpy(v, t, a=bc1)
        _axpy(a, t, a=bc2)
        _gbmv(n, n, kl, ku, 1.0, op.C, t, beta=1.0, y=r, overwrite_y=1)
        if c.af:
            _gbmv(n, n, kl, ku, -c.af, op.K, u, beta=1.0, y=r, overwrite_y=1)
        return r

    def _momentum_history(self, op, V):
        """
        Return the momentum scheme's history right-hand side (a kept buffer).

        :meth:`.newmark.MomentumAlphaCoefficients.history` with BLAS band products; ``V``
        (m/s) the guideway's speed at ``t_{n+af}``.
        """
        st = self.st
        kl, ku = st.guideway.kl, st.guideway.ku
        tM, tC, tG, tK, c = st.ma.history_vectors(st.u, st.ud, *st._m)
        r = self._hist
        n = len(r)
        r[:] = c
        _gbmv(n, n, kl, ku, -1.0, op.M, tM, beta=1.0, y=r, overwrite_y=1)
        _gbmv(n, n, kl, ku, -1.0, op.C, tC, beta=1.0, y=r, overwrite_y=1)
        _gbmv(n, n, kl, ku, -V, op.G, tG, beta=1.0, y=r, overwrite_y=1)
        _gbmv(n, n, kl, ku, -1.0, op.K, tK, beta=1.0, y=r, overwrite_y=1)
        return r

    def _momentum_update(self, op, u1, ud1, F) -> None:
        """
        Write the momentum scheme's new state into ``ud1`` and the stepper's spare rows.

        ``ud1``, and the momentum, its rate and the force vector at ``t_{n+1}``
        (:meth:`.newmark.MomentumAlphaCoefficients.update`; ``f = N F``, ``F`` in N).
        """
        st = self.st
        ma = st.ma
        gw = st.guideway
        kl, ku, n, V = gw.kl, gw.ku, gw.n_dof, gw.V
        am, af = ma.alpha_m, ma.alpha_f
        u, ud, (p, pd, _) = st.u, st.ud, st._m
        p1, pd1, f1 = st._m1
        ud1[:] = laws.momentum_rate(ma, u1, u, ud)
        qdm = (1.0 - am) * ud + am * ud1
        qf = (1.0 - af) * u + af * u1
        np.multiply(p, -(1.0 - af), out=p1)
        _gbmv(n, n, kl, ku, 1.0, op.M, qdm, beta=1.0, y=p1, overwrite_y=1)
        _gbmv(n, n, kl, ku, -V, op.G, qf, beta=1.0, y=p1, overwrite_y=1)
        p1 *= 1.0 / af
        pd1[:] = laws.momentum_rate(ma, p1, p, pd)
        f1[:] = 0.0
        np.add.at(f1, op.idx, F[:, None] * op.vals)
