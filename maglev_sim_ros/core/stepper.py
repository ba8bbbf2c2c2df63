"""The coupled vehicle-guideway stepper: one ``step(inputs) -> outputs`` for every solver.

State and equations
    Vehicle (Eq. 1): ``M_v q'' + C_v q' + K_v q = g_v - B F``; guideway (Eq. 2 discretised by a
    :class:`~maglev_sim_ros.core.guideway_base.GuidewayModel`): ``M_g u'' + C_g u' + K_g u =
    N F``; ``F`` (N, 8 magnets, positive attracting) pulls each magnet up and the guideway
    down under it; ``B`` picks the magnet DOFs, ``N`` holds the guideway's interpolation rows
    under the magnets. All displacements are positive downward
    (:mod:`maglev_sim_ros.core.conventions`); the gap is ``h = h0 + B^T q - N^T u - z``.
    The guideway's self-weight is not modelled: its deflections are measured from the
    self-weight equilibrium, where the stator is at the nominal level.
Time integration
    Newmark's constant average acceleration (beta = 1/4, gamma = 1/2, the paper's choice) on
    the coupled system (Eq. 9), in displacement form. The moving-frame guideway instead
    steps by default (``simulation.mem_scheme: momentum_alpha``) in its canonical variables,
    the coordinates and the momentum ``p = M u' - V G u``, with the generalised-alpha method
    for first-order systems (:class:`~maglev_sim_ros.core.newmark.MomentumAlphaCoefficients`,
    ``simulation.mem_rho_inf``, matrices at ``t_{n+af}``, the magnet forces at ``t_{n+1}``
    through the rows there): stable without damping where Newmark is not (``docs/mem.md``
    section 6); its effective matrix ``k^2 M + k C + K`` and history replace the Newmark
    ones below, everything else (the eight columns, the 8 x 8 system, the vehicle's
    Newmark step, the operator cache) is the same. With ``simulation.rho_inf`` set, the
    generalised-alpha method (:class:`~maglev_sim_ros.core.newmark.GeneralizedAlphaCoefficients`,
    matrices and magnet forces at the end of the step, which makes it first order in dt)
    damps the highest frequencies numerically; the moving frame with joints needs it when
    the guideway has little stiffness-proportional damping (README, "Time integration and
    stability"). Each step the
    guideway's effective matrix ``S = K_g + a0 M_g + a1 C_g`` (banded) is factorised and
    solved for the eight interpolation columns (``S^-1 N`` and the 8 x 8 ``N^T S^-1 N``; at
    constant speed the moving frame's operator of each phase of a span is kept and reused),
    and solved once more for the history right-hand side; the vehicle's effective matrix is
    constant and inverted once. What remains is an 8 x 8 system for the magnet forces,
    solved by Newton's method: exact in one iteration for the paper's linearised force
    (Eq. 5), a few iterations for the nonlinear force ``K0 (i / h)^2`` (Eq. 3). The coupling
    is therefore implicit whatever the force law.
Implementation
    Everything after the guideway operator (the history solve, the vehicle's free response,
    the Newton iteration, the checks and updates, the per-magnet outputs) exists twice: the
    NumPy code below, which is the reference, and one compiled call,
    :func:`~maglev_sim_ros.core.compiled.advance` (``kernel='numba'``, the default where
    Numba is installed; about four times faster). ``test_compiled.py`` holds them equal.
Currents
    ``step(currents=None)`` uses the built-in control law (text under Eq. 5) with the magnet's
    absolute velocity and acceleration at the end of the step (implicit, as in the paper's
    linear model). ``step(currents=i)`` takes eight coil currents (A), held over the step, from
    an external controller. Currents are clipped to ``[i_min, i_max]``; clipped entries are
    counted.
Speed
    ``step(speed=V)`` sets the speed (m/s) at the end of the step; the speed varies linearly
    over the step, so the longitudinal acceleration is ``(V - V_prev) / dt`` and the position
    advances by the trapezoidal rule.
Failure
    A gap at or below ``h_contact`` raises :class:`GapClosedError`; a non-finite state raises
    :class:`NonFiniteStateError` (so does a singular Newton or guideway matrix). The failing
    step is not committed and further steps raise until :meth:`CoupledStepper.reset` (the
    guideway may already have moved on to the failed step's position, so only a reset is
    safe). Bad inputs raise :class:`StepInputError` and leave the
    state untouched. A start position without a physical static equilibrium raises
    :class:`~.equilibrium.StaticEquilibriumError` from the constructor or :meth:`reset`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import linalg
from scipy.linalg import lapack
from scipy.linalg.blas import daxpy as _axpy
from scipy.linalg.blas import dgbmv as _gbmv
from scipy.linalg.lapack import dgesv as _gesv

from . import compiled
from .equilibrium import static_equilibrium
from .guideway_base import GuidewayModel
from .irregularity import make_irregularity
from .magnet import MagnetModel
from .newmark import (GeneralizedAlphaCoefficients, MomentumAlphaCoefficients,
                      NewmarkCoefficients)
from .params import Scenario
from .vehicle import VehicleModel

N_MAGNETS = 8
#: implementations of the step's algebra: 'auto' is 'numba' where numba is installed
KERNELS = ('auto', 'numba', 'numpy')


class GuidewayOperator(NamedTuple):
    """What one step needs of the guideway at one configuration (see ``_guideway_operator``).

    ``M, C, K``: band storage (``K`` may be ``None`` in a cache entry without alpha_f);
    ``lu, piv``: LU of the effective matrix ``S``; ``Xn = S^-1 N`` (n x 8, m/N) and
    ``Fg = N^T S^-1 N`` (8 x 8, m/N); ``idx, vals``: the rows under the magnets;
    ``rate_rows``: :meth:`GuidewayModel.rate_rows` under the magnets; ``mid_rows``:
    :meth:`GuidewayModel.midspan_rows` (or None).

    A cache entry of the compiled kernel keeps only what :func:`compiled.advance` reads
    (``kernel_args``: the guideway's :class:`~.guideway_base.BandParts`, its own factors
    of ``S``, ``Fg`` and the rows); its ``M, C, K, lu, piv, Xn`` are ``None``.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray | None
    lu: np.ndarray
    piv: np.ndarray
    Xn: np.ndarray
    Fg: np.ndarray
    idx: np.ndarray
    vals: np.ndarray
    rate_rows: tuple
    mid_rows: tuple | None
    #: the operator's arguments of :func:`compiled.advance` (kernel 'numba'), in its order
    kernel_args: tuple = ()
    #: ``G`` (band storage) of the moving frame's momentum scheme, else None
    G: np.ndarray | None = None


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
    """What one step produces. Arrays are reused by the next step: copy what you keep.

    Per magnet (1 front ... 8 rear): ``gap`` (m), ``gap_rate`` (m/s), ``magnet_velocity`` and
    ``magnet_acceleration`` (absolute vertical, m/s and m/s^2, down +), ``current`` (A),
    ``force`` (N, attracting +), ``guideway_deflection`` (m, down +, under the magnet),
    ``irregularity`` (m). Car body: ``car_body_bounce`` (m), ``car_body_pitch`` (rad,
    nose-down +), ``car_body_acceleration`` (m/s^2, down +), ``car_body_pitch_acceleration``
    (rad/s^2). ``midspan_displacement`` (m, down +) of the span under the car-body centre.
    ``t`` (s), ``position`` (m, car-body centre along the line), ``speed`` (m/s),
    ``longitudinal_acceleration`` (m/s^2). ``currents_clipped``: entries clipped this step.
    ``per_magnet``: the eight per-magnet arrays as the rows of one array (in the order of
    :attr:`PER_MAGNET`), so that a check of them all is one reduction.
    """

    PER_MAGNET = ('gap', 'gap_rate', 'magnet_velocity', 'magnet_acceleration', 'current',
                  'force', 'guideway_deflection', 'irregularity')
    __slots__ = ('t', 'position', 'speed', 'longitudinal_acceleration', 'car_body_bounce',
                 'car_body_pitch', 'car_body_acceleration', 'car_body_pitch_acceleration',
                 'midspan_displacement', 'currents_clipped', 'newton_iterations',
                 'per_magnet') + PER_MAGNET

    def __init__(self):
        self.per_magnet = np.zeros((len(self.PER_MAGNET), N_MAGNETS))
        for name, row in zip(self.PER_MAGNET, self.per_magnet):
            setattr(self, name, row)
        for name in ('t', 'position', 'speed', 'longitudinal_acceleration', 'car_body_bounce',
                     'car_body_pitch', 'car_body_acceleration', 'car_body_pitch_acceleration',
                     'midspan_displacement'):
            setattr(self, name, 0.0)
        self.currents_clipped = 0
        self.newton_iterations = 0

    def as_dict(self) -> dict:
        """A copy as plain Python values (lists for the per-magnet arrays)."""
        out = {}
        for name in self.__slots__:
            if name == 'per_magnet':
                continue
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


class CoupledStepper:
    """Steps the coupled vehicle-guideway system with Newmark's rule (module docstring).

    Parameters
    ----------
    scenario:
        The configuration; ``scenario.simulation`` gives ``dt`` (s), ``speed`` (m/s), Newmark
        ``beta``/``gamma``.
    guideway:
        A :class:`GuidewayModel` (land-fixed or moving-frame).
    s0:
        Initial position of the car-body centre along the line, m.

    Counters: ``n_steps``, ``n_currents_clipped``, ``n_newton_iterations``,
    ``n_newton_unconverged`` (steps that ended Newton at the iteration limit),
    ``n_operator_reuses`` (steps whose guideway operator came from the per-span cache).
    """

    newton_tol = 1e-10  # relative to F_e0
    newton_max_iter = 25
    #: phases of the guideway operator kept when the guideway configuration repeats
    operator_cache_size = 600

    def __init__(self, scenario: Scenario, guideway: GuidewayModel, s0: float = 0.0,
                 kernel: str = 'auto'):
        if kernel not in KERNELS:
            raise ValueError(f"kernel: must be one of {', '.join(KERNELS)}, got {kernel!r}")
        if kernel == 'numba' and not compiled.AVAILABLE:
            raise ValueError("kernel: 'numba' needs the numba package (pip install numba, "
                             "or apt install python3-numba)")
        #: 'numba' (the step's algebra compiled, :mod:`.compiled`) or 'numpy' (reference)
        self.kernel = 'numba' if kernel == 'auto' and compiled.AVAILABLE else \
            ('numpy' if kernel == 'auto' else kernel)
        self.scenario = scenario
        sim = scenario.simulation
        self.dt = sim.dt
        if sim.rho_inf is None:
            self.nm = NewmarkCoefficients(sim.dt, sim.beta, sim.gamma)
            self.alpha_m = self.alpha_f = 0.0
        else:
            ga = GeneralizedAlphaCoefficients(sim.dt, sim.rho_inf)
            self.nm, self.alpha_m, self.alpha_f = ga.newmark, ga.alpha_m, ga.alpha_f
        # weights of the new state in the balance: M a_{n+1-am} + C v_{n+1-af} + K u_{n+1-af}
        self._cm, self._cf = 1.0 - self.alpha_m, 1.0 - self.alpha_f
        self.vehicle = VehicleModel(scenario.vehicle)
        self.magnets = MagnetModel(scenario.magnet, scenario.vehicle)
        # a run-in (irregularity.run_in) starts at the front magnet's start position
        self.irregularity = make_irregularity(
            scenario.irregularity, float(s0) + max(self.vehicle.magnet_offsets))
        # a smooth guideway: z = dz/dX = 0 without evaluating the profile every step
        self._smooth = self.irregularity.kind == 'none'
        self._zeros8 = np.zeros(N_MAGNETS)  # read only by convention (Numba types a
        # read-only array apart, which would compile the kernel a second time)
        self.guideway = guideway
        if hasattr(guideway, 'compiled_remap'):  # the moving frame's remap, compiled too
            guideway.compiled_remap = self.kernel == 'numba'
        # the moving frame's momentum-form scheme (docs/mem.md section 6): its own
        # coefficients for the guideway, the vehicle keeps Newmark (or generalised-alpha)
        self.momentum = (sim.mem_scheme == 'momentum_alpha'
                         and hasattr(guideway, 'use_momentum_form'))
        self.ma = MomentumAlphaCoefficients(sim.dt, sim.mem_rho_inf) if self.momentum else None
        if hasattr(guideway, 'use_momentum_form'):
            guideway.use_momentum_form(self.momentum,
                                       self.ma.alpha_f if self.momentum else 0.5)
        self.offsets = np.asarray(self.vehicle.magnet_offsets, dtype=float)
        self.mdofs = np.asarray(self.vehicle.magnet_dofs)
        self.h0 = scenario.magnet.h0
        self.h_contact = scenario.magnet.h_contact
        self._s_init = float(s0)
        self._v_init = float(sim.speed)
        self.guideway_speed_limit = guideway.max_speed(sim.dt)
        if self._v_init > self.guideway_speed_limit:
            raise StepInputError(f'simulation.speed {self._v_init:g} m/s exceeds what the '
                                 f'guideway model steps reliably at dt = {sim.dt:g} s: '
                                 f'{self.guideway_speed_limit:g} m/s')

        Mv, Cv, Kv = self.vehicle.M, self.vehicle.C, self.vehicle.K
        self._Mv, self._Cv = Mv, Cv
        self._Kv = Kv
        self._Sv_inv = np.linalg.inv(self._effective(Mv, Cv, Kv))
        self._SvB = np.ascontiguousarray(self._Sv_inv[:, self.mdofs])
        self._Fv = self._SvB[self.mdofs, :].copy()
        self._gv = np.asarray(self.vehicle.gravity_force, dtype=float)
        self._affine_force = scenario.magnet.force_law == 'linear'
        self._eye = np.eye(N_MAGNETS)
        self._newton_abs_tol = self.newton_tol * self.magnets.F_e0

        n, kl, ku = guideway.n_dof, guideway.kl, guideway.ku
        self._N = np.zeros((n, N_MAGNETS), order='F')
        self._cols = np.arange(N_MAGNETS)[:, None]
        self._ab = np.zeros((2 * kl + ku + 1, n), order='F')
        self._const_lu = None
        self._const_factors = None  # the compiled kernel's factors of constant matrices
        self._no_pivots = np.zeros(0, dtype=np.int32)
        self._op_cache: dict = {}
        self._momentum_templates = None  # (the parts' M template, V, combined): _kernel_args
        self._gw_tmp, self._gw_hist = np.zeros(n), np.zeros(n)
        self.n_operator_reuses = 0
        self.out = StepOutputs()
        if self.kernel == 'numba':
            self._init_compiled()
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, s0: float | None = None, speed: float | None = None) -> StepOutputs:
        """Return to the static equilibrium at position ``s0`` (m) and ``speed`` (m/s)."""
        if s0 is not None:
            self._s_init = float(s0)
        if speed is not None:
            self._v_init = self._check_speed(speed)
        self.t = 0.0
        self.s = self._s_init
        self._s_comp = 0.0
        self.V = self._v_init
        self.A = 0.0
        self.n_steps = 0
        self.n_currents_clipped = 0
        self.n_newton_iterations = 0
        self.n_newton_unconverged = 0
        self.n_operator_reuses = 0
        self.failed: SimulationError | None = None
        self._static_equilibrium()
        self._spare = (np.zeros_like(self.u), np.zeros_like(self.u), np.zeros_like(self.u))
        if self.momentum:
            self._momentum_start()
        self._rows = self._rate_rows = self._mid_rows = None
        self._fill_outputs(self._F, self._current, 0)
        return self.out

    def warm_up(self, max_wall_s: float = 3.0) -> int:
        """Fill the per-span operator cache before a run; returns the steps it took.

        Steps from the start until the first cached operator is reused (one span at
        constant speed) or ``max_wall_s`` (s) of wall time, then :meth:`reset` s back to the
        exact start, keeping the cache: the run that follows is bit-identical to a cold one,
        only its first span is faster (a real-time loop meets its first deadlines). Does
        nothing (0) after the first step or when the guideway does not repeat.
        """
        if self.n_steps or self.guideway.configuration_key() is None:
            return 0
        import time
        t_end = time.perf_counter() + max_wall_s
        reuses = self.n_operator_reuses
        taken = 0
        while self.n_operator_reuses == reuses and time.perf_counter() < t_end:
            self.step()
            taken += 1
        self.reset()
        return taken

    def _static_equilibrium(self) -> None:
        """Coupled static equilibrium under gravity with the built-in control law.

        Solved by :func:`.equilibrium.static_equilibrium` (unclipped linear start, Newton,
        a check that the root is physical; :class:`.equilibrium.StaticEquilibriumError`
        otherwise) with the guideway's static flexibility ``G = N^T K_g^-1 N`` at the start
        position. The vehicle is then at rest and the guideway material at rest in its
        deflected shape (in the moving frame that shape still streams through the mesh:
        rates from :meth:`GuidewayModel.rest_rates`).
        """
        gw = self.guideway
        gw.start(self.s, self.V)
        n = gw.n_dof
        Ks = gw.static_banded_stiffness()
        idx, vals = gw.shape_rows(self.offsets)
        Nmat = np.zeros((n, N_MAGNETS))
        for k in range(N_MAGNETS):
            np.add.at(Nmat[:, k], idx[k], vals[k])
        KinvN = linalg.solve_banded((gw.kl, gw.ku), Ks, Nmat)
        G = Nmat.T @ KinvN
        z = self.irregularity.z(self.s + self.offsets)
        nv = self.vehicle.n_dof
        eq = static_equilibrium(self.vehicle.K, self._gv, self.mdofs, self.magnets, G, z,
                                self.newton_tol, self.newton_max_iter)
        q, F = eq.q, eq.F
        self.q = q
        self.qd = np.zeros(nv)
        self.qdd = np.zeros(nv)
        self.u = KinvN @ F
        # material at rest in the deflected shape: u' = R u with R the solver's convective
        # rate operator (zero in fixed coordinates, V d/dx in the moving frame), so u'' = R R u
        # (exact for a rate operator that does not change; near a joint of the moving frame
        # it does, so the start there is approximate to the first order of the joint's speed)
        self.ud = gw.rest_rates(self.u)
        self.udd = gw.rest_rates(self.ud)
        self._F = F.copy()
        # the equilibrium currents, for reset's outputs (a step's are in self.out.current)
        self._current = eq.current

    def _momentum_start(self) -> None:
        """The momentum scheme's state at the start: ``p = M u' - V G u`` (zero for the
        material at rest, :meth:`GuidewayModel.rest_rates`), the force vector ``f = N F``
        and the momentum's rate from the balance, ``p' = f - (C + V G) u' - K u``."""
        gw = self.guideway
        kl, ku, n = gw.kl, gw.ku, gw.n_dof
        M, C, K = gw.banded_matrices()
        G = gw.gyro_matrix()
        idx, vals = gw.shape_rows(self.offsets)
        f = np.zeros(n)
        np.add.at(f, idx, self._F[:, None] * vals)
        mv = lambda B, x: _gbmv(n, n, kl, ku, 1.0, B, x)  # noqa: E731
        # rows p, p', f of one array (one argument of the compiled step), and a spare
        self._m, self._m1 = np.zeros((3, n)), np.zeros((3, n))
        self._m_rows, self._m1_rows = tuple(self._m), tuple(self._m1)
        self._tf = self.ma.alpha_f * self.dt  # t_{n+af} - t_n, s
        self._m[0] = mv(M, self.ud) - self.V * mv(G, self.u)
        self._m[1] = f - mv(C, self.ud) - self.V * mv(G, self.ud) - mv(K, self.u)
        self._m[2] = f
        self.udd = np.zeros(n)  # not part of the momentum scheme's state

    # ------------------------------------------------------------------ inputs
    def _check_speed(self, speed) -> float:
        try:
            v = float(speed)
        except (TypeError, ValueError):
            raise StepInputError(f'speed must be a number in m/s, got {speed!r}') from None
        if not math.isfinite(v) or v < 0.0:
            raise StepInputError(f'speed must be finite and >= 0 m/s, got {speed!r}')
        limit = self.guideway.max_speed(self.dt)
        if v > limit:
            raise StepInputError(f'speed {v:g} m/s exceeds what this guideway model steps '
                                 f'reliably at dt = {self.dt:g} s: {limit:g} m/s')
        return v

    # ------------------------------------------------------------------ step
    def step(self, currents=None, speed: float | None = None) -> StepOutputs:
        """Advance one time step ``dt``.

        ``currents``: ``None`` for the built-in control law, else eight coil currents (A).
        ``speed``: speed at the end of the step (m/s), ``None`` to keep the current one.
        Returns the (reused) :class:`StepOutputs`.
        """
        if self.failed is not None:
            raise SimulationError(f'stepper stopped at t = {self.failed.t:.6f} s '
                                  f'({self.failed}); call reset()', self.failed.t)
        if currents is not None:
            try:
                currents, n_clipped = self.magnets.validate_currents(currents)
            except ValueError as exc:
                raise StepInputError(str(exc)) from None
        else:
            n_clipped = 0
        V1 = self.V if speed is None else self._check_speed(speed)
        nm = self.nm
        dt = self.dt
        t1 = self.t + dt
        A = (V1 - self.V) / dt
        # position by compensated (Kahan) summation: exact to round-off over long runs, so
        # a periodic guideway sees the same phases span after span
        ds = 0.5 * dt * (self.V + V1) - self._s_comp
        s1 = self.s + ds
        s_comp = (s1 - self.s) - ds

        gw = self.guideway
        u, ud, udd = self.u, self.ud, self.udd
        if self.momentum:
            # matrices at t_{n+af}, the state at t_n mapped into their layout
            tf = self._tf
            gw.set_motion(self.s + tf * (self.V + 0.5 * A * tf), self.V + A * tf, A)
            p, pd, f = self._m_rows
            gw.remap_momentum_state(u, ud, p, pd, f, self.s, self.V)
            self._end = (s1, V1)
        else:
            gw.set_motion(s1, V1, A)
            gw.remap_state(u, ud, udd)  # in place: the previous state in this step's coordinates
        op = self._guideway_operator(A == 0.0)
        X1 = None if self._smooth else s1 + self.offsets  # the magnets' land positions
        z = self._zeros8 if self._smooth else self.irregularity.z(X1)
        if self.kernel == 'numba':
            try:
                self._advance_compiled(op, z, X1, t1, s1, V1, A, s_comp, currents, n_clipped)
                return self.out
            except compiled.CompileError as exc:  # raised before the kernel runs at all
                self._fall_back_to_numpy(exc)
                if op.M is None:  # a cached entry of the compiled kernel: build it again
                    op = self._guideway_operator(A == 0.0)
        M, C, K, lu, piv, Xn, Fg, idx, vals = op[:9]
        self._rows = (idx, vals)
        self._rate_rows, self._mid_rows = op.rate_rows, op.mid_rows
        kl, ku = gw.kl, gw.ku
        if self.momentum:
            x0 = self._momentum_history(M, C, op.G, K, gw.V)
        else:
            x0 = self._guideway_history(M, C, K, u, ud, udd)
        x0, info = lapack.dgbtrs(lu, kl, ku, x0, piv, overwrite_b=True)
        w0 = np.einsum('kp,kp->k', vals, x0[idx])

        q, qd, qdd = self.q, self.qd, self.qdd
        rv = self._gv + self._history(self._Mv, self._Cv, self._Kv, q, qd, qdd, np.dot)
        qfree = self._Sv_inv @ rv
        y0 = qfree[self.mdofs]
        ym, ymd, ymdd = q[self.mdofs], qd[self.mdofs], qdd[self.mdofs]
        vel_hist = nm.a1 * ym + nm.a4 * ymd + nm.a5 * ymdd
        acc_hist = nm.a0 * ym + nm.a2 * ymd + nm.a3 * ymdd

        F = self._F.copy()
        eye = self._eye
        for it in range(1, self.newton_max_iter + 1):
            y = y0 - self._Fv @ F
            w = w0 + Fg @ F
            h = self.h0 + y - w - z
            yd = nm.a1 * y - vel_hist
            ydd = nm.a0 * y - acc_hist
            Fh, dF_dh, dF_dv, dF_da, i_mag, clipped = self.magnets.force_and_derivatives(
                h, yd, ydd, currents)
            dF_dy = dF_dh + nm.a1 * dF_dv + nm.a0 * dF_da
            # F = phi(F): d(phi)/dF = -dF_dy Fv - dF_dh Fg
            J = eye + dF_dy[:, None] * self._Fv + dF_dh[:, None] * Fg
            lu8, piv8, delta, info = _gesv(J, Fh - F)
            if info != 0:
                self.failed = NonFiniteStateError(t1, 'magnet force Newton matrix (singular)')
                raise self.failed
            F += delta
            if not math.isfinite(F.sum()):
                break
            if np.abs(delta).max() <= self._newton_abs_tol:
                break
            if self._affine_force:
                # linear law: the force is affine in the state, so one Newton step is exact,
                # with given currents always, with the control law unless a current clips
                if currents is not None:
                    break
                if not clipped.any():
                    y = y0 - self._Fv @ F
                    h = self.h0 + y - (w0 + Fg @ F) - z
                    i_new, clip_new = self.magnets.control_current(
                        h - self.h0, nm.a1 * y - vel_hist, nm.a0 * y - acc_hist)
                    if not clip_new.any():
                        i_mag = i_new
                        break
        else:
            # a current that keeps switching between clipped and free: keep the last
            # iterate (its residual is bounded by the last correction) and count it
            self.n_newton_unconverged += 1
        y = y0 - self._Fv @ F
        w = w0 + Fg @ F
        h = self.h0 + y - w - z
        if not (math.isfinite(F.sum()) and math.isfinite(h.sum())):
            self.failed = NonFiniteStateError(t1, 'magnet forces or gaps')
            raise self.failed
        if np.any(h <= self.h_contact):
            k = int(np.argmin(h))
            self.failed = GapClosedError(t1, k + 1, float(h[k]), h)
            raise self.failed

        q1 = qfree - self._SvB @ F
        qdd1 = nm.a0 * (q1 - q) - nm.a2 * qd - nm.a3 * qdd
        qd1 = qd + nm.a6 * qdd + nm.a7 * qdd1
        # guideway: the spare state buffers, no new arrays
        u1, ud1, udd1 = self._spare
        np.dot(Xn, F, out=u1)
        u1 += x0
        if self.momentum:
            self._momentum_update(M, op.G, gw.V, u1, ud1, F, idx, vals)
        else:
            np.subtract(u1, u, out=udd1)
            udd1 *= nm.a0
            _axpy(ud, udd1, a=-nm.a2)
            _axpy(udd, udd1, a=-nm.a3)
            ud1[:] = ud
            _axpy(udd, ud1, a=nm.a6)
            _axpy(udd1, ud1, a=nm.a7)
        if not math.isfinite(q1.sum() + u1.sum() + ud1.sum()):
            self.failed = NonFiniteStateError(t1, 'vehicle or guideway state')
            raise self.failed

        self.t, self.s, self.V, self.A = t1, s1, V1, A
        self._s_comp = s_comp
        self.q, self.qd, self.qdd = q1, qd1, qdd1
        self._spare = (self.u, self.ud, self.udd)
        self.u, self.ud, self.udd = u1, ud1, udd1
        if self.momentum:
            self._commit_momentum()
        self._F = F
        self.n_steps += 1
        self.n_currents_clipped += n_clipped + int(np.count_nonzero(clipped))
        self.n_newton_iterations += it
        self._fill_outputs(F, i_mag, n_clipped + int(np.count_nonzero(clipped)), it,
                           (h, w, z))
        return self.out

    def _init_compiled(self) -> None:
        """Constant inputs and scratch of :func:`compiled.advance`."""
        nm, mp = self.nm, self.scenario.magnet
        coef = np.zeros(compiled.N_COEF)
        coef[:8] = (nm.a0, nm.a1, nm.a2, nm.a3, nm.a4, nm.a5, nm.a6, nm.a7)
        coef[8:12] = (self._cm, self._cf, self.alpha_m, self.alpha_f)
        if self.momentum:
            ma = self.ma
            coef[12:] = (1.0, ma.b, ma.g1, ma.e1, ma.k, ma.alpha_m, ma.alpha_f)
        mg = self.magnets
        mag = np.zeros(compiled.N_MAG)
        mag[:] = (mp.h0, mg.F_e0, mg.C_i, mg.C_h, mp.i0, mp.k_h, mp.k_v, mp.k_a, mp.i_min,
                  mp.i_max, mg.K0, mg.h_floor, mp.force_law == 'nonlinear', mp.h_contact,
                  self._affine_force, self._newton_abs_tol)
        n, nv = self.guideway.n_dof, self.vehicle.n_dof
        self._c_coef, self._c_mag = coef, mag
        self._c_t, self._c_x0 = np.zeros(4 * n), np.zeros(n)
        # the momentum scheme's state, or arrays the kernel does not read (Newmark)
        self._c_unused = (np.zeros((3, n)), np.zeros((3, n)))
        self._c_work = np.zeros(compiled.work_size(N_MAGNETS))
        self._c_ints = np.zeros(5, dtype=np.int64)
        self._c_F = np.zeros(N_MAGNETS)
        self._c_no_currents = np.zeros(N_MAGNETS)
        self._c_mdofs = np.ascontiguousarray(self.mdofs, dtype=np.int64)
        self._spare_v = (np.zeros(nv), np.zeros(nv), np.zeros(nv))
        o = self.out
        self._c_mid = np.zeros(1)
        self._c_fixed = (coef, mag, self.newton_max_iter, self._c_t, self._c_x0, self._Mv,
                         self._Cv, self._Kv, self._gv, self._Sv_inv, self._SvB, self._Fv,
                         self._c_mdofs, self._c_work, self._c_ints, o.gap,
                         o.guideway_deflection, o.gap_rate, o.magnet_velocity,
                         o.magnet_acceleration, o.current, o.force, self._c_mid)
        self._c_no_mid = (np.zeros(0, dtype=np.int64), np.zeros(0))

    def _fall_back_to_numpy(self, exc) -> None:
        """An installed Numba that cannot compile the kernel (a version this code does not
        suit): warn once and continue on the NumPy path, which needs nothing the compiled
        one changed (the cached bands are C-ordered, which BLAS takes too)."""
        import warnings
        warnings.warn(f'compiled step unavailable ({type(exc).__name__}: '
                      f'{str(exc).splitlines()[0] if str(exc) else ""}); using the NumPy path',
                      RuntimeWarning, stacklevel=3)
        self.kernel = 'numpy'
        if hasattr(self.guideway, 'compiled_remap'):
            self.guideway.compiled_remap = False
        self._op_cache.clear()  # its entries hold the band parts, not the bands

    def _kernel_args(self, op, parts, factors):
        """``op`` with its arguments of :func:`compiled.advance` attached, the matrices
        given by the guideway's :class:`~.guideway_base.BandParts` ``parts`` and the
        effective matrix by ``factors`` (:meth:`_compiled_factors`)."""
        gw = self.guideway
        mid = self._c_no_mid if op.mid_rows is None else (
            np.ascontiguousarray(op.mid_rows[0], dtype=np.int64),
            np.ascontiguousarray(op.mid_rows[1], dtype=float))
        templates, values = parts.templates, parts.values
        if len(templates) == 3:  # no G (read only by the momentum scheme): stand-ins
            templates = (*templates, templates[2])
            values = np.vstack([values, np.zeros((1, values.shape[1]))])
        elif self.momentum:
            # the kernel's history reads A1 = k M + C + V G and A2 = K - k V G (one band
            # pass instead of two); the templates at one speed are shared by every phase,
            # so they are combined once per speed
            k, V = self.ma.k, gw.V
            memo = self._momentum_templates
            if memo is None or memo[0] is not templates[0] or memo[1] != V:
                tM, tC, tK, tG = templates
                combined = (tM, np.array(k * tM + tC + V * tG, order='C'),
                            np.array(tK - k * V * tG, order='C'), tG)
                memo = self._momentum_templates = (tM, V, combined)
            templates = memo[2]
            values = np.array([values[0], k * values[0] + values[1] + V * values[3],
                               values[2] - k * V * values[3], values[3]], order='C')
        return op._replace(kernel_args=(
            *templates, parts.runs, parts.rows, parts.cols, values, gw.kl, gw.ku,
            *factors, op.Fg, op.idx, op.vals, *op.rate_rows, *mid))

    #: how closely the unpivoted factors' ``S^-1 N`` must match LAPACK's (relative)
    factor_check_tol = 1e-10

    def _compiled_factors(self, M, C, K, lu, piv, N, Xn):
        """``(lu, piv)`` the kernel solves with: the effective matrix factored without
        pivoting (:func:`compiled.band_lu_factor`, ``kl + ku + 1`` rows, empty ``piv``),
        if its multipliers stay below :data:`compiled.MAX_MULTIPLIER` and its response to
        the magnet forces ``S^-1 N`` matches LAPACK's ``Xn`` to :attr:`factor_check_tol`;
        else LAPACK's partially pivoted ``lu, piv``. Matrices that never change are
        factored once."""
        if self._const_lu is not None and self._const_factors is not None:
            return self._const_factors
        gw = self.guideway
        S = np.array(self._effective_guideway(M, C, K), order='F')
        growth = compiled.band_lu_factor(S, gw.kl, gw.ku)
        ok = 0.0 <= growth <= compiled.MAX_MULTIPLIER
        if ok:
            X = np.array(N, order='F')
            for k in range(X.shape[1]):
                compiled.band_lu_solve(S, gw.kl, gw.ku, self._no_pivots, X[:, k])
            ok = np.abs(X - Xn).max() <= self.factor_check_tol * np.abs(Xn).max()
        if ok:
            out = (S, self._no_pivots)
        else:
            out = (np.asfortranarray(lu), np.ascontiguousarray(piv, dtype=np.int32))
        if self._const_lu is not None:
            self._const_factors = out
        return out

    def _advance_compiled(self, op, z, X1, t1, s1, V1, A, s_comp, currents, n_given) -> None:
        """The rest of :meth:`step` in one compiled call (:func:`compiled.advance`)."""
        o = self.out
        u1, ud1, udd1 = self._spare
        q1, qd1, qdd1 = self._spare_v
        F = self._c_F
        F[:] = self._F
        ints = self._c_ints
        use_currents = currents is not None
        mom = (self._m, self._m1) if self.momentum else self._c_unused
        compiled.advance(
            *self._c_fixed, *op.kernel_args,
            self.u, self.ud, self.udd, u1, ud1, udd1, self.q, self.qd, self.qdd, q1, qd1, qdd1,
            *mom, z, z if self._smooth else self.irregularity.dz_dX(X1), V1,
            self.guideway.V if self.momentum else V1,
            currents if use_currents else self._c_no_currents, use_currents, F)
        status = int(ints[0])
        if status != compiled.OK:
            if status == compiled.SINGULAR_NEWTON:
                self.failed = NonFiniteStateError(t1, 'magnet force Newton matrix (singular)')
            elif status == compiled.NONFINITE_FORCES:
                self.failed = NonFiniteStateError(t1, 'magnet forces or gaps')
            elif status == compiled.GAP_CLOSED:
                h = compiled.gaps_of(self._c_work, N_MAGNETS).copy()
                k = int(ints[4])
                self.failed = GapClosedError(t1, k + 1, float(h[k]), h)
            else:
                self.failed = NonFiniteStateError(t1, 'vehicle or guideway state')
            raise self.failed
        self.t, self.s, self.V, self.A = t1, s1, V1, A
        self._s_comp = s_comp
        self._spare_v = (self.q, self.qd, self.qdd)
        self.q, self.qd, self.qdd = q1, qd1, qdd1
        self._spare = (self.u, self.ud, self.udd)
        self.u, self.ud, self.udd = u1, ud1, udd1
        if self.momentum:
            self._commit_momentum()
        self._c_F, self._F = self._F, F
        n_clip = n_given + int(ints[2])
        self.n_steps += 1
        self.n_currents_clipped += n_clip
        self.n_newton_iterations += int(ints[1])
        self.n_newton_unconverged += int(ints[3])
        o.irregularity[:] = z
        self._fill_scalar_outputs(n_clip, int(ints[1]), float(
            self.guideway.midspan_displacement(self.u) if op.mid_rows is None
            else self._c_mid[0]))

    def _momentum_history(self, M, C, G, K, V):
        """The momentum scheme's history right-hand side (:meth:`MomentumAlphaCoefficients.
        history`) with BLAS band products, into the preallocated buffer."""
        ma = self.ma
        kl, ku = self.guideway.kl, self.guideway.ku
        tM, tC, tG, tK, c = ma.history_vectors(self.u, self.ud, *self._m)
        r = self._gw_hist
        n = len(r)
        r[:] = c
        _gbmv(n, n, kl, ku, -1.0, M, tM, beta=1.0, y=r, overwrite_y=1)
        _gbmv(n, n, kl, ku, -1.0, C, tC, beta=1.0, y=r, overwrite_y=1)
        _gbmv(n, n, kl, ku, -V, G, tG, beta=1.0, y=r, overwrite_y=1)
        _gbmv(n, n, kl, ku, -1.0, K, tK, beta=1.0, y=r, overwrite_y=1)
        return r

    def _momentum_update(self, M, G, V, u1, ud1, F, idx, vals) -> None:
        """``ud1``, and the momentum, its rate and the force vector at ``t_{n+1}`` into the
        spare buffers (:meth:`MomentumAlphaCoefficients.update`; ``f = N F``)."""
        ma = self.ma
        gw = self.guideway
        kl, ku, n = gw.kl, gw.ku, gw.n_dof
        am, af = ma.alpha_m, ma.alpha_f
        u, ud, (p, pd, _) = self.u, self.ud, self._m
        p1, pd1, f1 = self._m1
        np.subtract(u1, u, out=ud1)
        ud1 *= ma.b
        _axpy(ud, ud1, a=-ma.g1)
        qdm = (1.0 - am) * ud + am * ud1
        qf = (1.0 - af) * u + af * u1
        np.multiply(p, -(1.0 - af), out=p1)
        _gbmv(n, n, kl, ku, 1.0, M, qdm, beta=1.0, y=p1, overwrite_y=1)
        _gbmv(n, n, kl, ku, -V, G, qf, beta=1.0, y=p1, overwrite_y=1)
        p1 *= 1.0 / af
        np.subtract(p1, p, out=pd1)
        pd1 *= ma.b
        _axpy(pd, pd1, a=-ma.g1)
        f1[:] = 0.0
        np.add.at(f1, idx, F[:, None] * vals)

    def _commit_momentum(self) -> None:
        """Swap the momentum scheme's new state in (after a successful step)."""
        self._m, self._m1 = self._m1, self._m
        self._m_rows, self._m1_rows = self._m1_rows, self._m_rows

    def _effective_guideway(self, M, C, K):
        """The guideway's effective matrix: :meth:`_effective`, or the momentum scheme's
        ``k^2 M + k C + K``."""
        if self.momentum:
            return self.ma.effective_stiffness(M, C, K)
        return self._effective(M, C, K)

    def _effective(self, M, C, K):
        """Effective matrix of the step, dense or band storage alike."""
        nm = self.nm
        return self._cf * K + self._cm * nm.a0 * M + self._cf * nm.a1 * C

    def _history(self, M, C, K, u, v, a, matvec):
        """The previous state's part of the step's right-hand side."""
        nm, am, af = self.nm, self.alpha_m, self.alpha_f
        r = matvec(M, self._cm * (nm.a0 * u + nm.a2 * v + nm.a3 * a) - am * a)
        r += matvec(C, self._cf * (nm.a1 * u + nm.a4 * v + nm.a5 * a) - af * v)
        if af:
            r -= af * matvec(K, u)
        return r

    def _guideway_history(self, M, C, K, u, v, a):
        """:meth:`_history` for the guideway, into preallocated buffers (band storage).

        BLAS dgbmv reads LAPACK's band layout and accumulates in place (``y = alpha A x +
        beta y``), so the history costs two or three band products and no temporaries.
        """
        nm, am, af, cm, cf = self.nm, self.alpha_m, self.alpha_f, self._cm, self._cf
        kl, ku = self.guideway.kl, self.guideway.ku
        t, r = self._gw_tmp, self._gw_hist
        n = len(u)
        np.multiply(u, cm * nm.a0, out=t)
        _axpy(v, t, a=cm * nm.a2)
        _axpy(a, t, a=cm * nm.a3 - am)
        _gbmv(n, n, kl, ku, 1.0, M, t, beta=0.0, y=r, overwrite_y=1)
        np.multiply(u, cf * nm.a1, out=t)
        _axpy(v, t, a=cf * nm.a4 - af)
        _axpy(a, t, a=cf * nm.a5)
        _gbmv(n, n, kl, ku, 1.0, C, t, beta=1.0, y=r, overwrite_y=1)
        if af:
            _gbmv(n, n, kl, ku, -af, K, u, beta=1.0, y=r, overwrite_y=1)
        return r

    def _guideway_operator(self, steady: bool = True):
        """The guideway's part of the step: matrices, LU of ``S``, ``S^-1 N`` and ``N^T S^-1 N``.

        Recomputed every step unless the guideway names its configuration
        (:meth:`GuidewayModel.configuration_key`): at constant speed the moving frame's
        bearings and joints repeat every span, so when the span is a whole number of steps
        the operator of each phase is computed once and reused (up to
        :attr:`operator_cache_size` phases, oldest dropped first). Matrices that never change
        (land-fixed model) are factorised once. While the speed changes (``steady`` False)
        no configuration repeats, so nothing is looked up or kept: keeping them would only
        cost copies and push the phases of a constant speed out of the cache.
        """
        gw = self.guideway
        key = gw.configuration_key() if steady else None
        if key is not None:
            entry = self._op_cache.get(key)
            if entry is not None:
                self.n_operator_reuses += 1
                return entry
        M, C, K = gw.banded_matrices()
        if self.momentum:  # the rows at the step's end, in the layout of t_{n+af}
            s1, V1 = self._end
            idx, vals = gw.rows_at_position(self.offsets, s1)
            rate_rows = gw.rate_rows_at_position(self.offsets, s1, V1)
            mid_rows = gw.midspan_rows_at_position(s1)
        else:
            idx, vals = gw.rows(self.offsets)
            rate_rows, mid_rows = gw.rate_rows(self.offsets), gw.midspan_rows()
        kl, ku = gw.kl, gw.ku
        if self._const_lu is not None:
            lu, piv = self._const_lu
        else:
            S = self._ab
            S[kl:] = self._effective_guideway(M, C, K)
            lu, piv, info = lapack.dgbtrf(S, kl, ku)
            if info != 0:
                self.failed = NonFiniteStateError(self.t + self.dt,
                                                  f'guideway effective matrix (dgbtrf {info})')
                raise self.failed
            if getattr(gw, 'matrices_constant', False):
                self._const_lu = (lu, piv)
        N = self._N
        N[:] = 0.0
        N[idx, self._cols] = vals  # indices within a row are distinct
        Xn, info = lapack.dgbtrs(lu, kl, ku, N, piv)
        Fg = np.einsum('kp,kpj->kj', vals, Xn[idx, :])
        entry = GuidewayOperator(M, C, K, lu, piv, Xn, Fg, idx, vals, rate_rows, mid_rows,
                                 G=gw.gyro_matrix() if self.momentum else None)
        parts = factors = None
        if self.kernel == 'numba':
            # one memory layout for every call, so the kernel is compiled once: factors in
            # Fortran order, the rest C-ordered (the band parts already are)
            c = np.ascontiguousarray
            entry = entry._replace(idx=c(idx), vals=c(vals),
                                   rate_rows=tuple(c(a) for a in entry.rate_rows))
            parts = gw.band_parts()
            # the unpivoted factors (faster to solve with, smaller to keep) are worth their
            # own factorisation only for an operator that is kept or never changes
            factors = (self._compiled_factors(M, C, K, lu, piv, N, Xn)
                       if key is not None or self._const_lu is not None else
                       (np.asfortranarray(lu), np.ascontiguousarray(piv, dtype=np.int32)))
            entry = self._kernel_args(entry, parts, factors)
        if key is not None:
            if len(self._op_cache) >= self.operator_cache_size:
                del self._op_cache[next(iter(self._op_cache))]  # oldest first
            mid = entry.mid_rows
            kept = entry._replace(
                idx=idx.copy(), vals=vals.copy(),
                rate_rows=tuple(a.copy() for a in entry.rate_rows),
                mid_rows=None if mid is None else (mid[0].copy(), mid[1].copy()))
            if self.kernel == 'numba':  # the kernel reads the band parts and its factors
                kept = self._kernel_args(kept._replace(M=None, C=None, K=None, lu=None,
                                                       piv=None, Xn=None, G=None), parts,
                                         factors)
            else:  # BLAS dgbmv takes Fortran order as is (it copies a C-ordered band)
                kept = kept._replace(
                    M=np.array(M, order='F'), C=np.array(C, order='F'),
                    K=np.array(K, order='F') if self.alpha_f or self.momentum else None,
                    G=np.array(entry.G, order='F') if self.momentum else None)
            self._op_cache[key] = kept
        return entry

    # ------------------------------------------------------------------ outputs
    def _fill_outputs(self, F, current, n_clipped, iterations=0, interface=None) -> None:
        o = self.out
        gw = self.guideway
        md = self.mdofs
        X = self.s + self.offsets
        rows, rate_rows = self._rows, self._rate_rows
        if rows is None:
            rows, rate_rows = gw.rows(self.offsets), gw.rate_rows(self.offsets)
        if interface is None:
            o.guideway_deflection[:] = np.einsum('kp,kp->k', rows[1], self.u[rows[0]])
            o.irregularity[:] = self.irregularity.z(X)
            o.gap[:] = self.h0 + self.q[md] - o.guideway_deflection - o.irregularity
        else:  # the step's own gap, deflection and irregularity under the magnets
            o.gap[:], o.guideway_deflection[:], o.irregularity[:] = interface
        wdot = gw.deflection_rate_at(self.u, self.ud, self.offsets, rate_rows)
        o.gap_rate[:] = self.qd[md] - wdot - self.V * self.irregularity.dz_dX(X)
        o.magnet_velocity[:] = self.qd[md]
        o.magnet_acceleration[:] = self.qdd[md]
        o.current[:] = current
        o.force[:] = F
        self._fill_scalar_outputs(n_clipped, iterations)

    def _fill_scalar_outputs(self, n_clipped, iterations, midspan=None) -> None:
        """The scalar outputs; ``midspan`` (m) if the caller has it already."""
        o = self.out
        o.t, o.position, o.speed, o.longitudinal_acceleration = self.t, self.s, self.V, self.A
        o.car_body_bounce, o.car_body_pitch = float(self.q[0]), float(self.q[1])
        o.car_body_acceleration = float(self.qdd[0])
        o.car_body_pitch_acceleration = float(self.qdd[1])
        if midspan is None:
            mid = self._mid_rows
            midspan = float(self.guideway.midspan_displacement(self.u) if mid is None
                            else mid[1] @ self.u[mid[0]])
        o.midspan_displacement = midspan
        o.currents_clipped = n_clipped
        o.newton_iterations = iterations

    def deflection_field(self) -> tuple[np.ndarray, np.ndarray]:
        """Land positions (m) and guideway deflections (m, down +) of the mesh now."""
        return self.guideway.deflection_field(self.u)
