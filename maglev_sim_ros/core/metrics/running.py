"""
A run's key figures kept while it runs: :func:`.kpi.run_kpis` without keeping the run.

:class:`RunningKpis` takes each sample of a run (:meth:`RunningKpis.add`: a step's outputs,
read for every magnet's ``gap`` (m) and ``current`` (A), rows of its ``per_magnet``, and
every section's ``section_acceleration`` (m/s^2), a row of its ``per_section``) and gives,
for the samples since it started or was last reset, the figures of :func:`.kpi.run_kpis`
under the same keys (:meth:`RunningKpis.result`; :meth:`RunningKpis.figures` without the
comfort indices).

Cost per sample
    Two array copies into preallocated block buffers of ``block`` samples (the outputs'
    ``per_magnet`` and ``per_section`` arrays, as they are); each full block is reduced at
    once, vectorised (the smallest gap per sample, the counts below the margin and at a
    current limit, the extremes), and so is a partial block when the figures are asked for:
    about 0.7 us a sample.
Memory: the comfort history
    The figures but the comfort indices are running extremes and counts: a few numbers,
    however long the run. The comfort indices (per section ISO 2631-1 ``a_w_m_s2`` and
    ``mtvv_m_s2``, Sperling's ``sperling_wz``: :func:`.comfort.ride_comfort`) need the
    acceleration history: it is held in a ring buffer of ``history`` samples a section
    (8 bytes each), the whole run while it is no longer, then its trailing ``history``
    samples. :meth:`RunningKpis.result` gives the indices of what the ring holds (their
    ``duration_s`` says how long that is); :meth:`RunningKpis.comfort_history` the history
    itself, or its trailing part, to evaluate elsewhere.
Equal to ``run_kpis``
    For the same samples the running figures are ``run_kpis``'s exactly (the same minima,
    maxima and counts, whatever the block boundaries); the comfort indices are equal while
    the ring holds the whole run (``samples <= history``), and are then those of
    ``run_kpis`` over the trailing ``history`` samples. Samples must be finite (the
    ``sim`` node feeds only good steps).
Contact
    A step that closes a gap is refused by the stepper (a :class:`GapClosedError`), so it
    never becomes a sample: :meth:`RunningKpis.mark_contact` says that one happened, and
    ``contact`` is then true whatever the gaps of the samples.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .comfort import ride_comfort
from .kpi import COMFORT_LIMIT, GAP_MARGIN

#: samples a block buffer holds before it is reduced
BLOCK = 512
#: the most samples a section's comfort history holds (4.8 MB a section)
MAX_HISTORY = 600_000


def history_samples(seconds: float, dt: float) -> int:
    """
    Return the samples of a comfort history of ``seconds`` s sampled every ``dt`` s.

    At least 2 (the comfort indices need two), at most :data:`MAX_HISTORY`: at ``dt`` below
    ``seconds / MAX_HISTORY`` the history is shorter than asked.
    """
    if not seconds > 0 or not math.isfinite(seconds):
        raise ValueError(f'a comfort history must be finite and > 0 s, got {seconds!r}')
    return min(MAX_HISTORY, max(2, int(round(seconds / dt))))


@functools.lru_cache(maxsize=64)
def fast_length(n: int) -> int:
    """
    Return the largest count of samples <= ``n`` (>= 1) whose FFT is fast.

    One whose prime factors are 2, 3, 5 and 7: the comfort indices of ``n`` samples with a
    large prime factor cost up to 20 times more (about 10 ms for 9973 samples here, against
    0.5 ms for 10 000).
    """
    best, p2 = 1, 1
    while p2 <= n:
        p3 = p2
        while p3 <= n:
            p5 = p3
            while p5 <= n:
                m = p5
                while m * 7 <= n:
                    m *= 7
                best = max(best, m)
                p5 *= 5
            p3 *= 3
        p2 *= 2
    return best


class RunningKpis:
    """
    Key figures of the samples added since the start or the last reset (module docstring).

    ``dt``: the time between samples (s); ``per_magnet``: the names of the rows of a
    sample's ``per_magnet`` array (``gap`` and ``current`` among them), one column a magnet,
    ``magnets`` of them; ``per_section``: the names of the rows of its ``per_section``
    (``section_acceleration`` among them), ``sections`` columns (for a step's outputs:
    :attr:`.StepOutputs.PER_MAGNET` and :attr:`.StepOutputs.PER_SECTION`, and the
    vehicle's counts); ``history``: the comfort history's length (samples, >= 2); the
    judgement as :func:`.kpi.run_kpis`'s: ``gap_margin`` and ``h_contact`` (m), ``i_min``
    and ``i_max`` (A, None: no limit), ``comfort_limit`` (m/s^2); ``block``: samples per
    block buffer.
    """

    def __init__(self, dt: float, per_magnet, magnets: int, per_section, sections: int,
                 history: int, gap_margin: float = GAP_MARGIN, h_contact: float = 0.0,
                 i_min: float | None = None, i_max: float | None = None,
                 comfort_limit: float = COMFORT_LIMIT, block: int = BLOCK):
        """Start with no sample (:meth:`reset`)."""
        if not dt > 0 or not math.isfinite(dt):
            raise ValueError(f'dt must be a finite time step > 0 s, got {dt!r}')
        if not gap_margin >= 0:
            raise ValueError(f'gap_margin must be >= 0 m, got {gap_margin!r}')
        if not (isinstance(history, int) and history >= 2):
            raise ValueError(f'history must be a whole number of samples >= 2, got {history!r}')
        if not (isinstance(block, int) and block >= 1):
            raise ValueError(f'block must be a whole number of samples >= 1, got {block!r}')
        self.dt, self.history = float(dt), history
        self.gap_margin, self.h_contact = gap_margin, h_contact
        self.i_min, self.i_max, self.comfort_limit = i_min, i_max, comfort_limit
        self._rows = tuple(per_magnet).index('gap'), tuple(per_magnet).index('current')
        self._acc_row = tuple(per_section).index('section_acceleration')
        self._block = block
        self._magnet_block = np.empty((block, len(per_magnet), magnets))
        self._section_block = np.empty((block, len(per_section), sections))
        self._ring = np.zeros((history, sections))
        self._result = None
        self._generation = 0
        self.reset()

    def reset(self) -> None:
        """Forget every sample: the figures start anew from the next one."""
        self._k = 0  # samples in the block buffers
        self._n = 0  # samples reduced
        self._head = 0  # the ring's next row
        self._held = 0  # samples in the ring
        self._min_gap = math.inf
        self._below = 0
        self._max_current = -math.inf
        self._at_limit = 0
        self._peaks = np.zeros(self._ring.shape[1])
        self._contact_marked = False
        self._generation += 1

    @property
    def samples(self) -> int:
        """Return the samples added since the start or the last reset."""
        return self._n + self._k

    @property
    def held(self) -> int:
        """Return the samples the comfort history holds now (at most ``history``)."""
        return min(self.samples, self.history)

    def add(self, out) -> None:
        """Take in one sample: the arrays ``out.per_magnet`` and ``out.per_section``."""
        k = self._k
        self._magnet_block[k] = out.per_magnet
        self._section_block[k] = out.per_section
        self._k = k = k + 1
        if k == self._block:
            self._reduce()

    def mark_contact(self) -> None:
        """Note a contact the samples do not show (a step that closed a gap; module docstring)."""
        self._contact_marked = True
        self._result = None

    def figures(self) -> dict:
        """
        Return the key figures so far but the comfort indices: :func:`.kpi.run_kpis`'s keys.

        ``sections`` holds each section's ``peak_accel_m_s2`` only. ValueError before the
        first sample.
        """
        self._reduce()
        if self._n == 0:
            raise ValueError('a run with no samples has no key figures')
        peak = float(self._peaks.max())
        return {'samples': self._n, 'dt_s': self.dt, 'min_gap_m': self._min_gap,
                'gap_margin_m': self.gap_margin,
                'time_below_gap_margin_s': float(self._below * self.dt),
                'contact': bool(self._contact_marked or self._min_gap <= self.h_contact),
                'max_current_a': self._max_current, 'currents_at_limit': self._at_limit,
                'peak_car_body_accel_m_s2': peak, 'comfort_limit_m_s2': self.comfort_limit,
                'comfort_limit_exceeded': bool(peak > self.comfort_limit),
                'sections': [{'peak_accel_m_s2': float(p)} for p in self._peaks]}

    def result(self) -> dict:
        """
        Return the key figures so far with the comfort indices of the history held.

        :func:`.kpi.run_kpis`'s dict (module docstring). Computed once for a given set of
        samples: asked again before another sample, the same dict is returned.
        """
        key = (self._generation, self.samples)
        if self._result is not None and self._result[0] == key:
            return self._result[1]
        out = self.figures()
        history = self.comfort_history()
        if len(history) >= 2:
            for j, section in enumerate(out['sections']):
                section.update(ride_comfort(history[:, j], self.dt))
        self._result = (key, out)
        return out

    def comfort_history(self, samples: int | None = None) -> np.ndarray:
        """
        Return a copy of the held acceleration history, oldest first: ``(n, sections)``.

        ``samples``: only the trailing ones, at most that many (None: all the ring holds).
        """
        self._reduce()
        n = self._held if samples is None else min(int(samples), self._held)
        ring, head = self._ring, self._head
        if n <= head:
            return ring[head - n:head].copy()
        return np.concatenate((ring[len(ring) - (n - head):], ring[:head]))

    # ------------------------------------------------------------------ per block
    def _reduce(self) -> None:
        """Fold the samples in the block buffers into the figures and the history."""
        k = self._k
        if k == 0:
            return
        (gap_row, current_row), blocks = self._rows, self._magnet_block[:k]
        gap, current = blocks[:, gap_row], blocks[:, current_row]
        acc = self._section_block[:k, self._acc_row]
        low = gap.min(axis=1)  # each sample's smallest gap
        lowest = float(low.min())
        if lowest < self._min_gap:
            self._min_gap = lowest
        self._below += int(np.count_nonzero(low < self.gap_margin))
        highest = float(current.max())
        if highest > self._max_current:
            self._max_current = highest
        if self.i_max is not None:
            at_limit = current >= self.i_max
            if self.i_min is not None:
                at_limit |= current <= self.i_min
            self._at_limit += int(np.count_nonzero(at_limit))
        elif self.i_min is not None:
            self._at_limit += int(np.count_nonzero(current <= self.i_min))
        np.maximum(self._peaks, np.abs(acc).max(axis=0), out=self._peaks)
        self._keep(acc)
        self._n += k
        self._k = 0

    def _keep(self, acc: np.ndarray) -> None:
        """Write the rows ``acc`` into the ring, after the ones it holds."""
        ring, size = self._ring, len(self._ring)
        k = len(acc)
        if k >= size:
            ring[:] = acc[k - size:]
            self._head, self._held = 0, size
            return
        head = self._head
        first = min(k, size - head)
        ring[head:head + first] = acc[:first]
        ring[:k - first] = acc[first:]
        self._head = (head + k) % size
        self._held = min(self._held + k, size)
