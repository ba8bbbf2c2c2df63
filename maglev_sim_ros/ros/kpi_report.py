"""
The ``sim`` node's key figures: the run's KPIs in its diagnostics and its summary.

One job: keep the run's key figures and say them. :class:`KpiReport` holds a
:class:`~maglev_sim_ros.core.metrics.running.RunningKpis` judged by the run's scenario
(its ``kpi`` block: the gap margin and the comfort limit; its magnets' contact gap and
current limits, :func:`~maglev_sim_ros.core.simulation.running_kpis`), which the run
(:class:`.sim_run.SimRun`) feeds with the true outputs of the initial state and of every
good step, whatever steps the core (the node's process, fast mode's pipeline, lockstep, a
sensed loop with faults). The figures are those of the samples since the start or the
last reset (a reset starts them anew from the reset's initial state); a step that faulted
is no sample, but a contact fault makes ``contact`` true.

Diagnostics (:meth:`KpiReport.diagnostics`; floats with every digit, as ``repr`` writes
them)
    ``min_gap_m``, ``time_below_gap_margin_s`` (some gap below the scenario's
    ``kpi.gap_margin``, 3 mm by default), ``contact``, ``max_current_a``,
    ``currents_at_limit`` (samples x magnets at ``i_min`` or ``i_max``),
    ``peak_car_body_accel_m_s2`` and ``comfort_limit_exceeded`` (against
    ``kpi.comfort_limit``, 0.6 m/s^2 by default): exact at each message. Ride comfort per
    section (``<section>/peak_accel_m_s2``, ``<section>/a_w_m_s2``, ``<section>/mtvv_m_s2``,
    ``<section>/sperling_wz``, sections named ``section_1`` ... front first) and the worst
    section's (``max_a_w_m_s2``, ``max_mtvv_m_s2``, ``max_sperling_wz``), over
    ``comfort_duration_s`` s of sim time ending at ``comfort_window_end_s`` (s, sim time;
    ``nan`` until a first window is evaluated).
Ride comfort while the run goes on, and at its end
    An evaluation costs about 50 ns per sample and section (0.5 ms for 10 s at 1 kHz; up to
    20 times more for a count of samples with a large prime factor), more than a step's
    slack in realtime if it were done all at once; so each periodic diagnostics message
    takes a copy of the trailing ``comfort_window`` s (the whole run while it is shorter),
    its count of samples rounded down to one whose FFT is fast
    (:func:`~maglev_sim_ros.core.metrics.running.fast_length`: at most a few per cent
    fewer), and :meth:`KpiReport.advance` (the node's housekeeping, every 50 ms of wall
    time) evaluates one section of it a visit: the messages after carry it once every
    section is done. The final diagnostics (when the loop ends) and the summary's ``kpis``
    (:meth:`KpiReport.summary`, :func:`~maglev_sim_ros.core.metrics.kpi.run_kpis`'s dict)
    evaluate the whole comfort history: the run since the start or the last reset while it
    is no longer than ``comfort_history`` s, else its trailing ``comfort_history`` s.
"""

from __future__ import annotations

import collections
import math

from ..core.metrics.comfort import ride_comfort
from ..core.metrics.running import fast_length, history_samples
from ..core.simulation import running_kpis

#: the comfort indices of a section, as :func:`.comfort.ride_comfort` names them
COMFORT_KEYS = ('a_w_m_s2', 'mtvv_m_s2', 'sperling_wz')
NAN = repr(math.nan)


class KpiReport:
    """
    The run's key figures for the node's diagnostics and summary (module docstring).

    ``settings``: the run's :class:`.params.SimSettings` (its scenario, its
    ``comfort_history``); :attr:`tracker` is fed by the run (``tracker.add(out)``).
    """

    def __init__(self, settings):
        """Keep no sample yet."""
        scenario = settings.scenario
        self.tracker = running_kpis(scenario, settings.comfort_history)
        self.dt = scenario.simulation.dt
        self.section_names = scenario.vehicle.layout.section_names
        self._live = None  # (end time s, duration s, every section's indices): the last done
        self._forget_window()

    def restart(self, out) -> None:
        """Start the figures anew from ``out``, a reset's initial state."""
        self.tracker.reset()
        self.tracker.add(out)
        self._live = None
        self._forget_window()

    def contact(self) -> None:
        """Note a contact fault (its step is no sample)."""
        self.tracker.mark_contact()

    def advance(self) -> None:
        """Evaluate one more section of the window being evaluated, if any (housekeeping)."""
        if not self._pending:
            return
        j = self._pending.pop(0)
        window = self._window[:, j]
        self._indices[j] = ride_comfort(window, self.dt) if len(window) >= 2 else {}
        if not self._pending:
            self._live = (self._window_end, len(window) * self.dt, self._indices)
            self._forget_window()

    def diagnostics(self, t: float, window: float, final: bool = False) -> dict:
        """
        Return the diagnostics' key figures at sim time ``t`` (s), as strings (module docstring).

        ``final``: the last message of the run, with the whole history's comfort; otherwise
        the last evaluated window's, and the trailing ``window`` s are taken for the next
        evaluation.
        """
        if final:
            fig = self.tracker.result()
            sections = fig['sections']
            end, duration = t, sections[0].get('duration_s', math.nan)
        else:
            fig = self.tracker.figures()
            end, duration, sections = self._live or (math.nan, math.nan, [{}] * len(
                self.section_names))
            if not self._pending and self.tracker.samples >= 2:
                self._take_window(t, window)
        values = collections.OrderedDict(
            min_gap_m=repr(fig['min_gap_m']),
            time_below_gap_margin_s=repr(fig['time_below_gap_margin_s']),
            contact=fig['contact'], max_current_a=repr(fig['max_current_a']),
            currents_at_limit=fig['currents_at_limit'],
            peak_car_body_accel_m_s2=repr(fig['peak_car_body_accel_m_s2']),
            comfort_limit_exceeded=fig['comfort_limit_exceeded'],
            comfort_window_end_s=repr(end), comfort_duration_s=repr(duration))
        for key in COMFORT_KEYS:
            known = [s[key] for s in sections if key in s]
            values[f'max_{key}'] = repr(max(known)) if known else NAN
        for name, peak, s in zip(self.section_names, fig['sections'], sections):
            values[f'{name}/peak_accel_m_s2'] = repr(peak['peak_accel_m_s2'])
            for key in COMFORT_KEYS:
                values[f'{name}/{key}'] = repr(s[key]) if key in s else NAN
        return values

    def summary(self) -> dict:
        """Return the run's key figures: :func:`.kpi.run_kpis`'s dict (module docstring)."""
        return self.tracker.result()

    def _take_window(self, t: float, window: float) -> None:
        """Take the trailing ``window`` s (ending at sim time ``t``) for evaluation."""
        n = fast_length(min(history_samples(window, self.dt), self.tracker.held))
        self._window = self.tracker.comfort_history(n)
        self._window_end = t
        self._indices = [{} for _ in self.section_names]
        self._pending = list(range(len(self.section_names)))

    def _forget_window(self) -> None:
        """Drop the window being evaluated (none is)."""
        self._window = self._window_end = self._indices = None
        self._pending = []
