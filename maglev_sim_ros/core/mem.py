"""Moving element method (MEM): the guideway in a frame that travels with the vehicle.

Coordinates and unknowns
    ``x = X - s(t)`` (m), ``s`` the car-body position, ``V = ds/dt``, ``A = dV/dt``. The
    mesh, the vehicle and its magnets (at ``x = a_k``) are fixed in ``x``; the girder
    material, its bearings (land positions ``X_j = j L``) and its joints stream through the
    mesh at ``-V``. Deflection ``w(x, t) = u(X, t)`` (m, positive DOWNWARD, see
    :mod:`maglev_sim_ros.core.conventions`). With ``D = d/dt - V d/dx`` (the material rate)
    the physical (land-frame) velocity is ``u_T = D w`` and ``u_TT = w_tt - 2 V w_xt +
    V^2 w_xx - A w_x`` (the paper's Eq. 8 plus the ``-A w_x`` term of a changing speed).

Domain and mesh
    ``x`` in ``[x_0, x_N]``, ``x_0 = a_rear - domain_behind``, ``N = N_s m + 1`` equal
    Hermitian cubic elements of ``h = L / m`` (``m = round(L / element_length)``) and
    ``N_s = ceil((a_front + domain_ahead - x_0) / L)``: the domain ahead is rounded UP to
    a whole number of spans plus one element, so that exactly ``N_s`` joints are
    represented at every instant and every joint sits at the same place relative to the
    mesh (``L`` is a multiple of ``h``). Both ends clamped (``w = theta = 0``, DOFs removed).

Galerkin / Lagrangian equations (derivation in ``docs/mem.md``)
    ``w = Phi(x, t) . Q``; mesh part ``N(x) q`` plus one enrichment DOF per joint (below).
    Kinetic energy with the material velocity ``u_T = Phi Q' - V B Q``, ``B = [N', beta]``::

        T = 1/2 Q'.M Q' - V Q'.G Q + 1/2 V^2 Q.H Q
        M = int rho_A Phi^T Phi,  G = int rho_A Phi^T B,  H = int rho_A B^T B

    Euler-Lagrange with the time-dependent matrices (``M' = -V dM/dx_j`` etc.)::

        M Q'' + [M' - V (G - G^T)] Q' + [K - V^2 H - A G - V G'] Q = f

    For the mesh part alone ``G + G^T = 0`` (clamped ends), so this is the Galerkin form of
    Eq. 8: the gyroscopic term is ``-2 V int rho_A N^T N'`` (times ``q'``) and the
    centripetal term ``-rho_A V^2 int N'^T N'`` (times ``q``, a NEGATIVE stiffness: it
    comes from ``+rho_A V^2 w_xx`` integrated by parts).

Damping (Rayleigh, in the material)
    Rayleigh's dissipation function ``R = 1/2 alpha_0 int rho_A u_T^2 + 1/2 alpha_1 [int EI
    (D w_xx)^2 + k_c (r')^2 + sum c_b u_T(X_j)^2 / alpha_1]`` -- the land-fixed model's
    ``C = alpha_0 M + alpha_1 K`` (K with bearings and joint springs, as in
    :mod:`maglev_sim_ros.core.fem`) written for material points. ``D w_xx = w_xxt -
    V w_xxx`` is evaluated element by element (broken integral, the curvature jumps of C1
    elements at nodes are not differentiated), which gives the weak form of
    ``alpha_1 EI (u_xxxxt - V u_xxxxx)`` as ``alpha_1 (K q' - V int EI N''^T N''' q)``
    without a fifth derivative. Bearing dashpots ``c_b = alpha_1 k_b_total`` act on the
    material velocity at the bearing.

Bearings
    One bearing ``k_b`` per girder end, so ``2 k_b`` at every support (two girder ends meet
    there), exactly as :class:`~maglev_sim_ros.core.fem.LandFixedGuideway` counts them at
    its interior joints. Assembled through the shape functions at ``x_j = j L - s``.

Joints (finite ``k_c``, including 0; ``k_c = None`` is a continuous beam, no enrichment)
    Patch-local shifted enrichment: one DOF ``r`` per joint, the slope jump. With ``n`` the
    node nearest the joint, ``y = x - x_n`` and the joint at ``y = xi h`` (``-1/2 <= xi <
    1/2``) the shape function on the two-element patch ``[-h, h]`` is

        psi(y) = (y - xi h) H(y - xi h) - P(y)

    with ``P`` the single cubic on ``[-h, h]`` that matches the ramp's value and slope at
    ``y = -h`` (0, 0) and ``y = h`` (``h (1 - xi)``, 1); ``psi = psi' = 0`` at the patch
    ends, zero outside. The kink is always at least ``h/2`` from the patch ends, which keeps
    the mass matrix well conditioned. Joint spring energy ``k_c r^2 / 2``; bending energy
    from the regular part ``psi'' = -P''``. ``B_r = beta = H3 - P'`` (``H3`` the patch
    cubic's right-value function) is the enrichment's material rate: ``D psi = -V beta``.
    When the nearest node changes, :meth:`remap_state` applies the exact change of
    variables ``q += r d``, ``q' += r' d + r d'``, ``q'' += r'' d + 2 r' d' + r d''`` (``d``
    the nodal data of the difference of the two patches' cubics, affine in the joint
    position) and moves ``r`` in the DOF list (it sits right after ``theta_n``, which keeps
    ``kl = ku = 4``). A joint is represented while its nearest node is a free node; when it
    leaves at the rear its ``r`` is dropped (within ``h/2`` of the clamped end) and the
    joint entering at the front starts with ``r = 0``.

Momentum form (the coupled stepper's default, ``docs/mem.md`` section 6)
    :meth:`MovingFrameGuideway.use_momentum_form` switches the matrices to those of
    ``M q' = p + V G q``, ``p' + (C + V G) q' + K q = f``: ``C`` and ``K`` without
    ``M'``, ``-V G'`` and ``-A G`` (the momentum carries them), ``G`` from
    :meth:`~MovingFrameGuideway.gyro_matrix`. :meth:`~MovingFrameGuideway.
    remap_momentum_state` maps the coordinates and their rate exactly and the momentum,
    its rate and the force covariantly (``T^-T``); :meth:`~MovingFrameGuideway.
    rows_at_position` gives the rows of a state at another position in the same layout.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from . import beam, compiled
from .damping import rayleigh_from_params
from .guideway_base import BandParts, GuidewayModel
from .newmark import banded_matvec

_GX, _GW = beam.gauss_legendre_01(4)


def element_curvature_rate_matrix(EI, l):
    """``de = integral EI N''^T N''' dX`` (4x4, not symmetric; ``int N'' = [0, -1, 0, 1]``)."""
    return EI * np.outer([0.0, -1.0, 0.0, 1.0], beam.hermite_shape_d3(0.5, l))


# ---------------------------------------------------------------------- joint patch
def patch_functions(y, xi, h):
    """Enrichment functions on the patch ``[-h, h]`` around the joint's nearest node.

    ``y`` (m, array) relative to that node, joint at ``xi h``. Returns a dict of arrays:
    ``psi`` (m/rad), ``psi_j = d psi / d x_joint``, ``P2 = P''`` (so the regular curvature
    of psi is ``-P2``), ``beta`` (``D psi = -V beta``), ``beta_j = d beta / d x_joint``,
    ``beta2 = beta''``, and ``P`` itself.
    """
    y = np.asarray(y, dtype=float)
    t = (y + h) / (2.0 * h)
    H3 = 3 * t**2 - 2 * t**3
    H3d = (6 * t - 6 * t**2) / (2 * h)
    H3dd = (6 - 12 * t) / (4 * h * h)
    H3ddd = -12.0 / (8 * h**3)
    H4 = 2 * h * (t**3 - t**2)
    H4d = 3 * t**2 - 2 * t
    H4dd = (6 * t - 2) / (2 * h)
    H4ddd = 6.0 / (4 * h * h)
    vR = h * (1.0 - xi)
    P = vR * H3 + H4
    P1 = vR * H3d + H4d
    P2 = vR * H3dd + H4dd
    P3 = vR * H3ddd + H4ddd
    rel = y - xi * h
    ramp = np.where(rel > 0.0, rel, 0.0)
    step = (rel > 0.0).astype(float)
    return {'psi': ramp - P, 'psi_j': H3 - step, 'P': P, 'P2': P2,
            'beta': H3 - P1, 'beta_j': H3d, 'beta2': H3dd - P3 + 0.0 * y}


def patch_nodal_data(xi, h):
    """Nodal data (value, slope) of the patch cubic ``P`` at its centre node, and d/dx_joint."""
    return (np.array([h * (0.25 - 0.5 * xi), 0.5 - 0.75 * xi]),
            np.array([-0.5, -0.75 / h]))


def _mesh_rows(y, h):
    """Mesh shape functions of the patch's 6 node DOFs at ``y`` (array): (N, N1, N2, N3).

    Patch DOF order: 0 w_{n-1}, 1 th_{n-1}, 2 w_n, 3 th_n, (4 r), 5 w_{n+1}, 6 th_{n+1}.
    Returned arrays have shape (7, len(y)) with row 4 zero.
    """
    y = np.atleast_1d(np.asarray(y, dtype=float))
    left = y < 0.0
    xe = np.where(left, (y + h) / h, y / h)
    out = []
    for f in (beam.hermite_shape, beam.hermite_shape_d1, beam.hermite_shape_d2,
              beam.hermite_shape_d3):
        v = f(xe, h)                         # (n, 4)
        a = np.zeros((7, len(y)))
        a[0] = np.where(left, v[:, 0], 0.0)
        a[1] = np.where(left, v[:, 1], 0.0)
        a[2] = np.where(left, v[:, 2], v[:, 0])
        a[3] = np.where(left, v[:, 3], v[:, 1])
        a[5] = np.where(left, 0.0, v[:, 2])
        a[6] = np.where(left, 0.0, v[:, 3])
        out.append(a)
    return out


def patch_integrals(xi, h, rho_A, EI):
    """7x7 patch integrals of the enriched element (mesh-mesh part included).

    Returns a dict with ``M, G, H, Mj, Gj, K, D`` (see the module docstring;
    ``Mj = dM/dx_joint``, ``Gj = dG/dx_joint``; ``K`` without ``k_c``).
    """
    xj = xi * h
    cuts = sorted([-h, min(0.0, xj), max(0.0, xj), h])
    ys, ws = [], []
    for a, b in zip(cuts[:-1], cuts[1:]):
        ys.append(a + (b - a) * _GX)
        ws.append((b - a) * _GW)
    y = np.concatenate(ys)
    w = np.concatenate(ws)
    # nudge points off the kink/node (quadrature points never sit exactly on them anyway)
    N, N1, N2, N3 = _mesh_rows(y, h)
    f = patch_functions(y, xi, h)
    Phi = N.copy()
    Phi[4] = f['psi']
    B = N1.copy()
    B[4] = f['beta']
    Phij = np.zeros_like(Phi)
    Phij[4] = f['psi_j']
    Bj = np.zeros_like(B)
    Bj[4] = f['beta_j']
    Phi2 = N2.copy()
    Phi2[4] = -f['P2']
    B2 = N3.copy()
    B2[4] = f['beta2']
    Pw = Phi * w
    Phijw = Phij * w
    out = {
        'M': rho_A * Pw @ Phi.T,
        'G': rho_A * Pw @ B.T,
        'H': rho_A * (B * w) @ B.T,
        'Mj': rho_A * (Phijw @ Phi.T + Pw @ Phij.T),
        'Gj': rho_A * (Phijw @ B.T + Pw @ Bj.T),
        'K': EI * (Phi2 * w) @ Phi2.T,
        'D': EI * (Phi2 * w) @ B2.T,
    }
    return out


def point_rows_patch(y, xi, h):
    """Patch rows (7,) of value ``Phi`` and material-rate ``B`` at one point ``y``."""
    N, N1, _, _ = _mesh_rows(np.array([y]), h)
    f = patch_functions(np.array([y]), xi, h)
    phi = N[:, 0].copy()
    phi[4] = f['psi'][0]
    b = N1[:, 0].copy()
    b[4] = f['beta'][0]
    return phi, b


# ---------------------------------------------------------------------- layouts
def _layout(n_free, joint_nodes):
    """DOF numbering of free nodes 1..n_free, ``[w, theta]`` per node and ``r`` after
    ``theta`` of each joint node. Arrays indexed by node 0..n_free+1 (clamped: -1)."""
    n_nodes = n_free + 2
    is_joint = np.zeros(n_nodes, dtype=bool)
    is_joint[np.asarray(joint_nodes, dtype=int)] = True
    per = np.where(is_joint, 3, 2)
    per[0] = per[-1] = 0
    start = np.concatenate([[0], np.cumsum(per)[:-1]])
    w_idx = np.where(per > 0, start, -1)
    th_idx = np.where(per > 0, start + 1, -1)
    r_idx = start[np.asarray(joint_nodes, dtype=int)] + 2
    return w_idx, th_idx, r_idx, int(per.sum())


def _assemble_band(n_dof, kb, elem_dofs, blocks):
    """Assemble element blocks (list of 4x4) into band arrays (ignoring DOF -1)."""
    out = []
    e_rows = np.repeat(elem_dofs, 4, axis=1)
    e_cols = np.tile(elem_dofs, (1, 4))
    ok = (e_rows >= 0) & (e_cols >= 0)
    rows, cols = e_rows[ok], e_cols[ok]
    for blk in blocks:
        vals = np.broadcast_to(blk.ravel(), e_rows.shape)[ok]
        ab = np.zeros((2 * kb + 1, n_dof))
        np.add.at(ab, (kb + rows - cols, cols), vals)
        out.append(ab)
    return out


def _zero_rows(xi, h):
    """No mesh part: used to evaluate the enrichment column alone."""
    return np.zeros(np.shape(xi) + (4,))


def default_domain_length(k_c):
    """Moving-frame domain (m) behind the rear and ahead of the front magnet, by k_c (N m/rad).

    From the convergence study against the land-fixed model (``docs/mem.md``): a constant
    force crossing at 300 km/h is within 0.2 % of the land-fixed peak with 50 m for
    k_c <= 1e7 (nearly hinged spans barely feel the ends), 0.07 % with 100 m for k_c <= 1e9,
    and 1.7 % (k_c = 1e11) or 0.8 % (continuous, ``None``) with 150 m.
    """
    if k_c is None:
        return 150.0
    if k_c <= 1.0e7:
        return 50.0
    if k_c <= 1.0e9:
        return 100.0
    return 150.0


class MovingFrameGuideway(GuidewayModel):
    """Guideway in the vehicle's moving frame (see the module docstring).

    ``compiled_remap`` (default False): :meth:`remap_state` applies its plan with
    :func:`compiled.remap_state` (the same arithmetic, bit for bit, a tenth of the time);
    the stepper sets it when it runs the compiled kernel.

    Parameters
    ----------
    params : GuidewayParams
        ``L`` (m), ``rho_A`` (kg/m), ``EI`` (N m^2), ``k_b`` (N/m), ``k_c`` (N m/rad or
        None), damping data, ``element_length``, ``domain_behind``, ``domain_ahead`` (m).
    vehicle : VehicleParams, optional
        Gives the magnet offsets (rear and front magnet bound the loaded zone).
    magnet_offsets : optional offsets (m) used when ``vehicle`` is None (default ``(0,)``).
    element_length, domain_behind, domain_ahead : optional overrides of ``params``.
    rayleigh : optional ``(alpha_0 [1/s], alpha_1 [s])``; ``(0, 0)`` undamped.
    """

    compiled_remap = False
    #: the matrices of the momentum-form scheme (:meth:`use_momentum_form`)
    momentum_form = False
    _momentum_af = 0.5

    def __init__(self, params, vehicle=None, magnet_offsets=None, element_length=None,
                 domain_behind=None, domain_ahead=None, rayleigh=None):
        self._set_girder(params)
        self.k_b_support = 2.0 * self.k_b      # two girder ends per support
        if rayleigh is None:
            self.alpha_0, self.alpha_1, self.damping_note = rayleigh_from_params(params)
        else:
            self.alpha_0, self.alpha_1 = float(rayleigh[0]), float(rayleigh[1])
            self.damping_note = f'Rayleigh given: {self.alpha_0:g} 1/s, {self.alpha_1:g} s'
        self.c_b_support = self.alpha_1 * self.k_b_support
        if vehicle is not None:
            offs = np.asarray(vehicle.magnet_offsets, dtype=float)
        elif magnet_offsets is not None:
            offs = np.atleast_1d(np.asarray(magnet_offsets, dtype=float))
        else:
            offs = np.zeros(1)
        self.a_rear, self.a_front = float(offs.min()), float(offs.max())
        target = float(params.element_length if element_length is None else element_length)
        auto = default_domain_length(self.k_c)
        behind = domain_behind if domain_behind is not None else params.domain_behind
        ahead = domain_ahead if domain_ahead is not None else params.domain_ahead
        behind = float(auto if behind is None else behind)
        ahead = float(auto if ahead is None else ahead)
        self.m = max(2, int(round(self.L / target)))
        self.h = self.L / self.m
        self.x0 = self.a_rear - behind
        self.N_s = max(1, int(math.ceil((self.a_front + ahead - self.x0) / self.L - 1e-9)))
        self.n_el = self.N_s * self.m + 1
        self.n_free = self.n_el - 1
        self.xN = self.x0 + self.n_el * self.h
        self.node_x = self.x0 + self.h * np.arange(self.n_el + 1)
        self.has_joints = self.k_c is not None
        self.kl = self.ku = 4 if self.has_joints else 3
        self.n_dof = 2 * self.n_free + (self.N_s if self.has_joints else 0)
        self._build_templates()
        if self.has_joints:
            self._build_patch_table()
        # band entries outside the matrix (top-left / bottom-right triangles)
        kb, n = self.ku, self.n_dof
        rr, cc = np.meshgrid(np.arange(2 * kb + 1), np.arange(n), indexing='ij')
        ii = rr - kb + cc
        self._outside = (ii < 0) | (ii >= n)
        self._layout_key = None
        self._combo_key = None
        self._combo_templates = None
        self._corrections = (np.zeros(0, dtype=int), np.zeros((5, 0)))
        self._touched = np.zeros(0, dtype=int)
        self._block_cache = {}
        self._remap_plans = {}
        self._remap_tmp = np.zeros(self.n_dof)
        self._state_kin = None
        self._M = self._C = self._K = self._Ks = self._G = None
        self.s = self.V = self.A = None
        self.set_motion(0.0, 0.0, 0.0)
        self._state_kin = None

    # ------------------------------------------------------------------ templates
    def _build_templates(self):
        h, m = self.h, self.m
        blocks = [beam.element_mass(self.rho_A, h),
                  self.rho_A * beam.element_gradient_matrix(h),
                  self.rho_A * beam.element_geometric_matrix(h),
                  beam.element_stiffness(self.EI, h),
                  element_curvature_rate_matrix(self.EI, h)]
        kb = self.ku
        if self.has_joints:
            n_free = 3 * m + 1
            w, th, r, nd = _layout(n_free, [m, 2 * m, 3 * m])
            c0, c1 = w[m + 1], r[1] + 1
        else:
            n_free = 3
            w, th, r, nd = _layout(n_free, [])
            c0, c1 = w[2], th[2] + 1
        e = np.arange(n_free + 1)
        ed = np.stack([w[e], th[e], w[e + 1], th[e + 1]], axis=1)
        bands = _assemble_band(nd, kb, ed, blocks)
        self._tpl = [b[:, c0:c1].copy() for b in bands]   # M0, G0, H0, K0, D0
        self._tpl_period = c1 - c0

    _LAYOUT_ATTRS = ('joint_nodes', 'r_idx', 'w_idx', 'th_idx', 'elem_dofs', '_tpl_cols',
                     '_tpl_runs', '_blk_flat', '_blk_src')

    def _set_layout(self, n0):
        """DOF layout with joints at nodes ``n0 + i m`` (``n0`` in 1..m), remembered per n0.

        The layout repeats every span (``n0`` takes ``m`` values), so each is built once.
        """
        memo = self.__dict__.setdefault('_layout_memo', {})
        saved = memo.get(n0)
        if saved is None:
            self._build_layout(n0)
            memo[n0] = tuple(getattr(self, a, None) for a in self._LAYOUT_ATTRS)
        else:
            for a, value in zip(self._LAYOUT_ATTRS, saved):
                setattr(self, a, value)
        self._layout_key = n0
        self._combo_key = None

    def _build_layout(self, n0):
        m = self.m
        if self.has_joints:
            jn = n0 + m * np.arange(self.N_s)
            w, th, r, nd = _layout(self.n_free, jn)
            k = np.arange(1, self.n_free + 1)
            p = (k - n0) % m
            wc = np.where(p >= 1, 2 * (p - 1), 2 * (m - 1))
            col = np.empty(nd, dtype=int)
            col[w[k]] = wc
            col[th[k]] = wc + 1
            col[r] = 2 * m
            self.joint_nodes = jn
            self.r_idx = r
        else:
            w, th, r, nd = _layout(self.n_free, [])
            col = np.tile([0, 1], self.n_free)
            self.joint_nodes = np.zeros(0, dtype=int)
            self.r_idx = np.zeros(0, dtype=int)
        assert nd == self.n_dof
        self.w_idx, self.th_idx = w, th
        e = np.arange(self.n_el)
        self.elem_dofs = np.stack([w[e], th[e], w[e + 1], th[e + 1]], axis=1)
        self._tpl_cols = col
        # the band parts' columns (see _base_matrices)
        self._tpl_runs = BandParts.runs_of(col if self.has_joints else np.arange(nd))
        if self.has_joints:
            # flat band indices of each joint's 7x7 patch block (DOFs r-4 .. r+2)
            a, b = np.meshgrid(np.arange(7), np.arange(7), indexing='ij')
            a, b = a.ravel(), b.ravel()
            keep = np.abs(a - b) <= self.ku
            a, b = a[keep], b[keep]
            g = r[:, None] - 4
            rows, cols = g + a[None, :], g + b[None, :]
            ok = (rows >= 0) & (rows < nd) & (cols >= 0) & (cols < nd)
            flat = (self.ku + rows - cols) * nd + cols
            self._blk_flat = flat[ok]
            self._blk_src = np.broadcast_to(a * 7 + b, flat.shape)[ok]

    def _base_matrices(self):
        """Base (mesh-only) M, C, K, K_static for the current layout and speed."""
        key = (self._layout_key, self.V, self.A)
        if key == self._combo_key:
            return
        M0, G0, H0, K0, D0 = self._tpl
        V, A, a0, a1 = self.V, self.A, self.alpha_0, self.alpha_1
        if self._combo_templates is None or self._combo_templates[0] != (V, A):
            # templates at this speed, for every layout (shared by the band parts); the
            # momentum form has no -A G term (its momentum carries the change of speed)
            tM = M0
            tC = a0 * M0 + a1 * K0 - 2.0 * V * G0
            tK = K0 - V * V * H0 - ((0.0 if self.momentum_form else A) + a0 * V) * G0 \
                - a1 * V * D0
            # the band parts' templates: the mesh's with joints (a run of columns per
            # span); the whole base band without (a continuous beam's repeats every node,
            # too short a run to be worth it, and its layout never changes)
            parts = (tM, tC, tK, G0) if self.has_joints else \
                tuple(t[:, self._tpl_cols] for t in (tM, tC, tK, G0))
            self._combo_templates = ((V, A), (tM, tC, tK),
                                     tuple(np.array(t, order='C') for t in parts))
        tM, tC, tK = self._combo_templates[1]
        col = self._tpl_cols
        out = []
        for t in (tM, tC, tK, K0, G0):
            b = np.ascontiguousarray(t[:, col])
            b[self._outside] = 0.0
            out.append(b)
        self._bM, self._bC, self._bK, self._bKs, self._bG = out
        self._M, self._C, self._K, self._Ks, self._G = (x.copy() for x in out)
        self._touched = np.zeros(0, dtype=int)
        self._combo_key = key
        self._dirty = True

    # ------------------------------------------------------------------ motion
    def _joint_geometry(self, s):
        """(F, xi, j_min) for position ``s``: nearest node of joint j is ``j m + F``."""
        u0 = (-s - self.x0) / self.h + 0.5
        F = math.floor(u0)
        xi = u0 - F - 0.5
        j_min = -((F - 1) // self.m)            # ceil((1 - F) / m)
        return F, xi, j_min

    def set_motion(self, s, V, A=0.0):
        """Move to car-body position ``s`` (m), speed ``V`` (m/s), acceleration ``A`` (m/s^2)."""
        self.s, self.V, self.A = float(s), float(V), float(A)
        F, xi, j_min = self._joint_geometry(self.s)
        self._F, self._xi, self._jmin = F, xi, j_min
        n0 = j_min * self.m + F if self.has_joints else 0
        if n0 != self._layout_key:
            self._set_layout(n0)
        if self._state_kin is None:
            self._state_kin = self._kinematics()
        self._dirty = True

    def _kinematics(self):
        """The current motion and its joint geometry: ``(s, V, A, F, xi, j_min)``."""
        return self.s, self.V, self.A, self._F, self._xi, self._jmin

    def _update(self):
        self._base_matrices()
        if not self._dirty:
            return
        M, C, K, Ks, G = self._M, self._C, self._K, self._Ks, self._G
        t = self._touched
        for w, b in ((M, self._bM), (C, self._bC), (K, self._bK), (Ks, self._bKs),
                     (G, self._bG)):
            w.flat[t] = b.flat[t]
        flats, vals = [], []
        if self.has_joints:
            blocks = self._joint_block()
            flats.append(self._blk_flat)
            src = self._blk_src
            vals.append(np.stack([b.ravel()[src] for b in blocks]))
        fb, vb = self._bearing_entries()
        if len(fb):
            flats.append(fb)
            vals.append(vb)
        if flats:
            flat = np.concatenate(flats)
            v = np.concatenate(vals, axis=1)
            for w, row in zip((M, C, K, Ks, G), v):
                np.add.at(w.reshape(-1), flat, row)
            self._touched = flat
            self._corrections = (flat, v)
        else:
            self._touched = np.zeros(0, dtype=int)
            self._corrections = (self._touched, np.zeros((5, 0)))
        self._dirty = False

    def _joint_block(self):
        """7x7 blocks (M, C, K, K_static, G) added at every represented joint.

        Cached on ``(xi, V, A)`` (xi rounded to 1e-12): at a constant speed whose step
        ``V dt`` is commensurate with ``h`` the joints revisit the same places in the mesh
        and the quadrature is not repeated (the cache holds at most 4096 entries).
        """
        key = (round(self._xi, 12), self.V, self.A)
        hit = self._block_cache.get(key)
        if hit is not None:
            return hit
        out = self._joint_block_compute()
        if len(self._block_cache) >= 4096:
            self._block_cache.clear()
        self._block_cache[key] = out
        return out

    _KEYS = ('M', 'G', 'H', 'Mj', 'Gj', 'K', 'D')
    _DEG = 9

    def _patch_raw(self, xi):
        I = patch_integrals(xi, self.h, self.rho_A, self.EI)
        phi, b = point_rows_patch(xi * self.h, xi, self.h)
        return np.concatenate([I[k].ravel() for k in self._KEYS] + [phi, b])

    def _build_patch_table(self):
        """Exact polynomial tables (degree 9 in xi, one per side of the node) of every patch
        integral and of the bearing rows: the entries are polynomials of degree <= 7 in xi
        on [-1/2, 0) and [0, 1/2), so the fit reproduces the quadrature to round-off
        (checked in the tests) and a step costs one small matrix-vector product."""
        n = 16
        z = np.cos(np.pi * (np.arange(n) + 0.5) / n)           # Chebyshev points in (-1, 1)
        Vz = np.vander(z, self._DEG + 1, increasing=True)
        self._ptab = []
        for c in (-0.25, 0.25):
            vals = np.array([self._patch_raw(c + 0.25 * zz) for zz in z])
            coef, *_ = np.linalg.lstsq(Vz, vals, rcond=None)
            self._ptab.append((c, coef))

    def patch_data(self, xi):
        """Patch integrals (dict of 7x7) and bearing rows ``(phi, b)`` at ``xi`` from the table."""
        c, coef = self._ptab[0 if xi < 0.0 else 1]
        zz = (xi - c) / 0.25
        vec = (zz ** np.arange(self._DEG + 1)) @ coef
        out = {k: vec[49 * i:49 * (i + 1)].reshape(7, 7) for i, k in enumerate(self._KEYS)}
        return out, vec[343:350], vec[350:357]

    def _joint_block_compute(self):
        xi, V, A = self._xi, self.V, self.A
        I, phi, b = self.patch_data(xi)
        mask = np.zeros((7, 7))
        mask[4, :] = mask[:, 4] = 1.0          # r row and column (mesh part is in the base)
        Mr, Gr, Hr, Kr, Dr = (I[k] * mask for k in ('M', 'G', 'H', 'K', 'D'))
        Mj, Gj = I['Mj'], I['Gj']
        a0, a1, kc = self.alpha_0, self.alpha_1, self.k_c
        er = np.zeros((7, 7))
        er[4, 4] = 1.0
        kbt, cb = self.k_b_support, self.c_b_support
        PP = np.outer(phi, phi)
        bm = Mr
        # the momentum form leaves out what its momentum carries: M' = -V Mj, -V G' =
        # V^2 Gj and the -A G of a changing speed (mem.MomentumAlphaCoefficients)
        w = 0.0 if self.momentum_form else 1.0
        bc = (-V * (w * Mj + Gr - Gr.T) + a0 * Mr + a1 * Kr + a1 * kc * er + cb * PP)
        bk = (Kr + kc * er + kbt * PP - V * V * Hr + w * (V * V * Gj - A * Gr)
              - a0 * V * Gr - a1 * V * Dr - cb * V * np.outer(phi, b))
        bks = Kr + kc * er + kbt * PP
        return bm, bc, bk, bks, Gr

    def _bearing_entries(self):
        """Flat band indices and (4, n) values of bearings not inside a joint patch."""
        s, L = self.s, self.L
        j0 = math.ceil((self.x0 + s) / L)
        j1 = math.floor((self.xN + s) / L)
        js = np.arange(j0, j1 + 1)
        if self.has_joints:
            js = js[(js < self._jmin) | (js >= self._jmin + self.N_s)]
        if len(js) == 0:
            return np.zeros(0, dtype=int), np.zeros((5, 0))
        x = js * L - s
        g = (x - self.x0) / self.h
        e = np.clip(np.floor(g).astype(int), 0, self.n_el - 1)
        xe = g - e
        N = beam.hermite_shape(xe, self.h)          # (nb, 4)
        N1 = beam.hermite_shape_d1(xe, self.h)
        dofs = self.elem_dofs[e]                    # (nb, 4)
        kbt, cb, V = self.k_b_support, self.c_b_support, self.V
        NN = N[:, :, None] * N[:, None, :]
        NB = N[:, :, None] * N1[:, None, :]
        rows = np.repeat(dofs[:, :, None], 4, axis=2)
        cols = np.repeat(dofs[:, None, :], 4, axis=1)
        ok = (rows >= 0) & (cols >= 0)
        flat = ((self.ku + rows - cols) * self.n_dof + cols)[ok]
        z = np.zeros_like(NN)[ok]
        vals = np.stack([z, (cb * NN)[ok], (kbt * NN - cb * V * NB)[ok], (kbt * NN)[ok], z])
        return flat, vals

    # ------------------------------------------------------------------ interface
    def banded_matrices(self):
        """``(M, C, K)`` in band storage at the current motion (kg, N s/m, N/m)."""
        self._update()
        return self._M, self._C, self._K

    def band_parts(self):
        """The matrices as the mesh's column templates at this speed (shared by every
        configuration) plus this configuration's joint patches and bearings
        (:class:`~maglev_sim_ros.core.guideway_base.BandParts`)."""
        self._update()
        flat, v = self._corrections
        n = self.n_dof
        r, j = np.divmod(flat, n)
        keep = (0, 1, 2, 4) if self.momentum_form else (0, 1, 2)
        return BandParts(self._combo_templates[2][:len(keep)], self._tpl_runs,
                         np.ascontiguousarray(j + r - self.ku, dtype=np.int64),
                         np.ascontiguousarray(j, dtype=np.int64),
                         np.array(v[list(keep)], order='C'))

    def use_momentum_form(self, on=True, alpha_f=0.5):
        """Give the matrices of the momentum-form scheme (``on``) or of the Newmark form.

        The momentum form (:class:`~maglev_sim_ros.core.newmark.MomentumAlphaCoefficients`)
        integrates ``M q' = p + V G q``, ``p' + (C + V G) q' + K q = f``: its ``C`` has no
        ``M' = -V dM/dx_j`` and its ``K`` no ``-V G'`` and ``-A G`` (the momentum carries
        them); :meth:`gyro_matrix` gives ``G``, and :meth:`band_parts` a fourth template
        (``G``). ``alpha_f``: the scheme's ``af``, for :meth:`max_speed`. Nothing else changes.
        """
        self._momentum_af = float(alpha_f)
        on = bool(on)
        if on != self.momentum_form:
            self.momentum_form = on
            self._combo_templates = None
            self._combo_key = None
            self._block_cache = {}
            self._dirty = True

    def gyro_matrix(self):
        """``G = int rho_A Phi^T B`` (kg/s per m/s: ``p = M q' - V G q``) in band storage at
        the current motion, with the joints' patches; do not modify."""
        self._update()
        return self._G

    def static_banded_stiffness(self):
        """Stiffness without speed terms: bending, joint springs and bearings."""
        self._update()
        return self._Ks

    # -- evaluation at points of the mesh
    def rows_at_x(self, x):
        """Interpolation rows ``(idx, vals)`` at mesh coordinates ``x`` (m), shape (n, p).

        ``p = 4`` (element DOFs) for a continuous beam, ``5`` with joints (the last column
        the enrichment DOF of a joint whose patch holds the point, else a zero weight).
        """
        x = np.atleast_1d(np.asarray(x, dtype=float))
        tol = 1e-9 * (self.xN - self.x0)
        if np.any((x < self.x0 - tol) | (x > self.xN + tol)):
            raise ValueError(f'MovingFrameGuideway: x = {x.tolist()} outside '
                             f'[{self.x0:g}, {self.xN:g}] m')
        return self._rows_of(x, beam.hermite_shape, 'psi')

    def rate_rows_at_x(self, x):
        """Rows ``B`` of the material-rate operator: ``u_T(x) = vals.(u' ) - V B.u``."""
        return self._rows_of(np.atleast_1d(np.asarray(x, dtype=float)),
                             beam.hermite_shape_d1, 'beta')

    def _rows_of(self, x, element_function, patch_function, xi=None):
        """Rows of ``element_function`` on the mesh plus the enrichment's ``patch_function``
        (the joints at ``xi`` in their patches, default where they are now)."""
        g = (x - self.x0) / self.h
        e = np.clip(np.floor(g).astype(int), 0, self.n_el - 1)
        xe = np.clip(g - e, 0.0, 1.0)
        idx = self.elem_dofs[e].copy()
        vals = element_function(xe, self.h)
        clamped = idx < 0
        idx[clamped] = 0
        vals[clamped] = 0.0
        if not self.has_joints:
            return idx, vals
        ridx = np.zeros(len(x), dtype=int)
        rval = np.zeros(len(x))
        jn = self.joint_nodes
        k = np.clip(np.rint((g - jn[0]) / self.m).astype(int), 0, self.N_s - 1)
        y = x - self.node_x[jn[k]]
        inside = np.abs(y) < self.h
        xi = self._xi if xi is None else float(xi)
        if inside.any():
            f = patch_functions(y[inside], xi, self.h)
            ridx[inside] = self.r_idx[k[inside]]
            rval[inside] = f[patch_function]
        if abs(xi) > 1.0:
            # the joint outside its patch (rows_at_position): the enrichment R - P_hat
            # (section 5 of docs/mem.md) is then nonzero between the patch end and the
            # joint too, where it is the ramp's distance to the joint, |x_j - x|
            sign = 1.0 if xi > 0.0 else -1.0
            band = ~inside & (sign * y >= self.h) & (sign * y < sign * xi * self.h)
            if band.any():
                d = sign * (xi * self.h - y[band])
                ridx[band] = self.r_idx[k[band]]
                rval[band] = {'psi': d, 'psi_j': np.full(d.shape, sign),
                              'beta': np.zeros(d.shape)}[patch_function]
        return np.column_stack([idx, ridx]), np.column_stack([vals, rval])

    def rate_rows(self, offsets):
        """Rows of the rate (m/s) of the deflection under points fixed in the mesh.

        ``vals @ v[idx]`` plus, inside a joint's patch, the rate of the enrichment's shape
        function itself: it travels with the joint (``dx_j/dt = -V``), so the enrichment
        contributes ``-V (d psi / d x_j) r`` besides ``psi r'``. See
        :meth:`GuidewayModel.rate_rows`. A point exactly on a joint sees the slope jump
        there, so its rate is one-sided, the side decided by round-off of the phase.
        """
        idx, vals = self.rows(offsets)
        if not self.has_joints:
            return idx, vals, idx[:, :0], vals[:, :0]
        x = np.atleast_1d(np.asarray(offsets, dtype=float))
        ridx, psi_j = self._rows_of(x, _zero_rows, 'psi_j')
        return idx, vals, ridx[:, -1:], -self.V * psi_j[:, -1:]

    def shape_rows(self, offsets):
        """Rows at the points ``x = offsets`` (m) of the moving frame (fixed in the mesh)."""
        return self.rows_at_x(offsets)

    def _xi_at(self, s):
        """Place of the joints in their current patches when the car body is at ``s`` (m)."""
        return self._xi - (float(s) - self.s) / self.h

    def rows_at_position(self, offsets, s):
        """:meth:`shape_rows` in the current layout, the joints where they are when the car
        body is at ``s`` (m): the momentum-form step keeps the layout of ``t_{n+af}`` for
        its state at ``t_{n+1}``. Exact for ``|xi| < 3/2``: a joint beyond its patch's end
        (``|xi| > 1``, possible near the speed limit) has its enrichment continued to it."""
        x = np.atleast_1d(np.asarray(offsets, dtype=float))
        self.rows_at_x(x)  # the range check
        return self._rows_of(x, beam.hermite_shape, 'psi', self._xi_at(s))

    def rate_rows_at_position(self, offsets, s, V):
        """:meth:`rate_rows` at car-body position ``s`` (m) and speed ``V`` (m/s) in the
        current layout (see :meth:`rows_at_position`)."""
        idx, vals = self.rows_at_position(offsets, s)
        if not self.has_joints:
            return idx, vals, idx[:, :0], vals[:, :0]
        x = np.atleast_1d(np.asarray(offsets, dtype=float))
        ridx, psi_j = self._rows_of(x, _zero_rows, 'psi_j', self._xi_at(s))
        return idx, vals, ridx[:, -1:], -float(V) * psi_j[:, -1:]

    def midspan_rows_at_position(self, s):
        """:meth:`midspan_rows` at car-body position ``s`` (m): the mid-span of the span
        under the car body then (half a span from the joints, outside every patch)."""
        j = math.floor(s / self.L)
        idx, vals = self._rows_of(np.array([(j + 0.5) * self.L - s]), beam.hermite_shape,
                                  'psi', self._xi_at(s))
        return idx[0], vals[0]

    def deflection_at_x(self, u, x):
        """Deflection (m, down +) at mesh coordinates ``x`` (m)."""
        idx, vals = self.rows_at_x(x)
        return np.einsum('kp,kp->k', vals, np.asarray(u)[idx])

    def deflection_at_X(self, u, X):
        """Deflection (m, down +) at land positions ``X`` (m): the material points ``X - s``."""
        return self.deflection_at_x(u, np.asarray(X, dtype=float) - self.s)

    def material_velocity_at_x(self, u, v, x):
        """Land-frame velocity ``u_T = w_t - V w_x`` (m/s, down +) at mesh coordinates ``x``."""
        idx, vals = self.rows_at_x(x)
        bidx, bvals = self.rate_rows_at_x(x)
        return (np.einsum('kp,kp->k', vals, np.asarray(v)[idx])
                - self.V * np.einsum('kp,kp->k', bvals, np.asarray(u)[bidx]))

    def midspan_x(self):
        """Mesh coordinate (m) of the mid-span of the span under the car-body centre."""
        j = math.floor(self.s / self.L)
        return (j + 0.5) * self.L - self.s

    def midspan_rows(self):
        """Rows of the mid-span point :meth:`midspan_x` (1-D ``idx``, ``vals``): it sits at
        ``(j + 1/2) L - s`` in the mesh, so it repeats with the supports every span."""
        idx, vals = self.rows_at_x(self.midspan_x())
        return idx[0], vals[0]

    def midspan_displacement(self, u):
        """Deflection (m, down +) at the material point ``x = (j + 1/2) L - s``, ``j =
        floor(s / L)`` the span under the car-body centre."""
        x = self.midspan_x()
        g = (x - self.x0) / self.h
        e = min(max(int(math.floor(g)), 0), self.n_el - 1)
        dofs = self.elem_dofs[e]
        if np.any(dofs < 0) or (self.has_joints and self.m < 4):
            # the fast path needs the point off the clamped ends and outside every joint
            # patch: mid-span is L/2 from the joints, patches reach 1.5 h, so m >= 4 will do
            return float(self.deflection_at_x(u, x)[0])
        xi, h = g - e, self.h
        x2, x3 = xi * xi, xi * xi * xi
        d0, d1, d2, d3 = dofs
        item = u.item
        return ((1.0 - 3.0 * x2 + 2.0 * x3) * item(d0) + h * (xi - 2.0 * x2 + x3) * item(d1)
                + (3.0 * x2 - 2.0 * x3) * item(d2) + h * (x3 - x2) * item(d3))

    def deflection_field(self, u):
        """``(X, w)``: land positions (m) of all mesh nodes and their deflections (m)."""
        u = np.asarray(u)
        w = np.zeros(self.n_el + 1)
        k = np.arange(1, self.n_free + 1)
        w[k] = u[self.w_idx[k]]
        if self.has_joints:
            psi0 = patch_functions(np.array([0.0]), self._xi, self.h)['psi'][0]
            w[self.joint_nodes] += psi0 * u[self.r_idx]
        return self.node_x + self.s, w

    def rest_rates(self, u):
        """``u'`` of a shape at rest in the material: ``M u' = V G u`` (L2 projection)."""
        self._update()
        G = self._gyro_band()
        rhs = self.V * banded_matvec(G, self.kl, self.ku, np.asarray(u, dtype=float))
        return scipy.linalg.solve_banded((self.kl, self.ku), self._M, rhs)

    def _gyro_band(self):
        """``G = int rho_A Phi^T B`` in band storage at the current position."""
        col = self._tpl_cols
        G = np.ascontiguousarray(self._tpl[1][:, col])
        G[self._outside] = 0.0
        if self.has_joints:
            I = patch_integrals(self._xi, self.h, self.rho_A, self.EI)
            mask = np.zeros((7, 7))
            mask[4, :] = mask[:, 4] = 1.0
            np.add.at(G.reshape(-1), self._blk_flat, (I['G'] * mask).ravel()[self._blk_src])
        return G

    def start(self, s, V):
        """Begin at ``s``, ``V`` with no previous step: no remap until the next motion."""
        self.set_motion(s, V, 0.0)
        self._state_kin = self._kinematics()

    def max_speed(self, dt):
        """``1.2 h / dt`` (m/s): much faster, a joint crosses more than an element per step,
        which the step does not integrate stably. Measured with 0.25 m elements: 600 km/h
        diverges at dt = 2 ms (V dt = 1.33 h) and is fine at 1 ms (0.67 h); the paper's
        Tongji case moves 1.01 h per step and agrees with the land-fixed model. (The
        momentum form's state at the step's end, in the layout of ``t_{n+af}``, then has
        its joints up to ``|xi| = 1/2 + 1.2 (1 - af)``, 1.07 at ``rho_inf = 0.9``, which
        :meth:`rows_at_position` represents exactly.)"""
        return 1.2 * self.h / dt

    def configuration_key(self):
        """What the matrices and rows depend on: the supports' phase in the mesh, V and A.

        The picture relative to the mesh repeats every span: the node offset ``F`` matters
        modulo the elements per span ``m``, and the joints' place ``xi`` inside their patch
        is resolved to 1e-8 of an element (the stepper accumulates the position with
        compensated summation, so round-off stays far below that).
        """
        return (self._F % self.m, round(self._xi * 1e8), self.V, self.A)

    def energy(self, u, v):
        """Physical (material-frame) energy, J: kinetic with ``u_T`` plus strain, bearing and
        joint-spring energy. Returns ``(total, kinetic, potential)``."""
        self._update()
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        G = self._gyro_band()
        H = np.ascontiguousarray(self._tpl[2][:, self._tpl_cols])
        H[self._outside] = 0.0
        if self.has_joints:
            I = patch_integrals(self._xi, self.h, self.rho_A, self.EI)
            mask = np.zeros((7, 7))
            mask[4, :] = mask[:, 4] = 1.0
            np.add.at(H.reshape(-1), self._blk_flat, (I['H'] * mask).ravel()[self._blk_src])
        kl, ku, V = self.kl, self.ku, self.V
        T = 0.5 * v @ banded_matvec(self._M, kl, ku, v) - V * v @ banded_matvec(G, kl, ku, u) \
            + 0.5 * V * V * u @ banded_matvec(H, kl, ku, u)
        U = 0.5 * u @ banded_matvec(self._Ks, kl, ku, u)
        return T + U, T, U

    # ------------------------------------------------------------------ remap
    def remap_state(self, u, v, a):
        """Re-express the state of the previous step in the current DOF layout, in place.

        The state is at the kinematics of the previous :meth:`set_motion`; where a joint's
        nearest node changed, the exact change of variables of the module docstring keeps
        the field and its first and second time derivatives unchanged. Which DOF goes where
        depends only on the two layouts and the node shift, so that plan is built once per
        kind of remap (:meth:`_remap_plan`), with the coefficients as affine functions of
        where the joint is inside its patch.
        """
        s_old, V_old, A_old, F_old, xi_old, jmin_old = self._state_kin
        self._state_kin = self._kinematics()
        if not self.has_joints:
            return
        n0_old = jmin_old * self.m + F_old
        if n0_old == self._layout_key and F_old == self._F:
            return
        dF = self._F - F_old
        plan = self._remap_plans.get((n0_old, self._layout_key, dF))
        if plan is None:
            plan = self._remap_plan(n0_old, jmin_old, F_old)
            self._remap_plans[(n0_old, self._layout_key, dF)] = plan
        dst, src, tgt, r_src, c0, c1, cdd = plan
        tmp = self._remap_tmp
        if self.compiled_remap:
            compiled.remap_state(u, v, a, tmp, dst, src, tgt, r_src, c0, c1, cdd, xi_old,
                                 V_old, A_old)
            return
        for arr in (u, v, a):
            tmp[:] = arr
            arr[:] = 0.0
            arr[dst] = tmp[src]
        if len(tgt) == 0:
            return
        c = c0 + xi_old * c1                        # per target DOF
        ct = -V_old * cdd                           # d(c)/dt
        ctt = -A_old * cdd                          # d2(c)/dt2 (c affine in x_joint)
        r0, r1, r2 = u[r_src], v[r_src], a[r_src]
        u[tgt] += r0 * c
        v[tgt] += r1 * c + r0 * ct
        a[tgt] += r2 * c + 2.0 * r1 * ct + r0 * ctt

    def remap_momentum_state(self, q, qd, p, pd, f, s_state, V_state):
        """:meth:`remap_state` for the momentum-form scheme, in place.

        The state is at car-body position ``s_state`` (m) and speed ``V_state`` (m/s), in
        the layout of the previous :meth:`set_motion`; the current layout is that of the
        step's ``t_{n+af}``. With ``q_new = T q`` (the exact change of variables at the
        state's joint positions, :meth:`remap_state`): ``qd_new = T qd + T' q``; the
        momentum, its rate and the force vector are covectors, ``p_new = T^-T p``,
        ``pd_new = T^-T pd + (T^-T)' p``, ``f_new = T^-T f``, so that ``p.qd`` and the
        virtual work ``f.dq`` are unchanged. ``T = (I + E) P`` (``P`` the DOF moves, ``E``
        the enrichment added to the nodes' DOFs, ``E^2 = 0``), so ``T^-T = (I - E^T) P``.
        A joint entering at the front starts with zeros; one leaving at the rear drops out.
        """
        s_old, V_old, A_old, F_old, xi_old, jmin_old = self._state_kin
        self._state_kin = self._kinematics()
        if not self.has_joints:
            return
        n0_old = jmin_old * self.m + F_old
        if n0_old == self._layout_key and F_old == self._F:
            return
        xi_state = (-float(s_state) - self.x0) / self.h - F_old
        dF = self._F - F_old
        plan = self._remap_plans.get((n0_old, self._layout_key, dF))
        if plan is None:
            plan = self._remap_plan(n0_old, jmin_old, F_old)
            self._remap_plans[(n0_old, self._layout_key, dF)] = plan
        dst, src, tgt, r_src, c0, c1, cdd = plan
        tmp = self._remap_tmp
        if self.compiled_remap:
            compiled.remap_momentum(q, qd, p, pd, f, tmp, dst, src, tgt, r_src, c0, c1, cdd,
                                    xi_state, float(V_state))
            return
        for arr in (q, qd, p, pd, f):
            tmp[:] = arr
            arr[:] = 0.0
            arr[dst] = tmp[src]
        if len(tgt) == 0:
            return
        c = c0 + xi_state * c1
        ct = -float(V_state) * cdd
        r0, r1 = q[r_src], qd[r_src]
        q[tgt] += r0 * c
        qd[tgt] += r1 * c + r0 * ct
        np.add.at(pd, r_src, -(c * pd[tgt] + ct * p[tgt]))
        np.add.at(p, r_src, -c * p[tgt])
        np.add.at(f, r_src, -c * f[tgt])

    def _remap_plan(self, n0_old, jmin_old, F_old):
        """Index plan of a remap from the layout ``n0_old`` to the current one.

        Returns ``(dst, src, tgt, r_src, c0, c1, cdd)``: the new state is ``new[dst] =
        old[src]`` (zero elsewhere), then each target DOF ``tgt`` gains the enrichment
        ``r_src`` (new layout) times the coefficient ``c0 + xi_old c1`` of
        :meth:`_remap_coefficients` (affine in the joint's place ``xi_old``; ``cdd`` its
        constant derivative with respect to the joint position). Targets are distinct w
        and theta DOFs, never an enrichment DOF.
        """
        m = self.m
        memo = self._layout_memo.get(n0_old)
        if memo is not None:
            saved = dict(zip(self._LAYOUT_ATTRS, memo))
            w_o, th_o, r_o = saved['w_idx'], saved['th_idx'], saved['r_idx']
        else:
            w_o, th_o, r_o, _ = _layout(self.n_free, n0_old + m * np.arange(self.N_s))
        k = np.arange(1, self.n_free + 1)
        w_n, th_n = self.w_idx, self.th_idx
        dF = self._F - F_old
        # joints present before and after: j in [max(jmin), min(jmin) + N_s - 1]
        j_lo = max(jmin_old, self._jmin)
        j_hi = min(jmin_old, self._jmin) + self.N_s - 1
        common = np.arange(j_lo, j_hi + 1)
        io = common - jmin_old
        inew = common - self._jmin
        dst = np.concatenate([w_n[k], th_n[k], self.r_idx[inew]])
        src = np.concatenate([w_o[k], th_o[k], r_o[io]])
        offs = np.arange(min(0, dF), max(0, dF) + 1)
        tgt, r_src, sel = [], [], []
        r_new = self.r_idx[inew]
        node_old = common * m + F_old
        for i, off in enumerate(offs):
            nodes = node_old + off
            ok = (nodes >= 1) & (nodes <= self.n_free)
            for idx, c in ((w_n[nodes[ok]], 0), (th_n[nodes[ok]], 1)):
                tgt.append(idx)
                r_src.append(r_new[ok])
                sel.append(np.full(len(idx), 2 * i + c))
        tgt, r_src, sel = (np.concatenate(x).astype(int) for x in (tgt, r_src, sel))
        assert len(np.unique(tgt)) == len(tgt) and not np.isin(tgt, self.r_idx).any()
        d0, dd = self._remap_coefficients(offs, dF, 0.0)
        d1, dd1 = self._remap_coefficients(offs, dF, 1.0)
        assert np.array_equal(dd, dd1)  # the coefficients are affine in xi_old
        i64 = np.int64  # one type for every plan (the compiled remap is typed once)
        return (dst.astype(i64), src.astype(i64), tgt.astype(i64), r_src.astype(i64),
                d0[sel], (d1 - d0)[sel], dd[sel])

    def _remap_coefficients(self, offs, dF, xi_old):
        """Change-of-variables data of a remap by ``dF`` nodes, flattened ``(d, dd)``.

        ``d[i]``: ``P_hat(new node) - P_hat(old node)`` (value, slope) at the node
        ``old + offs[i]``, with the joint where it was at the state's time (``xi_old`` in
        its old patch); ``dd[i]``: its derivative with respect to the joint position.
        """
        h = self.h
        d = np.zeros((len(offs), 2))
        dd = np.zeros((len(offs), 2))
        xj_rel = xi_old * h                         # joint relative to its old node
        for node_off, sign in ((dF, 1.0), (0, -1.0)):
            # P_hat of the patch centred at old node + node_off, data at nodes old + offs
            rel = offs - node_off                   # node offset from that patch centre
            val, dval = patch_nodal_data((xj_rel - node_off * h) / h, h)
            for i, ro in enumerate(rel):
                if ro < 0:
                    continue
                if ro == 0:
                    d[i] += sign * val
                    dd[i] += sign * dval
                else:
                    d[i, 0] += sign * (offs[i] * h - xj_rel)
                    d[i, 1] += sign
                    dd[i, 0] -= sign
        return d.ravel(), dd.ravel()
