"""
Guideway defects: a span's end out of level, a settled bearing; added to the irregularity.

The girders are rigid bodies on their bearings for these shapes: a defect displaces them
without bending them (a geometric fault of the line, not a load; the rotational springs
between spans, ``guideway.k_c``, carry no moment from it). Spans are counted from the line's
origin, span ``k`` (from 1) covering ``X`` in ``[(k - 1) L, k L]`` (m; the supports at
``j L``, :mod:`.fem`). The displacement ``z`` (m) is added to the guideway's irregularity,
with its sign (:mod:`.irregularity`): positive ``z`` narrows the magnets' gap, which is
the stator moving down towards the magnets.

``joint_step``
    The downstream end of span ``k`` (``X = k L``, the end the train reaches last) raised
    by ``value`` (m; negative: lowered), the upstream end in place: the girder tilts,
    ``z = -value (X - (k - 1) L) / L`` over the span, 0 elsewhere. The next span starts
    level, so the gap jumps by ``value`` at the joint (opens for a raised end): within one
    step of the simulation, as the magnet crosses the joint (the slope ``dz_dX`` is the
    girder's, the jump itself has no rate).
``bearing_settlement``
    The support at ``X = k L`` (under the downstream end of span ``k`` and the upstream end
    of span ``k + 1``) lowered by ``value`` (m; negative: raised): both girders tilt,
    ``z = value (1 - |X - k L| / L)`` for ``|X - k L| < L``; continuous, with a kink at the
    support.

:class:`GuidewayDefects` holds any number of defects, each switched on and off by its key
(:mod:`..sensing.faults` schedules them); with none on it returns the underlying profile's
values themselves.
"""

from __future__ import annotations

import numpy as np

from .irregularity import Irregularity

#: the defect kinds
KINDS = ('joint_step', 'bearing_settlement')


class GuidewayDefects(Irregularity):
    """The irregularity ``base`` with the defects switched on (module docstring)."""

    def __init__(self, base: Irregularity, span_length: float):
        self.base = base
        self.L = float(span_length)  # m
        self.period = np.inf
        self._on = {}  # key -> (kind, span, value)

    @property
    def kind(self) -> str:
        """Return the base's kind while no defect is on (``none``: not evaluated), else defects."""
        return 'defects' if self._on else self.base.kind

    def switch(self, key, kind: str, span: int, value: float, on: bool) -> None:
        """Switch the defect ``key`` (``kind`` on span ``span``, ``value`` m) on or off."""
        if kind not in KINDS:
            raise ValueError(f'guideway defect: kind must be one of {", ".join(KINDS)}, '
                             f'got {kind!r}')
        if on:
            self._on[key] = (kind, int(span), float(value))
        else:
            self._on.pop(key, None)

    def clear(self) -> None:
        """Switch every defect off."""
        self._on.clear()

    @property
    def active(self) -> int:
        """Return how many defects are on."""
        return len(self._on)

    def _shapes(self, X, slope: bool):
        X = np.asarray(X, dtype=float)
        out = np.zeros(X.shape)
        L = self.L
        for kind, k, value in self._on.values():
            if kind == 'joint_step':
                u = X - (k - 1) * L
                inside = (u >= 0.0) & (u < L)
                out -= np.where(inside, value / L if slope else value * u / L, 0.0)
            else:
                u = X - k * L
                inside = np.abs(u) < L
                shape = -np.sign(u) / L if slope else 1.0 - np.abs(u) / L
                out += np.where(inside, value * shape, 0.0)
        return out

    def z(self, X):
        """Return the profile ``z`` (m) at ``X`` (m)."""
        if not self._on:
            return self.base.z(X)
        return self.base.z(X) + self._shapes(X, False)

    def dz_dX(self, X):
        """Return the profile's slope (m/m) at ``X`` (m)."""
        if not self._on:
            return self.base.dz_dX(X)
        return self.base.dz_dX(X) + self._shapes(X, True)
