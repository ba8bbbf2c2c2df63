"""
Newmark time integration of ``M u'' + C u' + K u = f``.

Reference: N. M. Newmark, "A method of computation for structural dynamics", J. Eng. Mech.
Div. ASCE 85 (EM3) (1959) 67-94. The paper's guideway solver uses the constant average
acceleration member (text after its Eq. 9).

The family (``u, v, a``: displacement, velocity, acceleration at ``t_n``; ``dt`` the step)::

    u_{n+1} = u_n + dt v_n + dt^2 ((1/2 - beta) a_n + beta a_{n+1})
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1})

=============================  =======  =======  ========================================
member                         beta     gamma    properties (linear, fixed M, C, K)
=============================  =======  =======  ========================================
constant average acceleration  1/4      1/2      default; implicit; unconditionally
(trapezoidal rule)                               stable; 2nd order; no numerical damping;
                                                 conserves ``v.M v + u.K u`` exactly when
                                                 undamped; period elongation
                                                 ``omega_num = (2/dt) arctan(omega dt/2)``
linear acceleration            1/6      1/2      implicit; stable for ``omega dt <= 2 sqrt 3``
                                                 (= 3.464, dt <= 0.551 T); 2nd order
Fox-Goodwin                    1/12     1/2      stable for ``omega dt <= sqrt 6``; O(dt^4)
                                                 period error
central difference             0        1/2      explicit; not supported here (beta > 0)
damped average acceleration    (g+1/2)  g > 1/2  unconditionally stable, numerical damping,
                               ^2/4              1st order only
=============================  =======  =======  ========================================

Stability rules enforced by :class:`NewmarkCoefficients` (undamped linear analysis):
``gamma < 1/2`` gives negative numerical damping, growth for every ``dt``: **error**.
``gamma >= 1/2`` and ``beta >= gamma / 2``: unconditionally stable, accepted silently.
``gamma >= 1/2`` and ``beta < gamma / 2``: stable only for ``omega dt <= 1/sqrt(gamma/2 - beta)``
(:attr:`NewmarkCoefficients.omega_dt_critical`): accepted with a
:class:`NewmarkStabilityWarning`. Unconditional stability holds for a *fixed* linear system;
with matrices that change every step (the moving element method) it has to be checked by
tests against ``dt``.

Step in effective-stiffness form, with the constants of :class:`NewmarkCoefficients`::

    K_eff = K + a0 M + a1 C
    K_eff u_{n+1} = f_{n+1} + M (a0 u_n + a2 v_n + a3 a_n) + C (a1 u_n + a4 v_n + a5 a_n)
    a_{n+1} = a0 (u_{n+1} - u_n) - a2 v_n - a3 a_n
    v_{n+1} = v_n + a6 a_n + a7 a_{n+1}

The generalised-alpha method (Chung and Hulbert 1993), a Newmark member with weighted
balance points and controllable high-frequency dissipation, has its constants in
:class:`GeneralizedAlphaCoefficients` (same effective-stiffness form and update). It is
second order in ``dt`` as Chung and Hulbert state it (force at ``t_{n+1-af}``); as this
package uses it (matrices and force at ``t_{n+1}``, see the class) it is first order,
with an error of order ``af dt``. The moving frame's momentum-form scheme
(:class:`MomentumAlphaCoefficients`) is second order.

The step size: every class here takes ``dt`` (s, finite, > 0) and its constants hold for
that one step size; a run with another step size needs new coefficients (the stepper
keeps ``dt`` fixed). The weights the stepper's two back-ends use are these constants as
the record :class:`.laws.StepWeights` (:meth:`NewmarkCoefficients.step_weights`), where
the formulas of the history and of the update are written once (:mod:`.laws`).

Band storage is LAPACK's general band layout (that of :func:`scipy.linalg.solve_banded`):
``ab[ku + i - j, j] = A[i, j]``, shape ``(kl + ku + 1, n)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Union
import warnings

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack
from scipy.linalg.blas import dgbmv as _dgbmv

from . import laws

MatrixLike = Union[np.ndarray, Callable[[np.ndarray], np.ndarray], None]

AVERAGE_ACCELERATION = (0.25, 0.5)
LINEAR_ACCELERATION = (1.0 / 6.0, 0.5)


class NewmarkStabilityWarning(UserWarning):
    """A Newmark parameter choice that is only conditionally stable."""


@dataclass(frozen=True)
class NewmarkCoefficients:
    """
    Constants of one Newmark step of size ``dt`` (s) with parameters ``beta``, ``gamma``.

    ``a0 = 1/(beta dt^2)``, ``a1 = gamma/(beta dt)``, ``a2 = 1/(beta dt)``,
    ``a3 = 1/(2 beta) - 1``, ``a4 = gamma/beta - 1``, ``a5 = dt/2 (gamma/beta - 2)``,
    ``a6 = dt (1 - gamma)``, ``a7 = gamma dt``.

    Raises ``ValueError`` for ``dt`` not finite or ``<= 0``, ``beta`` not finite or ``<= 0``,
    ``gamma`` not finite or ``< 1/2``; warns (:class:`NewmarkStabilityWarning`) when
    ``beta < gamma/2`` (conditionally stable, see the module docstring).

    The object holds a small scratch cache for the allocation-free :meth:`update`; do not
    share one instance between threads that call ``update`` with ``out_v``/``out_a``.
    """

    dt: float
    beta: float = 0.25
    gamma: float = 0.5
    a0: float = field(init=False)
    a1: float = field(init=False)
    a2: float = field(init=False)
    a3: float = field(init=False)
    a4: float = field(init=False)
    a5: float = field(init=False)
    a6: float = field(init=False)
    a7: float = field(init=False)
    _scratch: dict = field(init=False, default_factory=dict, repr=False, compare=False,
                           hash=False)

    def __post_init__(self) -> None:
        dt, beta, gamma = (float(x) for x in (self.dt, self.beta, self.gamma))
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'Newmark dt: must be finite and > 0, got {self.dt!r}')
        if not (math.isfinite(beta) and beta > 0.0):
            raise ValueError(f'Newmark beta: must be finite and > 0 (beta = 0 is the explicit '
                             f'central-difference scheme, not supported), got {self.beta!r}')
        if not (math.isfinite(gamma) and gamma >= 0.5):
            raise ValueError(f'Newmark gamma: must be finite and >= 1/2 (gamma < 1/2 has '
                             f'negative numerical damping and grows for every dt), '
                             f'got {self.gamma!r}')
        if beta < 0.5 * gamma:
            warnings.warn(
                f'Newmark beta = {beta:g} < gamma/2 = {gamma / 2:g}: only conditionally '
                f'stable, omega * dt must stay <= {1.0 / math.sqrt(gamma / 2 - beta):.4g}',
                NewmarkStabilityWarning, stacklevel=3)
        s = object.__setattr__
        s(self, 'dt', dt)
        s(self, 'beta', beta)
        s(self, 'gamma', gamma)
        s(self, 'a0', 1.0 / (beta * dt * dt))
        s(self, 'a1', gamma / (beta * dt))
        s(self, 'a2', 1.0 / (beta * dt))
        s(self, 'a3', 1.0 / (2.0 * beta) - 1.0)
        s(self, 'a4', gamma / beta - 1.0)
        s(self, 'a5', 0.5 * dt * (gamma / beta - 2.0))
        s(self, 'a6', dt * (1.0 - gamma))
        s(self, 'a7', gamma * dt)

    def step_weights(self, alpha_m: float = 0.0, alpha_f: float = 0.0):
        """
        Return these constants with the balance weights of a generalised-alpha step.

        As :class:`.laws.StepWeights`; zero alphas: Newmark itself.
        """
        return laws.StepWeights(self.a0, self.a1, self.a2, self.a3, self.a4, self.a5,
                                self.a6, self.a7, 1.0 - alpha_m, 1.0 - alpha_f, alpha_m,
                                alpha_f)

    @property
    def omega_dt_critical(self) -> float:
        """Largest stable ``omega * dt`` of the undamped linear test equation (``inf``: none)."""
        if self.beta >= 0.5 * self.gamma:
            return math.inf
        return 1.0 / math.sqrt(0.5 * self.gamma - self.beta)

    # ------------------------------------------------------------------------------------
    def effective_stiffness(self, M, C, K):
        """
        ``K + a0 M + a1 C`` (new array); dense matrices or band arrays of one shape.

        ``C`` may be ``None`` (undamped).
        """
        return self.step_weights().effective(M, C, K)

    def history_rhs(self, M: MatrixLike, C: MatrixLike, u, v, a):
        """
        ``M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a)``.

        ``M`` and ``C``: dense arrays (``@``) or callables ``x -> A x`` (e.g. a banded
        matvec, see :func:`banded_matvec`); ``C`` may be ``None``.
        """
        pc, pm = laws.rate_history(self, u, v, a)
        r = _apply(M, pm)
        if C is not None:
            r = r + _apply(C, pc)
        return r

    def update(self, u_new, u, v, a, out_v=None, out_a=None):
        """
        Velocity and acceleration at ``t_{n+1}`` from ``u_{n+1}`` and the state at ``t_n``.

        ``a_new = a0 (u_new - u) - a2 v - a3 a``, ``v_new = v + a6 a + a7 a_new``.
        Returns ``(v_new, a_new)``. With ``out_v`` and ``out_a`` (preallocated arrays of the
        shape of ``u``) the results are written there and nothing is allocated after the
        first call for that shape; ``out_v`` may be ``v`` and ``out_a`` may be ``a`` (the
        state updated in place). ``u_new``, ``u`` must not alias the outputs.
        """
        if out_v is None and out_a is None:
            return laws.newmark_rates(self, u_new, u, v, a)
        if out_v is None or out_a is None:
            raise ValueError('update: give both out_v and out_a, or neither')
        w1, w2 = self._work(np.shape(u))
        # w1 = a_new, from the old v and a
        np.subtract(u_new, u, out=w1)
        w1 *= self.a0
        np.multiply(v, self.a2, out=w2)
        w1 -= w2
        np.multiply(a, self.a3, out=w2)
        w1 -= w2
        # v_new = v + a6 a + a7 a_new (old a still intact: out_a written last)
        np.multiply(a, self.a6, out=w2)
        if out_v is not v:
            np.copyto(out_v, v)
        out_v += w2
        np.multiply(w1, self.a7, out=w2)
        out_v += w2
        np.copyto(out_a, w1)
        return out_v, out_a

    def _work(self, shape):
        w = self._scratch.get(shape)
        if w is None:
            w = (np.empty(shape), np.empty(shape))
            self._scratch[shape] = w
        return w


@dataclass(frozen=True)
class GeneralizedAlphaCoefficients:
    """
    Constants of one generalised-alpha step of size ``dt`` (s), spectral radius ``rho_inf``.

    Reference: J. Chung and G. M. Hulbert, "A time integration algorithm for structural
    dynamics with improved numerical dissipation: the generalized-alpha method", J. Appl.
    Mech. 60 (1993) 371-375 (their Eqs. 25 and 17). The step uses the Newmark relations
    (module docstring) with the ``beta``, ``gamma`` below and satisfies

        M a_{n+1-am} + C v_{n+1-af} + K u_{n+1-af} = f_{n+1},   x_{n+1-c} = (1 - c) x_{n+1} + c x_n

    with ``am = alpha_m = (2 rho_inf - 1)/(rho_inf + 1)``, ``af = alpha_f = rho_inf/(rho_inf
    + 1)``, ``gamma = 1/2 - am + af``, ``beta = (1 - am + af)^2 / 4`` (= ``1/(1 + rho_inf)^2``):

    =======  ========  =======  ======  ======  ==============================================
    rho_inf  alpha_m   alpha_f  beta    gamma   properties (linear, fixed M, C, K)
    =======  ========  =======  ======  ======  ==============================================
    1        1/2       1/2      1/4     1/2     no numerical dissipation (average acceleration
                                                with mid-point balance)
    0.9      0.4211    0.4737   0.2770  0.5526  mild high-frequency damping (the moving-frame
                                                model with joints and no damping, docs/mem.md)
    0.8      1/3       4/9      0.3086  0.6111
    0.5      0         1/3      4/9     5/6     = HHT-alpha with alpha = -1/3
    0        -1        0        1       3/2     asymptotic annihilation (one-step)
    =======  ========  =======  ======  ======  ==============================================

    For every ``0 <= rho_inf <= 1``: unconditionally stable (``beta >= gamma/2``), spectral
    radius ``rho_inf`` at ``omega dt -> inf`` with the least low-frequency dissipation for
    that radius; second order in Chung and Hulbert's form, first order as used here (next
    paragraph).

    Deviation from the paper: the matrices AND the force are those at ``t_{n+1}`` (the paper
    takes ``f(t_{n+1-af})``; for matrices that change with the motion there are no
    matrices at ``t_{n+1-af}`` in the current coordinates). This costs an error of order
    ``af dt`` times the rate of change of ``K`` and ``f`` (first order in ``dt``, small at
    the ``V dt <= h/20`` the moving-frame model needs anyway).

    Effective-stiffness form (``a0 ... a5`` those of :class:`NewmarkCoefficients` with this
    ``beta``, ``gamma``, held in :attr:`newmark`)::

        K_eff = (1 - af) K + (1 - am) a0 M + (1 - af) a1 C
        K_eff u_{n+1} = f_{n+1} + M ((1 - am)(a0 u_n + a2 v_n + a3 a_n) - am a_n)
                        + C ((1 - af)(a1 u_n + a4 v_n + a5 a_n) - af v_n) - af K u_n

    then ``v_{n+1}``, ``a_{n+1}`` from the Newmark relations (:meth:`update`). Raises
    ``ValueError`` for ``rho_inf`` outside ``[0, 1]`` and for a bad ``dt``.
    """

    dt: float
    rho_inf: float = 0.9
    alpha_m: float = field(init=False)
    alpha_f: float = field(init=False)
    beta: float = field(init=False)
    gamma: float = field(init=False)
    newmark: NewmarkCoefficients = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        r = float(self.rho_inf)
        if not (math.isfinite(r) and 0.0 <= r <= 1.0):
            raise ValueError(f'generalised-alpha rho_inf: must be in [0, 1], got '
                             f'{self.rho_inf!r}')
        am = (2.0 * r - 1.0) / (r + 1.0)
        af = r / (r + 1.0)
        gamma = 0.5 - am + af
        beta = 0.25 * (1.0 - am + af) ** 2
        nm = NewmarkCoefficients(self.dt, beta, gamma)
        s = object.__setattr__
        s(self, 'dt', nm.dt)
        s(self, 'rho_inf', r)
        s(self, 'alpha_m', am)
        s(self, 'alpha_f', af)
        s(self, 'beta', beta)
        s(self, 'gamma', gamma)
        s(self, 'newmark', nm)

    def effective_stiffness(self, M, C, K):
        """``(1 - af) K + (1 - am) a0 M + (1 - af) a1 C`` (new array); ``C`` may be None."""
        return self.newmark.step_weights(self.alpha_m, self.alpha_f).effective(M, C, K)

    def history_rhs(self, M: MatrixLike, C: MatrixLike, K: MatrixLike, u, v, a):
        """
        Everything on the right of ``K_eff u_{n+1}`` except ``f_{n+1}`` (class docstring).

        ``M``, ``C``, ``K``: dense arrays or callables ``x -> A x``; ``C`` may be None.
        """
        bm0, bm1, bm2, bc0, bc1, bc2 = laws.history_weights(
            self.newmark.step_weights(self.alpha_m, self.alpha_f))
        r = _apply(M, bm0 * u + bm1 * v + bm2 * a)
        r = r - self.alpha_f * _apply(K, u)
        if C is not None:
            r = r + _apply(C, bc0 * u + bc1 * v + bc2 * a)
        return r

    def update(self, u_new, u, v, a, out_v=None, out_a=None):
        """``(v_{n+1}, a_{n+1})``: the Newmark relations, :meth:`NewmarkCoefficients.update`."""
        return self.newmark.update(u_new, u, v, a, out_v=out_v, out_a=out_a)


def _apply(A: MatrixLike, x):
    if callable(A):
        return A(x)
    return A @ x


def banded_matvec(ab, kl: int, ku: int, x, out=None):
    """
    ``y = A x`` for ``A`` in LAPACK general band storage ``ab[ku + i - j, j] = A[i, j]``.

    ``ab`` has shape ``(kl + ku + 1, n)``, ``A`` is ``n x n``; ``x`` has shape ``(n,)`` or
    ``(n, m)``. Loops over the ``kl + ku + 1`` diagonals only. Entries of ``ab`` outside the
    matrix (upper-left and lower-right corners) are ignored. ``out``: optional result array
    (must not alias ``x``).
    """
    ab = np.asarray(ab)
    x = np.asarray(x)
    nd, n = ab.shape
    if nd != kl + ku + 1:
        raise ValueError(f'banded_matvec: ab has {nd} rows, expected kl + ku + 1 = '
                         f'{kl + ku + 1}')
    if x.shape[0] != n:
        raise ValueError(f'banded_matvec: x has {x.shape[0]} rows, matrix has {n}')
    if x.ndim == 1 and ab.dtype == np.float64 and x.dtype == np.float64:
        # BLAS dgbmv reads the same layout and ignores the corners; no temporaries
        if out is None:
            return _dgbmv(n, n, kl, ku, 1.0, ab, x)
        return _dgbmv(n, n, kl, ku, 1.0, ab, x, beta=0.0, y=out, overwrite_y=1)
    if out is None:
        out = np.zeros(x.shape, dtype=np.result_type(ab, x))
    else:
        if out.shape != x.shape:
            raise ValueError('banded_matvec: out has the wrong shape')
        out[...] = 0.0
    col = (slice(None),) + (None,) * (x.ndim - 1)
    for d in range(-kl, ku + 1):          # d = j - i, the diagonal's offset
        row = ab[ku - d]
        if d >= 0:
            if d >= n:
                continue
            out[:n - d] += row[d:][col] * x[d:]
        else:
            e = -d
            if e >= n:
                continue
            out[e:] += row[:n - e][col] * x[:n - e]
    return out


def dense_to_banded(A, kl: int, ku: int):
    """Band storage ``ab`` (shape ``(kl + ku + 1, n)``) of the square matrix ``A``."""
    A = np.asarray(A)
    n = A.shape[0]
    ab = np.zeros((kl + ku + 1, n), dtype=A.dtype)
    for d in range(-kl, ku + 1):
        diag = np.diagonal(A, offset=d)
        if d >= 0:
            ab[ku - d, d:] = diag
        else:
            ab[ku - d, :n + d] = diag
    return ab


class NewmarkLinearSystem:
    """
    Newmark integration of a fixed linear system ``M u'' + C u' + K u = f(t)`` (dense).

    ``K_eff`` is factorised once: Cholesky (:func:`scipy.linalg.cho_factor`) when it is
    symmetric positive definite, else LU (:func:`scipy.linalg.lu_factor`). The initial
    acceleration solves ``M a0 = f0 - C v0 - K u0``.

    Attributes ``t``, ``u``, ``v``, ``a`` hold the current state (updated in place by
    :meth:`step`).
    """

    def __init__(self, M, C, K, dt: float, beta: float = 0.25, gamma: float = 0.5,
                 u0=None, v0=None, f0=None, t0: float = 0.0):
        self.M = np.atleast_2d(np.asarray(M, dtype=float))
        n = self.M.shape[0]
        self.C = np.zeros((n, n)) if C is None else np.atleast_2d(np.asarray(C, dtype=float))
        self.K = np.atleast_2d(np.asarray(K, dtype=float))
        for name, A in (('M', self.M), ('C', self.C), ('K', self.K)):
            if A.shape != (n, n):
                raise ValueError(f'NewmarkLinearSystem: {name} must be {n} x {n}, got {A.shape}')
        self.coef = NewmarkCoefficients(dt, beta, gamma)
        self.n = n
        self.t = float(t0)
        self.u = np.zeros(n) if u0 is None else np.array(u0, dtype=float).reshape(n)
        self.v = np.zeros(n) if v0 is None else np.array(v0, dtype=float).reshape(n)
        f0 = np.zeros(n) if f0 is None else np.asarray(f0, dtype=float).reshape(n)
        self.a = sla.solve(self.M, f0 - self.C @ self.v - self.K @ self.u)
        K_eff = self.coef.effective_stiffness(self.M, self.C, self.K)
        self._cho = self._lu = None
        if np.allclose(K_eff, K_eff.T, rtol=1e-13, atol=0.0):
            try:
                self._cho = sla.cho_factor(K_eff)
            except np.linalg.LinAlgError:
                self._cho = None
        if self._cho is None:
            self._lu = sla.lu_factor(K_eff)
        #: how ``K_eff`` was factorised: 'cholesky' (symmetric positive definite) or 'lu'
        self.factorization = 'lu' if self._cho is None else 'cholesky'
        self._u_new = np.empty(n)

    @property
    def dt(self) -> float:
        return self.coef.dt

    def step(self, f_next):
        """Advance one step with the load ``f_next`` at ``t + dt``; returns ``u`` (the state)."""
        c = self.coef
        rhs = np.asarray(f_next, dtype=float) + c.history_rhs(self.M, self.C,
                                                              self.u, self.v, self.a)
        if self._cho is not None:
            u_new = sla.cho_solve(self._cho, rhs)
        else:
            u_new = sla.lu_solve(self._lu, rhs)
        c.update(u_new, self.u, self.v, self.a, out_v=self.v, out_a=self.a)
        self.u[...] = u_new
        self.t += c.dt
        return self.u

    def energy(self) -> float:
        """``(v.M v + u.K u) / 2``, the mechanical energy of the current state."""
        return 0.5 * (self.v @ self.M @ self.v + self.u @ self.K @ self.u)


class BandedEffectiveSolver:
    """
    LU of the effective matrix (Newmark: ``K + a0 M + a1 C``) in band storage (dgbtrf/trs).

    ``coef`` is a :class:`NewmarkCoefficients` or a :class:`GeneralizedAlphaCoefficients`
    (anything with ``effective_stiffness(M, C, K)``). With ``reuse`` the factorisation is kept
    while the same matrix objects come back (a model whose matrices never change, such as
    the land-fixed guideway, declares ``matrices_constant = True``); otherwise every call
    refactorises.
    """

    def __init__(self, kl, ku, coef, reuse):
        self.kl, self.ku, self.coef, self.reuse = kl, ku, coef, reuse
        self._key = None
        self._lu = self._piv = None

    def solve(self, M, C, K, rhs):
        key = (id(M), id(C), id(K))
        if not self.reuse or key != self._key:
            keff = self.coef.effective_stiffness(M, C, K)
            kl, ku = self.kl, self.ku
            ab = np.zeros((2 * kl + ku + 1, keff.shape[1]))
            ab[kl:] = keff
            lu, piv, info = lapack.dgbtrf(ab, kl, ku)
            if info != 0:
                raise np.linalg.LinAlgError(f'effective matrix singular (dgbtrf info {info})')
            self._lu, self._piv, self._key = lu, piv, key
            self._hold = (M, C, K)           # keep the objects alive so ids stay unique
        x, info = lapack.dgbtrs(self._lu, self.kl, self.ku, rhs, self._piv)
        if info != 0:
            raise np.linalg.LinAlgError(f'dgbtrs info {info}')
        return x


@dataclass(frozen=True)
class MomentumAlphaCoefficients:
    """
    Constants of one step of the momentum-form generalised-alpha scheme (moving frame).

    The moving frame with joints has a Lagrangian whose matrices change with time,
    ``L = 1/2 q'.M q' - V q'.G q + 1/2 V^2 q.H q - 1/2 q.K q`` (``docs/mem.md``, section
    6). Written in its canonical variables, the coordinates ``q`` and the momentum
    ``p = dL/dq' = M q' - V G q`` (a covector: at a change of variables ``q_new = T q``
    it maps as ``p_new = T^-T p``), the equations are first order::

        M q' = p + V G q                                   (Legendre)
        p' + (C + V G) q' + K q = f                        (balance)

    with ``C = C_d - V (G - G^T)``, ``K = K_s - V^2 H + K_d`` (``C_d``, ``K_d`` the
    Rayleigh terms); the time derivatives of the matrices never appear, they are carried
    by ``p``. The step is the generalised-alpha method for first-order systems
    (K. E. Jansen, C. H. Whiting, G. M. Hulbert, "A generalized-alpha method for
    integrating the filtered Navier-Stokes equations with a stabilized finite element
    method", Comput. Methods Appl. Mech. Engrg. 190 (2000) 305-319, their Eqs. 13-17 and
    21-23) applied to ``y = (q, p)``: the rates ``y'`` at ``t_{n+am}``, the state and ALL
    matrices at ``t_{n+af}``, ``y_{n+1} = y_n + dt ((1 - gamma) y'_n + gamma y'_{n+1})``::

        am = (3 - rho_inf) / (2 (1 + rho_inf)),  af = 1 / (1 + rho_inf),
        gamma = 1/2 + am - af

    Second order for every ``rho_inf`` in ``[0, 1]``, unconditionally stable for a fixed
    linear system, spectral radius ``rho_inf`` at ``omega dt -> inf``. ``rho_inf = 1`` is
    the implicit midpoint rule (the midpoint discrete Lagrangian: symplectic,
    time-reversible, and the same effective matrix as average-acceleration Newmark).

    Eliminating ``p_{n+1}`` and the rates leaves one banded system for ``q_{n+1}`` with
    the effective matrix ``S = k^2 M + k C + K``, ``k = am / (af gamma dt)``, and the force
    ``f_{n+1}`` with weight one (:meth:`history` gives the rest of the right-hand side),
    so the coupled stepper keeps its structure (``S^-1`` times the history and the magnet
    columns). The constants: ``b = 1 / (gamma dt)``, ``g1 = (1 - gamma) / gamma``,
    ``e1 = 1 - am - am g1``.
    """

    dt: float
    rho_inf: float = 0.9
    alpha_m: float = field(init=False)
    alpha_f: float = field(init=False)
    gamma: float = field(init=False)
    b: float = field(init=False)
    g1: float = field(init=False)
    e1: float = field(init=False)
    k: float = field(init=False)

    def __post_init__(self) -> None:
        dt, r = float(self.dt), float(self.rho_inf)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'momentum-alpha dt: must be finite and > 0, got {self.dt!r}')
        if not (math.isfinite(r) and 0.0 <= r <= 1.0):
            raise ValueError(f'momentum-alpha rho_inf: must be in [0, 1], got '
                             f'{self.rho_inf!r}')
        am = 0.5 * (3.0 - r) / (1.0 + r)
        af = 1.0 / (1.0 + r)
        gamma = 0.5 + am - af
        b = 1.0 / (gamma * dt)
        g1 = (1.0 - gamma) / gamma
        s = object.__setattr__
        s(self, 'dt', dt)
        s(self, 'rho_inf', r)
        s(self, 'alpha_m', am)
        s(self, 'alpha_f', af)
        s(self, 'gamma', gamma)
        s(self, 'b', b)
        s(self, 'g1', g1)
        s(self, 'e1', 1.0 - am - am * g1)
        s(self, 'k', am * b / af)

    def effective_stiffness(self, M, C, K):
        """``S = k^2 M + k C + K`` (new array), dense or band storage alike."""
        return self.k * self.k * np.asarray(M, dtype=float) + self.k * np.asarray(
            C, dtype=float) + np.asarray(K, dtype=float)

    def history_vectors(self, q, qd, p, pd, f):
        """
        ``(tM, tC, tG, tK, c)``.

        The history right-hand side is ``c - M tM - C tC - G tG - K tK`` (``G`` without the factor
        ``V``, which ``tG`` carries via :meth:`history`).
        """
        am, af, k = self.alpha_m, self.alpha_f, self.k
        Aq = self.e1 * qd - am * self.b * q
        return (k * Aq / af, Aq / af, (Aq - k * (1.0 - af) * q) / af, (1.0 - af) / af * q,
                ((1.0 - af) * f - self.e1 * pd + k * p) / af)

    def history(self, M, C, G, K, V, q, qd, p, pd, f):
        """
        Everything on the right of ``S q_{n+1}`` except ``f_{n+1}``.

        ``M``, ``C``, ``G``, ``K``: dense arrays or callables ``x -> A x`` at ``t_{n+af}``;
        ``V`` (m/s) the speed there; ``q, qd, p, pd, f``: the state at ``t_n`` (coordinates,
        their rates, momentum, its rate, the force vector at ``t_n``).
        """
        tM, tC, tG, tK, c = self.history_vectors(q, qd, p, pd, f)
        return c - _apply(M, tM) - _apply(C, tC) - V * _apply(G, tG) - _apply(K, tK)

    def update(self, q1, q, qd, p, pd, M, G, V):
        """
        ``(qd1, p1, pd1)`` at ``t_{n+1}`` from ``q_{n+1}`` and the state at ``t_n``.

        ``qd1 = b (q1 - q) - g1 qd``; ``p1`` from the Legendre relation at ``t_{n+af}``,
        ``p_{n+af} = M qd_{n+am} - V G q_{n+af}``; ``pd1 = b (p1 - p) - g1 pd``.
        """
        am, af = self.alpha_m, self.alpha_f
        qd1 = laws.momentum_rate(self, q1, q, qd)
        qdm = (1.0 - am) * qd + am * qd1
        qf = (1.0 - af) * q + af * q1
        p1 = (_apply(M, qdm) - V * _apply(G, qf) - (1.0 - af) * p) / af
        return qd1, p1, laws.momentum_rate(self, p1, p, pd)
