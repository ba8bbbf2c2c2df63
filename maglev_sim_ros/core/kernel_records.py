"""
The records :func:`.compiled.advance` takes, and the size of its scratch.

One job: the data layout of the compiled step's arguments, each record a NamedTuple whose
fields are passed one after another (:func:`.compiled.fields`) and rebuilt inside the
kernel. The kernel's algebra is :mod:`.compiled`, which re-exports these names. SI units.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


#: 8-vectors of scratch :func:`.compiled.advance` needs beside the 8 x 8 Jacobian (see
#: :func:`work_size`)
N_WORK_VECTORS = 14
_GAPS_ROW = 8  # which of them holds the gaps


class KernelOperator(NamedTuple):
    """
    The guideway operator of one configuration as the kernel reads it.

    ``TM, TC, TK, TG``: the band parts' templates of ``M, C, K, G`` with the shared column
    ``runs`` and the corrections ``crows, ccols, cvals`` (4 rows; for the momentum scheme
    ``TC``, ``TK`` and their corrections hold ``k M + C + Vf G`` and ``K - k Vf G``);
    ``kl, ku``; ``lu, piv``: factors of the effective matrix
    (:func:`.band_kernels.band_lu_solve`), or with ``twist[0] >= 0`` factored from both
    ends, meeting at that row
    (:mod:`.twisted_band`; ``twist[0] = -1``: from the top only);
    ``Fg = N^T S^-1 N`` (m/N); ``idx, vals``: the rows under the magnets; ``riv, rvv,
    riu, rvu``: the rate rows; ``mid_idx, mid_vals``: the mid-span row (may be empty).
    """

    TM: np.ndarray
    TC: np.ndarray
    TK: np.ndarray
    TG: np.ndarray
    runs: np.ndarray
    crows: np.ndarray
    ccols: np.ndarray
    cvals: np.ndarray
    kl: int
    ku: int
    lu: np.ndarray
    piv: np.ndarray
    twist: np.ndarray
    Fg: np.ndarray
    idx: np.ndarray
    vals: np.ndarray
    riv: np.ndarray
    rvv: np.ndarray
    riu: np.ndarray
    rvu: np.ndarray
    mid_idx: np.ndarray
    mid_vals: np.ndarray


class VehicleArrays(NamedTuple):
    """
    The vehicle's arrays the kernel reads (SI).

    Its matrices ``Mv, Cv, Kv``, gravity force ``gv`` (N), effective inverse ``Sv_inv``,
    ``SvB = Sv_inv B``, ``Fv = B^T Sv_inv B`` (m/N) and the magnet DOFs ``mdofs``.
    """

    Mv: np.ndarray
    Cv: np.ndarray
    Kv: np.ndarray
    gv: np.ndarray
    Sv_inv: np.ndarray
    SvB: np.ndarray
    Fv: np.ndarray
    mdofs: np.ndarray


class Workspace(NamedTuple):
    """
    The kernel's scratch arrays, and where it reports its status.

    ``t`` (``4 n``), ``x0`` (``n``, left holding the free response, or with the twisted
    factors its eliminated form, :func:`.compiled._free_solve`), ``work``
    (:func:`work_size`), ``ints`` (``[status, iterations, clipped, unconverged, magnet of
    the smallest gap]``) and ``mid`` (1: the mid-span displacement, m).
    """

    t: np.ndarray
    x0: np.ndarray
    work: np.ndarray
    ints: np.ndarray
    mid: np.ndarray


class Outputs(NamedTuple):
    """Per-magnet outputs written on success (:class:`.stepper.StepOutputs`' rows)."""

    gap: np.ndarray
    defl: np.ndarray
    gap_rate: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    cur: np.ndarray
    force: np.ndarray


class NewtonSettings(NamedTuple):
    """
    Newton's limits and the contact gap.

    ``max_iter``, ``tol`` (N), ``affine`` (linear force law: the one-step shortcut),
    ``h_contact`` (m).
    """

    max_iter: int
    tol: float
    affine: bool
    h_contact: float


class KernelState(NamedTuple):
    """
    One state of the step (SI).

    The guideway's ``u, ud, udd`` (in the step's coordinates; ``udd`` unused by the
    momentum scheme), the vehicle's ``q, qd, qdd`` and ``gm`` (3 x ``n``: the momentum
    scheme's momentum, its rate and force vector).
    """

    u: np.ndarray
    ud: np.ndarray
    udd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    gm: np.ndarray


class StepInputs(NamedTuple):
    """
    The step's inputs.

    Irregularity ``z`` (m) and slope ``dz`` under the magnets at the step's end, the speed
    ``V1`` there and ``Vf`` at ``t_{n+af}`` (m/s), ``currents`` (A; read if
    ``use_currents``) and ``F`` (N: Newton's start, then the new forces).
    """

    z: np.ndarray
    dz: np.ndarray
    V1: float
    Vf: float
    currents: np.ndarray
    use_currents: bool
    F: np.ndarray


def gaps_of(work, n_magnets: int):
    """Return the gaps (m) the kernel found when it reported ``GAP_CLOSED`` (a view)."""
    o = n_magnets * n_magnets + _GAPS_ROW * n_magnets
    return work[o:o + n_magnets]


def work_size(n_magnets: int) -> int:
    """Length of the ``work`` array the kernel needs for ``n_magnets`` magnets."""
    return n_magnets * n_magnets + N_WORK_VECTORS * n_magnets
