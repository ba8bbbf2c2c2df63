"""The coupled step's algebra compiled with Numba: same equations, one call per step.

:meth:`~maglev_sim_ros.core.stepper.CoupledStepper.step` spends most of its time in the
Python interpreter, not in arithmetic: about 150 NumPy calls on arrays of 8 to 1 000
entries (``bench/core_step.py``; README, "Performance"). :func:`advance` does the part of the
step after the guideway operator is known, in one compiled call:

1. the guideway's history right-hand side (two or three band products, the matrices given
   as :class:`~maglev_sim_ros.core.guideway_base.BandParts`: templates shared by every
   configuration plus a few hundred corrections, so that a step reads ~10 kB of them
   instead of 144 kB of bands) and its solve with the LU factors of the effective matrix
   (:func:`band_lu_factor`'s, without pivoting, or LAPACK ``dgbtrf``'s, solved as
   ``dgbtrs`` does);
2. the vehicle's history and free response (dense, 18 or 10 DOFs);
3. Newton's method on the eight magnet forces, the force law and the built-in control
   law included (linear Eq. 5 or nonlinear Eq. 3, current limits, the affine shortcut);
4. the checks (non-finite values, contact), the guideway's new state by a second solve
   with the magnet forces, the Newmark update of both states into the spare buffers and
   the per-magnet outputs.

With the moving frame's momentum scheme (``coef[MOM]``; ``newmark.MomentumAlphaCoefficients``,
``docs/mem.md`` section 6) step 1 is one band pass over the gathered ``k M + C + V G`` and
``K - k V G`` and step 4 adds one over ``M`` and ``G`` for the new momentum.

It is a transcription of the NumPy path in ``stepper.py``, which stays the reference:
``test_compiled.py`` runs both on the same scenarios and requires the same outputs to
round-off (the 8 x 8 solve and the sums are ordered differently, so not bit for bit).
Nothing here allocates; every array is the caller's, and the caller passes each in one
memory layout so that the kernel compiles once. Units as in the stepper (SI).

Numba is optional (``requirements.txt`` pins it; ``python3-numba`` on Ubuntu): without it
:data:`AVAILABLE` is False and the stepper runs the NumPy path; so it does, with a
``RuntimeWarning``, if an installed Numba fails to compile this module
(:data:`CompileError`). Compiled code is cached on disk (``cache=True``), so only the first
process on a machine pays the compilation (about 10 s here).
"""

from __future__ import annotations

import math

try:  # pragma: no cover - exercised by whichever environment runs the tests
    import numba
    from numba.core.errors import NumbaError as CompileError
    AVAILABLE = True
except ImportError:  # pragma: no cover
    numba = None
    AVAILABLE = False

    class CompileError(Exception):
        """Stands for Numba's error class where Numba is not installed (never raised)."""

#: status codes of :func:`advance`
OK, SINGULAR_NEWTON, NONFINITE_FORCES, GAP_CLOSED, NONFINITE_STATE = 0, 1, 2, 3, 4

# layout of the ``coef`` vector: Newmark a0..a7, the generalised-alpha weights, then the
# guideway's momentum-form scheme (MOM = 1 to use it; newmark.MomentumAlphaCoefficients)
A0, A1, A2, A3, A4, A5, A6, A7, CM, CF, AM, AF, MOM, MB, MG1, ME1, MK, MAM, MAF = range(19)
N_COEF = 19
# layout of the ``mag`` vector (magnet law)
(H0, F_E0, C_I, C_H, I0, K_H, K_V, K_A, I_MIN, I_MAX, K0, H_FLOOR, NONLINEAR, H_CONTACT,
 AFFINE, TOL) = range(16)
N_MAG = 16
#: 8-vectors of scratch ``advance`` needs beside the 8 x 8 Jacobian (see :func:`work_size`)
N_WORK_VECTORS = 14
_GAPS_ROW = 8  # which of them holds the gaps


def gaps_of(work, n_magnets: int):
    """The gaps (m) :func:`advance` found when it reported ``GAP_CLOSED`` (a view)."""
    o = n_magnets * n_magnets + _GAPS_ROW * n_magnets
    return work[o:o + n_magnets]


def work_size(n_magnets: int) -> int:
    """Length of the ``work`` array :func:`advance` needs for ``n_magnets`` magnets."""
    return n_magnets * n_magnets + N_WORK_VECTORS * n_magnets


def _jit(f):
    if not AVAILABLE:
        return f
    return numba.njit(cache=True, nogil=True, error_model='numpy')(f)


@_jit
def parts_matvec2_add(TA, TB, runs, kl, ku, x, z, y, alpha):
    """``y += alpha (A x + B z)`` for two matrices of one band shape given by their
    templates ``TA``, ``TB`` and the shared column ``runs``
    (:class:`~maglev_sim_ros.core.guideway_base.BandParts`; corrections not included).

    Diagonal by diagonal (``i = j + r - ku`` on band row ``r``) and run by run, on views
    that start at index 0 so that the compiler drops the negative-index checks and
    vectorises: unit stride in the C-ordered templates, as fast as a full band (5 times
    faster than an element loop here), while the templates stay in cache from step to step.
    """
    n = x.shape[0]
    for r in range(kl + ku + 1):
        d = r - ku
        for q in range(runs.shape[0]):
            j0, j1, c0 = runs[q, 0], runs[q, 1], runs[q, 2]
            lo, hi = max(j0, -d), min(j1, n - d)
            m = hi - lo
            if m <= 0:
                continue
            c = c0 + lo - j0
            yy, xx, zz = y[lo + d:lo + d + m], x[lo:hi], z[lo:hi]
            ta, tb = TA[r, c:c + m], TB[r, c:c + m]
            for k in range(m):
                yy[k] += alpha * (ta[k] * xx[k] + tb[k] * zz[k])


@_jit
def sparse_matvec2_add(rows, cols, a, b, x, z, y, alpha):
    """``y += alpha (A x + B z)`` for the corrections ``A[rows[e], cols[e]] += a[e]``,
    ``B[rows[e], cols[e]] += b[e]``."""
    for e in range(rows.shape[0]):
        c = cols[e]
        y[rows[e]] += alpha * (a[e] * x[c] + b[e] * z[c])


@_jit
def _permute(x, tmp, dst, src):
    """``x[dst] = x[src]`` (old values), zero elsewhere; ``tmp`` is scratch."""
    for i in range(x.shape[0]):
        tmp[i] = x[i]
        x[i] = 0.0
    for e in range(dst.shape[0]):
        x[dst[e]] = tmp[src[e]]


@_jit
def remap_state(u, v, a, tmp, dst, src, tgt, r_src, c0, c1, cdd, xi_old, V_old, A_old):
    """:meth:`MovingFrameGuideway.remap_state` after its plan is known, in place (the same
    operations in the same order, so bit for bit): the DOF moves ``new[dst] = old[src]``,
    then each target gains the enrichment ``r_src`` times ``c = c0 + xi_old c1`` and its
    time derivatives (``c' = -V_old cdd``, ``c'' = -A_old cdd``)."""
    _permute(u, tmp, dst, src)
    _permute(v, tmp, dst, src)
    _permute(a, tmp, dst, src)
    for e in range(tgt.shape[0]):
        c = c0[e] + xi_old * c1[e]
        ct = -V_old * cdd[e]
        ctt = -A_old * cdd[e]
        k, i = tgt[e], r_src[e]
        r0, r1, r2 = u[i], v[i], a[i]
        u[k] += r0 * c
        v[k] += r1 * c + r0 * ct
        a[k] += r2 * c + 2.0 * r1 * ct + r0 * ctt


@_jit
def remap_momentum(q, qd, p, pd, f, tmp, dst, src, tgt, r_src, c0, c1, cdd, xi_state,
                   V_state):
    """:meth:`MovingFrameGuideway.remap_momentum_state` after its plan is known, in place,
    the same operations in the same order: the DOF moves, then ``q`` and ``qd`` gain the
    enrichment (``c = c0 + xi_state c1``, ``c' = -V_state cdd``) and the covectors ``p``,
    ``pd``, ``f`` lose it (``T^-T``)."""
    _permute(q, tmp, dst, src)
    _permute(qd, tmp, dst, src)
    _permute(p, tmp, dst, src)
    _permute(pd, tmp, dst, src)
    _permute(f, tmp, dst, src)
    for e in range(tgt.shape[0]):
        c = c0[e] + xi_state * c1[e]
        ct = -V_state * cdd[e]
        k, i = tgt[e], r_src[e]
        r0, r1 = q[i], qd[i]
        q[k] += r0 * c
        qd[k] += r1 * c + r0 * ct
    for e in range(tgt.shape[0]):
        c = c0[e] + xi_state * c1[e]
        ct = -V_state * cdd[e]
        k, i = tgt[e], r_src[e]
        pd[i] -= c * pd[k] + ct * p[k]
    for e in range(tgt.shape[0]):
        c = c0[e] + xi_state * c1[e]
        k, i = tgt[e], r_src[e]
        p[i] -= c * p[k]
        f[i] -= c * f[k]


@_jit
def band_lu_factor(ab, kl, ku):
    """LU factors of a band matrix without pivoting, in place (``kl + ku + 1`` rows, LAPACK's
    band layout: ``U`` on and above row ``ku``, ``L``'s multipliers below), with the
    *reciprocals* of ``U``'s diagonal in row ``ku`` (a solve then multiplies instead of
    dividing on the back substitution's chain of dependences).

    Returns the largest multiplier ``|l|``, the growth a caller compares with
    :data:`MAX_MULTIPLIER`; -1 for a zero or non-finite pivot. The guideway's effective
    matrix is usually dominated by ``a0 M`` (symmetric positive definite), which needs no
    pivoting: its multipliers stay below 3.5 in the Shanghai scenarios (moving frame with
    and without joints, land-fixed; measured), and the factors keep only ``ku``
    superdiagonals where partial pivoting's need ``kl + ku``, a third less to read every
    step. A penalty-stiff bearing breaks that: the Tongji line's rigid supports (``k_b =
    1e20`` N/m) give multipliers of 10^3 to 10^4, and solutions 1e-8 off LAPACK's.
    """
    n = ab.shape[1]
    big = 0.0
    for j in range(n):
        p = ab[ku, j]
        if p == 0.0 or not math.isfinite(p):
            return -1.0
        for i in range(1, min(kl, n - 1 - j) + 1):
            m = ab[ku + i, j] / p
            ab[ku + i, j] = m
            big = max(big, abs(m))
            for c in range(1, min(ku, n - 1 - j) + 1):  # row j + i -= m row j
                ab[ku + i - c, j + c] -= m * ab[ku - c, j + c]
        ab[ku, j] = 1.0 / p  # not read again by the elimination
    return big


#: largest multiplier :func:`band_lu_factor`'s factors are used with (their solutions then
#: agree with LAPACK's pivoted ones to ~1e-12); beyond it the caller keeps LAPACK's
MAX_MULTIPLIER = 10.0


@_jit
def _solve_unpivoted_44(lu, b, first):
    """:func:`band_lu_solve` for unpivoted factors with ``kl = ku = 4`` (the moving frame
    with joints), the same operations in the same order, with the four entries the
    substitution is working on held in local variables: the general loop of
    :func:`band_lu_solve` stores and reloads each of them four times, and its chain of
    dependences through memory made the solve 2.5 times slower (13.6 us against 5.5 us
    for 1005 rows, measured)."""
    n = b.shape[0]
    first = min(first, n - 4)  # (starting earlier only processes zeros)
    # forward, unit lower triangle: w0..w3 are b[j..j+3] updated by the columns before j
    w0, w1, w2, w3 = b[first], b[first + 1], b[first + 2], b[first + 3]
    for j in range(first, n - 4):
        b[j] = w0
        bj = w0
        w0 = w1 - lu[5, j] * bj
        w1 = w2 - lu[6, j] * bj
        w2 = w3 - lu[7, j] * bj
        w3 = b[j + 4] - lu[8, j] * bj
    b[n - 4], b[n - 3], b[n - 2], b[n - 1] = w0, w1, w2, w3
    for j in range(n - 4, n - 1):  # the last four rows: the general loop
        bj = b[j]
        for i in range(1, n - j):
            b[j + i] -= lu[4 + i, j] * bj
    # backward, upper triangle with inverted diagonal: w0..w3 are b[j..j-3] updated by
    # the columns after j
    w0, w1, w2, w3 = b[n - 1], b[n - 2], b[n - 3], b[n - 4]
    for j in range(n - 1, 3, -1):
        bj = w0 * lu[4, j]
        b[j] = bj
        w0 = w1 - lu[3, j] * bj
        w1 = w2 - lu[2, j] * bj
        w2 = w3 - lu[1, j] * bj
        w3 = b[j - 4] - lu[0, j] * bj
    b[3], b[2], b[1], b[0] = w0, w1, w2, w3
    for j in range(3, -1, -1):
        b[j] *= lu[4, j]
        bj = b[j]
        for i in range(0, j):
            b[i] -= lu[4 + i - j, j] * bj


@_jit
def band_lu_solve(lu, kl, ku, piv, b, first=0):
    """Solve ``A x = b`` in place with LU factors in band storage: ``dgbtrf``'s (``2 kl +
    ku + 1`` rows) with its 0-based pivots ``piv`` (SciPy's), solved the way ``dgbtrs``
    does without transposing; or :func:`band_lu_factor`'s (``kl + ku + 1`` rows, inverted
    diagonal) with an empty ``piv``. With the latter, ``first`` may say that ``b`` is
    zero before that row, where the forward pass then starts."""
    n = b.shape[0]
    kv = lu.shape[0] - kl - 1  # superdiagonals of U
    pivoted = piv.shape[0] > 0
    if not pivoted and kl == 4 and kv == 4 and n >= 8:
        _solve_unpivoted_44(lu, b, first)
        return
    if pivoted:
        first = 0
    if kl > 0:
        for j in range(first, n - 1):
            lm = min(kl, n - j - 1)
            if pivoted:
                p = piv[j]
                if p != j:
                    t = b[p]
                    b[p] = b[j]
                    b[j] = t
            bj = b[j]
            if bj != 0.0:
                for i in range(1, lm + 1):
                    b[j + i] -= lu[kv + i, j] * bj
    for j in range(n - 1, -1, -1):
        if pivoted:
            b[j] /= lu[kv, j]
        else:
            b[j] *= lu[kv, j]
        bj = b[j]
        if bj != 0.0:
            for i in range(max(0, j - kv), j):
                b[i] -= lu[kv + i - j, j] * bj


@_jit
def _solve8(J, rhs, x, work):
    """``x = J^-1 rhs`` by Gaussian elimination with partial pivoting (``J`` overwritten);
    False if ``J`` is singular."""
    n = rhs.shape[0]
    for i in range(n):
        x[i] = rhs[i]
    for k in range(n):
        p = k
        big = abs(J[k, k])
        for i in range(k + 1, n):
            if abs(J[i, k]) > big:
                big = abs(J[i, k])
                p = i
        if big == 0.0 or not math.isfinite(big):
            return False
        if p != k:
            for c in range(n):
                work[c] = J[k, c]
                J[k, c] = J[p, c]
                J[p, c] = work[c]
            t = x[k]
            x[k] = x[p]
            x[p] = t
        for i in range(k + 1, n):
            f = J[i, k] / J[k, k]
            if f != 0.0:
                for c in range(k + 1, n):
                    J[i, c] -= f * J[k, c]
                x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        s = x[k]
        for c in range(k + 1, n):
            s -= J[k, c] * x[c]
        x[k] = s / J[k, k]
    return True


@_jit
def _interface(y0, w0, Fv, Fg, F, z, h0, y, w, h):
    """Under each magnet at forces ``F`` (N): its displacement ``y = y0 - Fv F``, the
    guideway deflection ``w = w0 + Fg F`` and the gap ``h = h0 + y - w - z`` (m)."""
    for k in range(F.shape[0]):
        s = y0[k]
        sw = w0[k]
        for j in range(F.shape[0]):
            s -= Fv[k, j] * F[j]
            sw += Fg[k, j] * F[j]
        y[k] = s
        w[k] = sw
        h[k] = h0 + s - sw - z[k]


@_jit
def _magnet_law(mag, h, yd, ydd, currents, use_currents, i_out, clipped, Fh, dF_dh, dF_dy,
                a0, a1):
    """Force, current and derivatives of each magnet (``MagnetModel.force_and_derivatives``
    with ``dF_dy = dF_dh + a1 dF_dv + a0 dF_da``); returns the number of clipped currents."""
    n_clip = 0
    for k in range(h.shape[0]):
        if use_currents:
            raw = currents[k]
        else:
            raw = (mag[I0] + mag[K_H] * (h[k] - mag[H0]) + mag[K_V] * yd[k]
                   + mag[K_A] * ydd[k])
        i = min(max(raw, mag[I_MIN]), mag[I_MAX])
        clip = raw < mag[I_MIN] or raw > mag[I_MAX]
        clipped[k] = clip
        n_clip += clip
        active = 0.0 if (use_currents or clip) else 1.0
        if mag[NONLINEAR] != 0.0:
            he = max(h[k], mag[H_FLOOR])
            F = mag[K0] * (i / he) ** 2
            dF_di = 2.0 * mag[K0] * i / he ** 2
            dF_dh_i = -2.0 * mag[K0] * i ** 2 / he ** 3 if h[k] > mag[H_FLOOR] else 0.0
        else:
            F = mag[F_E0] + mag[C_I] * (i - mag[I0]) - mag[C_H] * (h[k] - mag[H0])
            dF_di = mag[C_I]
            dF_dh_i = -mag[C_H]
        g = dF_di * active
        Fh[k] = F
        i_out[k] = i
        dF_dh[k] = dF_dh_i + g * mag[K_H]
        dF_dy[k] = dF_dh[k] + a1 * g * mag[K_V] + a0 * g * mag[K_A]
    return n_clip


@_jit
def advance(coef, mag, max_iter, t, x0, Mv, Cv, Kv, gv, Sv_inv, SvB, Fv, mdofs, work, ints,
            gap, defl, gap_rate, vel, acc, cur, force, mid,
            TM, TC, TK, TG, runs, crows, ccols, cvals, kl, ku, lu, piv, Fg, idx, vals, riv,
            rvv, riu, rvu, mid_idx, mid_vals,
            u, ud, udd, u1, ud1, udd1, q, qd, qdd, q1, qd1, qdd1, gm, gm1,
            z, dz, V1, Vf, currents, use_currents, F):
    """One step after the guideway operator is known; see the module docstring.

    The arguments come in four groups, so that the caller can keep the first two as
    tuples: what is fixed for a stepper (coefficients, vehicle matrices, scratch, the
    output arrays), what is fixed for a guideway configuration, the states, the step's
    inputs. Inputs: ``coef`` (``N_COEF``), ``mag`` (``N_MAG``), the operator (``M``, ``C``,
    ``K``, ``G`` as the band parts' templates ``TM``, ``TC``, ``TK``, ``TG``, ``runs`` and
    corrections ``crows``, ``ccols``, ``cvals`` (4 rows; ``G`` read only by the momentum
    scheme, for which ``TC``, ``TK`` and their corrections hold ``k M + C + Vf G`` and
    ``K - k Vf G`` instead); ``lu``, ``piv`` (:func:`band_lu_solve`); ``Fg``; rows
    ``idx``, ``vals``; rate rows ``riv``, ``rvv``, ``riu``, ``rvu``; mid-span row
    ``mid_idx``, ``mid_vals``, may be empty), the states at the
    step's start (``u``, ``ud``, ``udd`` in the step's coordinates; ``q``, ``qd``,
    ``qdd``), the vehicle's matrices, the irregularity ``z`` (m) and its slope ``dz`` under
    the magnets at the step's end, the speed ``V1`` (m/s) there, the given currents (A) if
    ``use_currents``, and the forces ``F`` (N) of the last step as Newton's start. With
    ``coef[MOM]`` the guideway steps by the momentum scheme (``stepper.py``,
    ``newmark.MomentumAlphaCoefficients``): its state is ``u, ud, p, pd, f`` (coordinates,
    their rate, and the rows of ``gm``: momentum, its rate, force vector; ``udd`` and
    ``udd1`` unused), the matrices are those at ``t_{n+af}`` where the speed is ``Vf``,
    and the rows of ``gm1``
    receive the new momentum, its rate and ``f = N F``; otherwise ``gm``, ``gm1`` are not
    read.

    Writes the new states into ``u1, ud1, udd1, q1, qd1, qdd1``, the new forces into
    ``F`` and, on success only, the per-magnet outputs and the mid-span displacement
    ``mid[0]`` (m; left alone if the mid-span row is empty); ``t`` (``2 n``), ``x0`` and ``work``
    (:func:`work_size`) are scratch, ``x0`` left holding the free response. ``ints``
    receives ``[status, iterations, clipped currents, unconverged, magnet of the smallest
    gap]``; on a status other than ``OK`` the new states are not valid (the caller
    commits nothing) and the outputs are untouched; after ``GAP_CLOSED`` :func:`gaps_of`
    holds the gaps.
    """
    a0, a1, a2, a3, a4, a5 = coef[A0], coef[A1], coef[A2], coef[A3], coef[A4], coef[A5]
    a6, a7 = coef[A6], coef[A7]
    cm, cf, am, af = coef[CM], coef[CF], coef[AM], coef[AF]
    n = u.shape[0]
    nm = F.shape[0]
    nv = q.shape[0]
    # 1. guideway history and free response x0 = S^-1 r, r = M t_M + C t_C (- af K u)
    tM, tC, tG, tK = t[:n], t[n:2 * n], t[2 * n:3 * n], t[3 * n:4 * n]
    momentum = coef[MOM] != 0.0
    mb, mg1, me1, mk, mam, maf = (coef[MB], coef[MG1], coef[ME1], coef[MK], coef[MAM],
                                  coef[MAF])
    gp, gpd, gf = gm[0], gm[1], gm[2]
    gp1, gpd1, gf1 = gm1[0], gm1[1], gm1[2]
    if momentum:
        # r = c - M tM - C tC - Vf G tG - K tK (newmark.MomentumAlphaCoefficients) with the
        # products gathered: here TC, TK hold A1 = k M + C + Vf G and A2 = K - k Vf G
        # (stepper._kernel_args), so r = c - A1 (aq / af) - A2 ((1 - af) / af u)
        r_af = 1.0 / maf
        c_u = (1.0 - maf) * r_af
        c_p, c_pd = mk * r_af, me1 * r_af
        for i in range(n):
            tC[i] = (me1 * ud[i] - mam * mb * u[i]) * r_af
            tK[i] = c_u * u[i]
            x0[i] = c_u * gf[i] - c_pd * gpd[i] + c_p * gp[i]
        parts_matvec2_add(TC, TK, runs, kl, ku, tC, tK, x0, -1.0)
        sparse_matvec2_add(crows, ccols, cvals[1], cvals[2], tC, tK, x0, -1.0)
    else:
        bm0, bm1, bm2 = cm * a0, cm * a2, cm * a3 - am
        bc0, bc1, bc2 = cf * a1, cf * a4 - af, cf * a5
        for i in range(n):
            tM[i] = bm0 * u[i] + bm1 * ud[i] + bm2 * udd[i]
            tC[i] = bc0 * u[i] + bc1 * ud[i] + bc2 * udd[i]
            x0[i] = 0.0
        parts_matvec2_add(TM, TC, runs, kl, ku, tM, tC, x0, 1.0)
        sparse_matvec2_add(crows, ccols, cvals[0], cvals[1], tM, tC, x0, 1.0)
        if af != 0.0:  # - af K u, as K u + 0 u
            for i in range(n):
                tC[i] = 0.0
            parts_matvec2_add(TK, TK, runs, kl, ku, u, tC, x0, -af)
            sparse_matvec2_add(crows, ccols, cvals[2], cvals[2], u, tC, x0, -af)
    band_lu_solve(lu, kl, ku, piv, x0)
    # scratch: the 8 x 8 Jacobian, then 8-vectors
    J = work[:nm * nm].reshape((nm, nm))
    vec = work[nm * nm:nm * nm + N_WORK_VECTORS * nm].reshape((N_WORK_VECTORS, nm))
    w0, y0, vh, ah, Fh, dF_dh, dF_dy, delta = vec[0], vec[1], vec[2], vec[3], vec[4], \
        vec[5], vec[6], vec[7]
    h, y, i_new, rowtmp, clipped, w = vec[8], vec[9], vec[10], vec[11], vec[12], vec[13]
    for k in range(nm):
        s = 0.0
        for p in range(idx.shape[1]):
            s += vals[k, p] * x0[idx[k, p]]
        w0[k] = s
    # 2. vehicle history and free response qfree (into q1)
    for i in range(nv):
        s = gv[i]
        for j in range(nv):
            s += (Mv[i, j] * (cm * (a0 * q[j] + a2 * qd[j] + a3 * qdd[j]) - am * qdd[j])
                  + Cv[i, j] * (cf * (a1 * q[j] + a4 * qd[j] + a5 * qdd[j]) - af * qd[j]))
            if af != 0.0:
                s -= af * Kv[i, j] * q[j]
        qd1[i] = s  # rv, parked in qd1
    for i in range(nv):
        s = 0.0
        for j in range(nv):
            s += Sv_inv[i, j] * qd1[j]
        q1[i] = s  # qfree
    for k in range(nm):
        d = mdofs[k]
        y0[k] = q1[d]
        vh[k] = a1 * q[d] + a4 * qd[d] + a5 * qdd[d]
        ah[k] = a0 * q[d] + a2 * qd[d] + a3 * qdd[d]
    # 3. Newton on the magnet forces
    ints[3] = 0
    it = 0
    n_clip = 0
    converged = False
    while it < max_iter:
        it += 1
        _interface(y0, w0, Fv, Fg, F, z, mag[H0], y, w, h)
        for k in range(nm):
            rowtmp[k] = a1 * y[k] - vh[k]    # yd
            delta[k] = a0 * y[k] - ah[k]     # ydd (delta is free until the solve)
        n_clip = _magnet_law(mag, h, rowtmp, delta, currents, use_currents, i_new, clipped,
                             Fh, dF_dh, dF_dy, a0, a1)
        for k in range(nm):
            for j in range(nm):
                J[k, j] = dF_dy[k] * Fv[k, j] + dF_dh[k] * Fg[k, j]
            J[k, k] += 1.0
            rowtmp[k] = Fh[k] - F[k]
        if not _solve8(J, rowtmp, delta, dF_dy):
            ints[0] = SINGULAR_NEWTON
            return
        worst = 0.0
        total = 0.0
        for k in range(nm):
            F[k] += delta[k]
            total += F[k]
            worst = max(worst, abs(delta[k]))
        if not math.isfinite(total):
            converged = True
            break
        if worst <= mag[TOL]:
            converged = True
            break
        if mag[AFFINE] != 0.0:
            if use_currents:
                converged = True
                break
            if n_clip == 0:
                # linear law: one Newton step is exact unless a current clips at the result
                _interface(y0, w0, Fv, Fg, F, z, mag[H0], y, w, h)
                again = 0
                for k in range(nm):
                    raw = (mag[I0] + mag[K_H] * (h[k] - mag[H0])
                           + mag[K_V] * (a1 * y[k] - vh[k]) + mag[K_A] * (a0 * y[k] - ah[k]))
                    delta[k] = raw
                    if raw < mag[I_MIN] or raw > mag[I_MAX]:
                        again += 1
                if again == 0:
                    for k in range(nm):
                        i_new[k] = delta[k]
                    converged = True
                    break
    if not converged:
        ints[3] = 1
    # 4. checks and commit into the spare buffers
    _interface(y0, w0, Fv, Fg, F, z, mag[H0], y, w, h)
    total = 0.0
    hmin = math.inf
    kmin = 0
    for k in range(nm):
        total += F[k] + h[k]
        if h[k] < hmin:
            hmin = h[k]
            kmin = k
    ints[1] = it
    ints[2] = n_clip
    ints[4] = kmin
    if not math.isfinite(total):
        ints[0] = NONFINITE_FORCES
        return
    if hmin <= mag[H_CONTACT]:
        ints[0] = GAP_CLOSED
        return
    total = 0.0
    for i in range(nv):
        s = q1[i]
        for k in range(nm):
            s -= SvB[i, k] * F[k]
        q1[i] = s
        qdd1[i] = a0 * (s - q[i]) - a2 * qd[i] - a3 * qdd[i]
        qd1[i] = qd[i] + a6 * qdd[i] + a7 * qdd1[i]
        total += s
    # u1 = x0 + S^-1 N F: a second solve (the factors are in cache now), which costs what
    # reading a stored S^-1 N (n x 8) would and keeps the cached operator a third smaller
    first = n
    for i in range(n):
        u1[i] = 0.0
    for k in range(nm):
        for p in range(idx.shape[1]):
            if vals[k, p] != 0.0:  # (a row's unused entries: index 0, weight 0)
                u1[idx[k, p]] += vals[k, p] * F[k]
                first = min(first, idx[k, p])
    band_lu_solve(lu, kl, ku, piv, u1, first)
    for i in range(n):
        u1[i] += x0[i]
    if momentum:
        # ud1, then gp1 = (M qd_m - Vf G q_f - (1 - af) gp) / af, gpd1, gf1 = N F
        r_af = 1.0 / maf
        c_p = -(1.0 - maf) * r_af
        for i in range(n):
            ud1[i] = mb * (u1[i] - u[i]) - mg1 * ud[i]
            tM[i] = (1.0 - mam) * ud[i] + mam * ud1[i]
            tG[i] = -Vf * ((1.0 - maf) * u[i] + maf * u1[i])
            gp1[i] = c_p * gp[i]
            gf1[i] = 0.0
            total += u1[i] + ud1[i]
        parts_matvec2_add(TM, TG, runs, kl, ku, tM, tG, gp1, r_af)
        sparse_matvec2_add(crows, ccols, cvals[0], cvals[3], tM, tG, gp1, r_af)
        for i in range(n):
            gpd1[i] = mb * (gp1[i] - gp[i]) - mg1 * gpd[i]
        for k in range(nm):
            for c in range(idx.shape[1]):
                gf1[idx[k, c]] += F[k] * vals[k, c]
    else:
        for i in range(n):
            udd1[i] = a0 * (u1[i] - u[i]) - a2 * ud[i] - a3 * udd[i]
            ud1[i] = ud[i] + a6 * udd[i] + a7 * udd1[i]
            total += u1[i] + ud1[i]
    if not math.isfinite(total):
        ints[0] = NONFINITE_STATE
        return
    # 5. outputs
    for k in range(nm):
        d = mdofs[k]
        gap[k] = h[k]
        defl[k] = w[k]
        cur[k] = i_new[k]
        s = 0.0
        for p in range(riv.shape[1]):
            s += rvv[k, p] * ud1[riv[k, p]]
        for p in range(riu.shape[1]):
            s += rvu[k, p] * u1[riu[k, p]]
        gap_rate[k] = qd1[d] - s - V1 * dz[k]
        vel[k] = qd1[d]
        acc[k] = qdd1[d]
        force[k] = F[k]
    if mid_idx.shape[0] > 0:
        s = 0.0
        for p in range(mid_idx.shape[0]):
            s += mid_vals[p] * u1[mid_idx[p]]
        mid[0] = s
    ints[0] = OK
