"""
One magnet of the vehicle, linearised, under the paper's law with latency and a lag.

The latency is the sensors', the lag the coil current's: the stability test
``study latency`` checks the simulator against.

Model (SI, displacements down +, :mod:`.conventions`)
    Three masses in a chain, one magnet's share of the vehicle (:mod:`.model`, ``n``
    magnets, ``n_b`` on a bogie): the magnet ``m_m`` on the primary spring ``k_p, c_p`` to
    its share of a bogie ``m_b / n_b``, which carries its share of the car body ``m_c / n``
    on one secondary spring ``k_s, c_s`` (each magnet has its own ``k_p`` and ``k_s`` in the
    18-DOF vehicle). The guideway is rigid and smooth, so
    the gap change is the magnet's displacement, ``dh = y_m``. The magnet force is Eq. 5,
    ``F = F_e0 + C_i di - C_h dh``, pulling the magnet up (``-F`` down).
Loop (the discrete time of the simulator, :mod:`.sensed_loop`)
    The law ``u = k_h y_m + k_v y_m' + k_a y_m''`` of the reading ``d`` steps old
    (latency ``L = d dt``) is the current command ``c_{n+1} = u_{n+1-d}``; the current
    ``di_{n+1} = a di_n + (1 - a) c_{n+1}`` with ``a = exp(-dt / tau)`` (0 for ``tau`` = 0:
    the ideal coil); the mechanics by Newmark's average acceleration with the force at
    ``t_{n+1}`` (the stepper's given-current path). The step is a linear map of the state
    ``(y, y', y'' of the three masses, di, the last d law values)``: the loop is stable when
    its spectral radius is below 1. :func:`critical_latency` scans ``d`` for the first
    unstable latency, :func:`gain_margins` bisects the factor ``g`` on the law
    (``u -> g u``: a controller's gain error, ``study margins``) for the edges of the
    stable range around 1. As ``dt -> 0`` the test becomes the continuous-time one (exact delay,
    no Pade approximant needed); :func:`critical_latency` at a small ``dt`` gives it.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import Scenario
from ..vehicle.magnet import MagnetModel


def chain_matrices(scenario: Scenario):
    """
    Return ``M, C, K`` of one magnet's chain, and ``C_i`` (N/A).

    ``M, C, K``: 3 x 3 (car share, half bogie, magnet; kg, N s/m, N/m), with the magnet
    force's ``-C_h`` on the magnet.
    """
    v = scenario.vehicle
    mg = MagnetModel(scenario.magnet, v)
    lay = v.layout
    car, bogie = v.m_c / lay.section_magnets, v.m_b / lay.bogie_magnets  # one section's
    M = np.diag([car, bogie, v.m_m])
    if not lay.has_bogies:  # bogies lumped onto the magnets; springs in series
        M = np.diag([car, 1e-9, v.m_m + bogie])
    K = np.zeros((3, 3))
    C = np.zeros((3, 3))
    for (i, j), k, c in (((0, 1), v.k_s, v.c_s), ((1, 2), v.k_p, v.c_p)):
        for A, val in ((K, k), (C, c)):
            A[i, i] += val
            A[j, j] += val
            A[i, j] -= val
            A[j, i] -= val
    K[2, 2] -= mg.C_h  # F = ... - C_h dh pulls the magnet up less as the gap opens
    return M, C, K, mg.C_i


def step_matrix(scenario: Scenario, dt: float, latency_steps: int, tau: float,
                gain: float = 1.0):
    """
    Return the loop's one-step map (module docstring), a square array.

    ``tau`` in s (0: ideal coil), ``latency_steps`` >= 1, ``gain`` the factor on the law.
    """
    if latency_steps < 1:
        raise ValueError('latency_steps: must be >= 1 (the law acts on a reading known '
                         'before the step)')
    M, C, K, C_i = chain_matrices(scenario)
    p = scenario.magnet
    law = np.zeros(9)
    law[[2, 5, 8]] = (gain * p.k_h, gain * p.k_v, gain * p.k_a)  # on y_m, y_m', y_m''
    a = math.exp(-dt / tau) if tau > 0.0 else 0.0
    d = int(latency_steps)
    n = 9 + 1 + d  # y, y', y'' (3 each), di, u_n .. u_{n-d+1}
    # Newmark (beta 1/4, gamma 1/2): (K + 4/dt^2 M + 2/dt C) y1 = f1 + M(...) + C(...)
    a0, a1 = 4.0 / dt ** 2, 2.0 / dt
    S_inv = np.linalg.inv(K + a0 * M + a1 * C)
    b = np.array([0.0, 0.0, -C_i])  # force of di on the chain (down +)
    # y1 = S^-1 [b di1 + M(a0 y + 4/dt y' + y'') + C(a1 y + y')]
    Hy = S_inv @ (a0 * M + a1 * C)
    Hv = S_inv @ (4.0 / dt * M + C)
    Ha = S_inv @ M
    T = np.zeros((n, n))
    # di1 = a di + (1 - a) u_{n+1-d}: the oldest buffered law value
    row_i = np.zeros(n)
    row_i[9] = a
    row_i[10 + d - 1] += 1.0 - a
    y1 = np.zeros((3, n))
    y1[:, 0:3], y1[:, 3:6], y1[:, 6:9] = Hy, Hv, Ha
    y1 += np.outer(S_inv @ b, row_i)
    acc1 = a0 * (y1 - _sel(n, 0)) - 4.0 / dt * _sel(n, 3) - _sel(n, 6)
    vel1 = _sel(n, 3) + 0.5 * dt * (_sel(n, 6) + acc1)
    T[0:3], T[3:6], T[6:9], T[9] = y1, vel1, acc1, row_i
    T[10] = law[0:3] @ T[0:3] + law[3:6] @ T[3:6] + law[6:9] @ T[6:9]  # u_{n+1}
    for k in range(1, d):
        T[10 + k, 10 + k - 1] = 1.0
    return T


def _sel(n, start):
    """Rows picking state entries ``start .. start + 2`` (3 x n)."""
    E = np.zeros((3, n))
    E[:, start:start + 3] = np.eye(3)
    return E


def spectral_radius(scenario: Scenario, dt: float, latency_steps: int, tau: float,
                    gain: float = 1.0) -> float:
    """Largest eigenvalue magnitude of :func:`step_matrix`: the loop is stable below 1."""
    return float(np.abs(np.linalg.eigvals(step_matrix(scenario, dt, latency_steps,
                                                      tau, gain))).max())


def critical_latency(scenario: Scenario, dt: float, tau: float,
                     max_latency: float = 0.02) -> float:
    """
    Return the smallest latency at which the linear loop is unstable (spectral radius > 1).

    The latency is in s, a whole number of steps ``dt``, at least one; ``inf`` if the loop
    is stable up to ``max_latency`` (s).
    """
    for d in range(1, int(round(max_latency / dt)) + 1):
        if spectral_radius(scenario, dt, d, tau) > 1.0 + 1e-9:
            return d * dt
    return math.inf


def gain_margins(scenario: Scenario, dt: float, latency_steps: int, tau: float,
                 rel_tol: float = 1e-4, top: float = 1e3) -> tuple:
    """
    Return ``(g_low, g_high)``: the edges of the stable range of the law's factor around 1.

    The loop (:func:`step_matrix` with ``latency_steps`` and ``tau`` s) is stable for
    ``g_low < g < g_high``, each edge bisected to ``rel_tol``; ``g_high`` is ``inf`` when
    stable up to ``top``, ``g_low`` 0 when stable down to 0. ``(nan, nan)`` when the loop is
    unstable at ``g = 1`` (no margin).
    """
    def stable(g):
        return spectral_radius(scenario, dt, latency_steps, tau, g) <= 1.0 + 1e-9

    if not stable(1.0):
        return math.nan, math.nan
    edges = []
    for far in (0.0, top):
        if stable(far):
            edges.append(math.inf if far else 0.0)
            continue
        good, bad = 1.0, far
        while abs(bad - good) > rel_tol * good:
            mid = 0.5 * (good + bad)
            good, bad = (mid, bad) if stable(mid) else (good, mid)
        edges.append(bad)
    return edges[0], edges[1]
