"""
The coupled vehicle-guideway stepper: one ``step(inputs) -> outputs`` for every solver.

State and equations
    Vehicle (Eq. 1): ``M_v q'' + C_v q' + K_v q = g_v - B F``; guideway (Eq. 2 discretised by a
    :class:`~maglev_sim_ros.core.guideway.base.GuidewayModel`): ``M_g u'' + C_g u' + K_g u =
    N F``; ``F`` (N, one per magnet, positive attracting) pulls each magnet up and the guideway
    down under it; ``B`` picks the magnet DOFs, ``N`` holds the guideway's interpolation rows
    under the magnets. All displacements are positive downward
    (:mod:`maglev_sim_ros.core.conventions`); the gap is ``h = h0 + B^T q - N^T u - z``.
    The guideway's self-weight is not modelled: its deflections are measured from the
    self-weight equilibrium, where the stator is at the nominal level.
Time integration
    One scheme object per scheme (:mod:`.schemes`, chosen once by
    :func:`~.schemes.make_scheme`): the vehicle's (:attr:`CoupledStepper.vehicle_scheme`)
    is Newmark's constant average acceleration (beta = 1/4, gamma = 1/2, the paper's choice)
    on the coupled system (Eq. 9), in displacement form, or with ``simulation.rho_inf`` set
    the generalised-alpha method (:class:`~.schemes.GeneralizedAlphaScheme`, matrices and
    magnet forces at the end of the step, which makes it first order in dt), which damps
    the highest frequencies numerically; the moving frame with joints needs it when the
    guideway has little stiffness-proportional damping (``docs/integration.md``). The
    guideway (:attr:`CoupledStepper.scheme`) steps by the same object,
    except the moving frame, which by default (``simulation.mem_scheme: momentum_alpha``)
    steps in its canonical variables, the coordinates and the momentum ``p = M u' - V G
    u``, with the generalised-alpha method for first-order systems
    (:class:`~.schemes.MomentumAlphaScheme`, ``simulation.mem_rho_inf``, matrices at
    ``t_{n+af}``, the magnet forces at ``t_{n+1}`` through the rows there): stable without
    damping where Newmark is not (``docs/mem.md`` section 6); its effective matrix ``k^2 M
    + k C + K`` and history replace the Newmark ones below, everything else (the magnets'
    columns and system, the vehicle's step, the operator cache) is the same. Each step the
    guideway's effective matrix ``S = K_g + a0 M_g + a1 C_g`` (banded) is factorised and
    solved for the magnets' interpolation columns (``S^-1 N`` and ``N^T S^-1 N``, one row
    and column per magnet; at constant speed the moving frame's operator of each phase of
    a span is kept and reused), and solved once more for the history right-hand side; the
    vehicle's effective matrix is constant and inverted once. What remains is a system of
    one equation per magnet for the magnet forces,
    solved by Newton's method: exact in one iteration for the paper's linearised force
    (Eq. 5), a few iterations for the nonlinear force ``K0 (i / h)^2`` (Eq. 3). The coupling
    is therefore implicit whatever the force law.
Implementation
    The stepper owns the state (:class:`~.records.StepState`: the state now and a
    spare), checks the inputs, commits a step and counts; the rest is in parts with one
    job each: the schemes in :mod:`.schemes`; the laws (gap, force and control laws, the
    schemes' weights) in :mod:`.laws`; the guideway operator and its cache in
    :mod:`.operators`; the static equilibrium and the start state in :mod:`.equilibrium`
    and :mod:`.start_state`; the outputs and errors in :mod:`.outputs`; everything after
    the guideway operator (the history solve, the vehicle's free response, the Newton
    iteration, the checks and the new state) in a kernel back-end, given a
    :class:`~.records.StepSetup` once, with ``entry``/``advance``:
    :class:`.backend_numpy.NumpyBackend` (the reference) or
    :class:`.backend_numba.CompiledBackend`, one compiled call of
    :func:`~maglev_sim_ros.core.kernels.compiled.advance` (``kernel='numba'``, the default where
    Numba is installed; about four times faster). A back-end writes the new state into the
    spare and returns a :class:`~.records.StepResult`; the stepper commits it.
    ``test_compiled.py`` holds the two back-ends equal.
Currents
    ``step(currents=None)`` uses the built-in control law (text under Eq. 5) with the magnet's
    absolute velocity and acceleration at the end of the step (implicit, as in the paper's
    linear model). ``step(currents=i)`` takes one coil current per magnet (A), held over the
    step, from an external controller. Currents are clipped to ``[i_min, i_max]``; clipped
    entries are counted.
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
import time
from typing import NamedTuple
import warnings

import numpy as np

from .backend_numba import CompiledBackend
from .backend_numpy import NumpyBackend
from .operators import CacheInfo, GuidewayOperator, OperatorBuilder, OperatorCache
from .outputs import (fill_outputs, fill_scalar_outputs, GapClosedError, interface_of,
                      NonFiniteStateError, SimulationError, StepInputError, StepOutputs)
from .records import StepInputs, StepResult, StepSetup, StepState
from .schemes import make_scheme
from .start_state import momentum_start, start_state
from ..guideway.base import GuidewayModel
from ..guideway.irregularity import make_irregularity
from ..guideway.mem.affine_operator import AffineOperator
from ..guideway.mem.affine_operator import applies as affine_applies
from ..kernels import compiled
from ..kernels.records import NewtonSettings, VehicleArrays
from ..params import Scenario
from ..vehicle.magnet import MagnetModel
from ..vehicle.model import VehicleModel

__all__ = ['CoupledStepper', 'GapClosedError', 'GuidewayOperator', 'KERNELS',
           'NonFiniteStateError', 'SimulationError', 'StepInputError', 'StepMotion',
           'StepOutputs']

#: implementations of the step's algebra: 'auto' is 'numba' where numba is installed
KERNELS = ('auto', 'numba', 'numpy')


class StepMotion(NamedTuple):
    """
    Where a step ends, and the given currents clipped on the way.

    Time ``t1`` (s), position ``s1`` (m), speed ``V1`` (m/s), longitudinal acceleration
    ``A`` (m/s^2), the position's compensation term ``s_comp`` (m), and ``n_given``: given
    currents clipped by the input check.
    """

    t1: float
    s1: float
    V1: float
    A: float
    s_comp: float
    n_given: int

    @classmethod
    def following(cls, t, s, V, s_comp, V1, dt, n_given) -> StepMotion:
        """
        Return the step of ``dt`` (s) from ``t`` (s), ``s`` (m), ``V`` (m/s) to ``V1``.

        The speed varies linearly over the step; the position advances by the trapezoidal
        rule with compensated (Kahan) summation (``s_comp``, m, the last step's term):
        exact to round-off over long runs, so a periodic guideway sees the same phases
        span after span.
        """
        ds = 0.5 * dt * (V + V1) - s_comp
        s1 = s + ds
        return cls(t + dt, s1, V1, (V1 - V) / dt, (s1 - s) - ds, n_given)


def choose_kernel(kernel: str) -> str:
    """
    Return the back-end for ``kernel`` (one of :data:`KERNELS`).

    'auto' is 'numba' where Numba is installed, else 'numpy'; ValueError for an unknown
    name or a missing Numba.
    """
    if kernel not in KERNELS:
        choices = ', '.join(KERNELS)
        raise ValueError(f'kernel: must be one of {choices}, got {kernel!r}')
    if kernel == 'numba' and not compiled.AVAILABLE:
        raise ValueError("kernel: 'numba' needs the numba package (pip install numba, "
                         'or apt install python3-numba)')
    if kernel == 'auto':
        return 'numba' if compiled.AVAILABLE else 'numpy'
    return kernel


def checked_speed(speed, limit: float, dt: float) -> float:
    """
    Return ``speed`` (m/s) as a float, or raise :class:`StepInputError`.

    It must be a finite number >= 0 and at most ``limit`` (m/s), what the guideway steps
    reliably at steps of ``dt`` (s).
    """
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise StepInputError(f'speed must be a number in m/s, got {speed!r}') from None
    if not math.isfinite(v) or v < 0.0:
        raise StepInputError(f'speed must be finite and >= 0 m/s, got {speed!r}')
    if v > limit:
        raise StepInputError(f'speed {v:g} m/s exceeds what this guideway model steps '
                             f'reliably at dt = {dt:g} s: {limit:g} m/s')
    return v


class CoupledStepper:
    """
    Steps the coupled vehicle-guideway system (module docstring).

    ``scenario``: the configuration (``scenario.simulation`` gives ``dt`` (s), ``speed``
    (m/s) and the schemes' settings); ``guideway``: a :class:`GuidewayModel` (land-fixed
    or moving-frame); ``s0``: initial position of the car-body centre along the line, m;
    ``kernel``: one of :data:`KERNELS`, the back-end of the step's algebra.

    State: :attr:`state` (:class:`~.records.StepState`; ``u``, ``q``, ... read it),
    ``t`` (s), ``s`` (m), ``V`` (m/s), ``A`` (m/s^2). Counters: ``n_steps``,
    ``n_currents_clipped``, ``n_newton_iterations``, ``n_newton_unconverged`` (steps that
    ended Newton at the iteration limit), ``n_operator_reuses`` (steps whose guideway
    operator came from the per-span cache).
    """

    newton_tol = 1e-10  # relative to F_e0
    newton_max_iter = 25
    #: phases of the guideway operator kept when the guideway configuration repeats
    operator_cache_size = 600
    operator_cache_bytes = 50e6  # B per section (an entry: 110 kB, six sections' 210 kB)

    def __init__(self, scenario: Scenario, guideway: GuidewayModel, s0: float = 0.0,
                 kernel: str = 'auto'):
        #: 'numba' (the step's algebra compiled, :mod:`.compiled`) or 'numpy' (reference)
        self.kernel = choose_kernel(kernel)
        self.scenario = scenario
        sim = scenario.simulation
        self.dt = sim.dt
        #: the vehicle's scheme (:mod:`.schemes`: Newmark or generalised-alpha), and the
        #: guideway's: the same object, or the moving frame's momentum-alpha scheme
        self.vehicle_scheme = make_scheme(sim)
        scheme = make_scheme(sim, guideway)
        self.scheme = scheme if scheme.momentum_form else self.vehicle_scheme
        self._tf = self.scheme.alpha_f * self.dt  # t_{n+af} - t_n (s), momentum scheme
        self.vehicle = VehicleModel(scenario.vehicle)
        self.magnets = MagnetModel(scenario.magnet, scenario.vehicle)
        self.offsets = np.asarray(self.vehicle.magnet_offsets, dtype=float)
        self.mdofs = np.asarray(self.vehicle.magnet_dofs)
        # a run-in (irregularity.run_in) starts at the front magnet's start position
        #: the guideway's profile (:mod:`..guideway.irregularity`); one of kind 'none' is not
        #: evaluated (z = dz/dX = 0); :mod:`..sensing.faults` wraps it in its defects
        self.irregularity = make_irregularity(scenario.irregularity,
                                              float(s0) + max(self.offsets))
        self._zeros = np.zeros(len(self.offsets))  # read only by convention (for Numba)
        #: per magnet 1.0, or 0.0 while its coil is open (no current, no force; set in place
        #: by :mod:`..sensing.faults`)
        self.magnet_alive = np.ones(len(self.offsets))
        self.guideway = guideway
        guideway.compiled_remap = self.kernel == 'numba'  # the moving frame's remap
        if guideway.supports_momentum_form:
            guideway.use_momentum_form(self.scheme.momentum_form, self.scheme.alpha_f
                                       if self.scheme.momentum_form else 0.5)
        self.h0, self.h_contact = scenario.magnet.h0, scenario.magnet.h_contact
        #: the car-body position (m) :meth:`reset` returns to by default
        self.s_start = float(s0)
        self._v_init = float(sim.speed)
        self.guideway_speed_limit = guideway.max_speed(sim.dt)
        if self._v_init > self.guideway_speed_limit:
            raise StepInputError(f'simulation.speed {self._v_init:g} m/s exceeds what the '
                                 f'guideway model steps reliably at dt = {sim.dt:g} s: '
                                 f'{self.guideway_speed_limit:g} m/s')
        #: computes the guideway operator of each step (:mod:`.operators`)
        self.builder = OperatorBuilder(guideway, self.offsets, self.scheme)
        self._cache = OperatorCache(self.operator_cache_size,
                                    self.operator_cache_bytes * self.vehicle.n_sections)
        #: ``(s1, V1)`` (m, m/s) at the end of the step being (or last) taken by the momentum
        #: scheme, where its operator takes the magnets' rows; None for the other schemes
        self.step_end = None
        self.n_operator_reuses = 0
        lay = self.vehicle.layout
        self.out = StepOutputs(lay.n_magnets, lay.n_sections)
        #: the car bodies' DOF rows the per-section outputs read (None: one section)
        self.car_body_dofs = np.array(lay.car_body_dofs) if lay.n_sections > 1 else None
        newton = NewtonSettings(self.newton_max_iter, self.newton_tol * self.magnets.F_e0,
                                scenario.magnet.force_law == 'linear', self.h_contact)
        #: what the kernel back-ends step with (:class:`~.records.StepSetup`)
        self.setup = StepSetup(guideway, self.vehicle_scheme, self.scheme,
                               VehicleArrays.of(self.vehicle, self.vehicle_scheme),
                               self.magnets, newton, self.h0, self.builder, self.out)
        n, nv, nm = guideway.n_dof, self.vehicle.n_dof, len(self.offsets)
        #: the state now, and the spare that receives the next step's
        self.state, self._spare = StepState.zeros(n, nv, nm), StepState.zeros(n, nv, nm)
        self._use_backend(self.kernel)
        self.reset()

    def _use_backend(self, kernel: str) -> None:
        """Take the kernel back-end ``kernel`` and, where it applies, the compiled builder."""
        backend = (CompiledBackend if kernel == 'numba' else NumpyBackend)(self.setup)
        #: the kernel back-end: :class:`.backend_numba.CompiledBackend` or
        #: :class:`.backend_numpy.NumpyBackend`
        self.backend = backend
        if backend.cache_bytes is not None:
            self._cache.max_bytes = max(self._cache.max_bytes, backend.cache_bytes)
        self.affine = (AffineOperator(self.guideway, self.scheme, self.offsets,
                                      backend.call.check)
                       if affine_applies(kernel, self.scheme, self.guideway) else None)

    # ------------------------------------------------------------------ state
    # the state's arrays, read only as attributes (their values may be changed in place)
    u = property(lambda self: self.state.u, doc='Guideway coordinates (m, rad).')
    ud = property(lambda self: self.state.ud, doc='Their rates (m/s, rad/s).')
    udd = property(lambda self: self.state.udd, doc='Their second rates (Newmark family).')
    q = property(lambda self: self.state.q, doc='Vehicle displacements (m, rad; down +).')
    qd = property(lambda self: self.state.qd, doc='Vehicle velocities (m/s, rad/s).')
    qdd = property(lambda self: self.state.qdd, doc='Vehicle accelerations (m/s^2, rad/s^2).')

    @property
    def operator_cache(self):
        """
        Return the kept guideway operators by configuration key, oldest first.

        A read-only view; at most :attr:`operator_cache_size` entries.
        """
        return self._cache.entries

    def operator_cache_info(self) -> CacheInfo:
        """Return how full the operator cache is (:meth:`.operators.OperatorCache.info`)."""
        return self._cache.info()

    @property
    def forces(self) -> np.ndarray:
        """Return the magnet forces of the last committed step (N, attracting +; a copy)."""
        return self.state.F.copy()

    def reset(self, s0: float | None = None, speed: float | None = None) -> StepOutputs:
        """Return to the static equilibrium at position ``s0`` (m) and ``speed`` (m/s)."""
        if s0 is not None:
            self.s_start = float(s0)
        if speed is not None:
            self._v_init = checked_speed(speed, self.guideway_speed_limit, self.dt)
        self.t = 0.0
        self.s = self.s_start
        self._s_comp = 0.0
        self.V = self._v_init
        self.A = 0.0
        self.n_steps = 0
        self.n_currents_clipped = 0
        self.n_newton_iterations = 0
        self.n_newton_unconverged = 0
        self.n_operator_reuses = 0
        self.failed: SimulationError | None = None
        _fill_start_outputs(self, self._static_equilibrium())
        return self.out

    def warm_up(self, max_wall_s: float = 3.0) -> int:
        """
        Fill the per-span operator cache before a run; returns the steps it took.

        Steps from the start until a step after the first (whose phase
        :func:`load_kernels` may have kept) reuses a cached operator, one span at constant
        speed, or ``max_wall_s`` (s) of wall time; then :meth:`reset` s back to the exact
        start, keeping the cache: the run that follows is bit-identical to a cold one, only
        its first span is faster (a real-time loop meets its first deadlines). Does nothing
        (0) after the first step or when the guideway does not repeat.
        """
        if self.n_steps or self.guideway.configuration_key() is None:
            return 0
        t_end = time.perf_counter() + max_wall_s
        taken = 0
        while time.perf_counter() < t_end:
            reuses = self.n_operator_reuses
            self.step()
            taken += 1
            if taken > 1 and self.n_operator_reuses > reuses:
                break
        self.reset()
        return taken

    def _static_equilibrium(self) -> np.ndarray:
        """
        Put the coupled static equilibrium at ``s`` into the state; return its currents (A).

        :func:`.start_state`; the momentum scheme's rows p, p', f too
        (:func:`.momentum_start`).
        """
        gw, st = self.guideway, self.state
        gw.start(self.s, self.V)
        eq = start_state(gw, self.vehicle, self.setup.vehicle.gv, self.magnets, self.offsets,
                         self.irregularity.z(self.s + self.offsets), self.newton_tol,
                         self.newton_max_iter)
        st.assign(q=eq.q, qd=0.0, qdd=0.0, u=eq.u, ud=eq.ud, udd=eq.udd, F=eq.F, m=0.0)
        if self.scheme.momentum_form:
            st.assign(m=momentum_start(gw, self.offsets, eq.F, eq.u, eq.ud, self.V), udd=0.0)
        return eq.current

    # ------------------------------------------------------------------ step
    def step(self, currents=None, speed: float | None = None,
             checked: bool = False) -> StepOutputs:
        """
        Advance one time step ``dt``; return the (reused) :class:`StepOutputs`.

        ``currents``: ``None`` for the built-in control law, else one coil current per
        magnet (A), used as they are if ``checked`` (a coil model's, within the limits);
        ``speed``: at the end of the step (m/s), ``None`` to keep the current one.
        """
        if self.failed is not None:
            raise SimulationError(f'stepper stopped at t = {self.failed.t:.6f} s '
                                  f'({self.failed}); call reset()', self.failed.t)
        n_clipped = 0
        if currents is not None:
            if checked:
                currents = np.ascontiguousarray(currents, dtype=float)
            else:
                try:
                    currents, n_clipped = self.magnets.validate_currents(currents)
                except ValueError as exc:
                    raise StepInputError(str(exc)) from None
        V1 = self.V if speed is None else checked_speed(speed, self.guideway_speed_limit, self.dt)
        motion = StepMotion.following(self.t, self.s, self.V, self._s_comp, V1, self.dt,
                                      n_clipped)
        try:
            self._move_guideway(motion)
            op = self._operator(motion.A == 0.0)
            inputs = self._inputs(motion, currents)
            try:
                result = self.backend.advance(op, self.state, self._spare, inputs, motion.t1)
            except compiled.CompileError as exc:  # raised before the kernel runs at all
                self._fall_back_to_numpy(exc)
                result = self.backend.advance(self._operator(motion.A == 0.0), self.state,
                                              self._spare, inputs, motion.t1)
        except SimulationError as exc:
            self.failed = exc
            raise
        self._commit(motion, result)
        return self.out

    def _inputs(self, m: StepMotion, currents) -> StepInputs:
        """Return the step's inputs: the irregularity at the step's end, speeds, currents."""
        if self.irregularity.kind == 'none':
            z = dz = self._zeros
        else:
            X1 = m.s1 + self.offsets  # the magnets' land positions
            z, dz = self.irregularity.z(X1), self.irregularity.dz_dX(X1)
        use = currents is not None
        return StepInputs(z, dz, m.V1, self.guideway.V if self.scheme.momentum_form else m.V1,
                          currents if use else self._zeros, use, self.magnet_alive)

    def _move_guideway(self, m: StepMotion) -> None:
        """Move the guideway's mesh to the step and map the state into its coordinates."""
        gw, st = self.guideway, self.state
        if self.scheme.momentum_form:
            # matrices at t_{n+af}, the state at t_n mapped into their layout
            tf, A = self._tf, m.A
            gw.set_motion(self.s + tf * (self.V + 0.5 * A * tf), self.V + A * tf, A)
            p, pd, f = st.m
            gw.remap_momentum_state(st.u, st.ud, p, pd, f, self.s, self.V)
            self.step_end = (m.s1, m.V1)
        else:
            gw.set_motion(m.s1, m.V1, m.A)
            # in place: the previous state in this step's coordinates
            gw.remap_state(st.u, st.ud, st.udd)

    def _operator(self, steady: bool):
        """
        Return the back-end's entry for the guideway's operator now.

        Cached (:mod:`.operators`; not while the speed changes, ``steady`` False) or built
        (:mod:`.affine_operator` where it applies, else LAPACK's path).
        """
        key = self._cache.key_of(self.guideway, self.dt) if steady else None
        entry = self._cache.get(key)
        if entry is not None:
            self.n_operator_reuses += 1
            return entry
        entry = None if self.affine is None else self.affine.entry(self.step_end,
                                                                   key is not None)
        if entry is None:
            op = self.builder.build(self.step_end, self.t + self.dt)
            entry = self.backend.entry(op, kept=key is not None)
        if key is not None:
            self._cache.keep(key, entry)
        return entry

    def _commit(self, m: StepMotion, result: StepResult) -> None:
        """Take a back-end's successful step: the new state, the motion, counts, outputs."""
        self.t, self.s, self.V, self.A = m.t1, m.s1, m.V1, m.A
        self._s_comp = m.s_comp
        self.state, self._spare = self._spare, self.state
        n_clip = m.n_given + result.clipped
        self.n_steps += 1
        self.n_currents_clipped += n_clip
        self.n_newton_iterations += result.iterations
        self.n_newton_unconverged += 0 if result.converged else 1
        fill_scalar_outputs(self.out, (m.t1, m.s1, m.V1, m.A), self.state, result.midspan,
                            n_clip, result.iterations, self.car_body_dofs)

    def _fall_back_to_numpy(self, exc) -> None:
        """Warn once and go on with NumPy: Numba fails to compile the kernel (``exc``)."""
        warnings.warn(f'compiled step unavailable ({type(exc).__name__}: '
                      f'{str(exc).splitlines()[0] if str(exc) else ""}); using the NumPy path',
                      RuntimeWarning, stacklevel=4)
        self.kernel = 'numpy'
        self._use_backend('numpy')
        self.guideway.compiled_remap = False
        self._cache.clear()  # its entries are the compiled back-end's

    def deflection_field(self) -> tuple[np.ndarray, np.ndarray]:
        """Land positions (m) and guideway deflections (m, down +) of the mesh now."""
        return self.guideway.deflection_field(self.state.u)


def _fill_start_outputs(st: CoupledStepper, current) -> None:
    """Write the outputs of ``st``'s start state, with the equilibrium's ``current`` (A)."""
    gw, state, X = st.guideway, st.state, st.s + st.offsets
    z = st.irregularity.z(X)
    fill_outputs(st.out, state, st.mdofs, gw.rate_rows(st.offsets), current,
                 interface_of(state, st.mdofs, gw.rows(st.offsets), st.h0, z), st.V,
                 st.irregularity.dz_dX(X))
    fill_scalar_outputs(st.out, (st.t, st.s, st.V, st.A), state,
                        float(gw.midspan_displacement(state.u)), 0, 0, st.car_body_dofs)


def load_kernels(st: CoupledStepper) -> float:
    """
    Load the compiled kernels of ``st`` now instead of in the first step of its run.

    Returns the wall time it took (s). Numba loads a compiled function from its on-disk
    cache at its first call in a process, over a second for the first one on this
    project's 2-core machine: a realtime run's first deadlines, or a tenth of a short
    fast run's wall time. One step loads the step kernel and, where it applies, the
    builder of uncached operators (the first step's operator is always built); then
    ``st.reset`` returns to the exact start, keeping that operator (the run that
    follows is bit-identical to one without it). Does nothing (0.0) after the first
    step or without the compiled kernel.
    """
    if st.n_steps or st.kernel != 'numba':
        return 0.0
    t0 = time.perf_counter()
    st.step()
    st.reset()
    return time.perf_counter() - t0
