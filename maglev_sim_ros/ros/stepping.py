"""
The ``sim`` node's stepping interface, and its implementation in the node's own process.

One job: make the run's steps on the core. The node holds one stepping object and calls

- ``step(currents, speed) -> (outputs, gaps, fault)``: one step on ``currents`` (A, or V
  with voltage coils; None: the built-in law); ``speed()`` is the run's rule for the speed
  at the end of a step (:meth:`.SimRun.next_speed`, m/s or None), called for each step
  the implementation starts; the result is :meth:`.SimRun.checked`'s: the true outputs,
  their gap extremes (m) and None, or ``(None, NO_GAPS, Fault)``. What a good step or a
  fault then means is the run's and the node's, never the stepping's;
- ``reset()``: the core back to its static equilibrium; the true outputs;
- ``scene_source()``: what the scene is drawn from now (:func:`.scene.snapshot` reads it),
  or None until it comes (it is then asked for);
- ``start()`` before step 0 and ``close()`` at the end;
- ``pipelined`` (the core steps in a process of its own), ``gone`` (that process can no
  longer be used: the node steps in its own process from then on, from the static
  equilibrium), ``note`` (why the pipeline is off) and ``status`` (the diagnostics' and the
  summary's ``pipeline``: ``on``, or ``off (<note>)``).

Two implementations: :class:`LocalStepping` here (the core in the node's process, what
every mode but fast does) and :class:`.sim_pipeline.PipelinedStepping` (fast mode's core
in a process of its own, one step ahead); :func:`.sim_pipeline.start_stepping` chooses.
"""

from __future__ import annotations


class LocalStepping:
    """
    The core stepped in the node's process: its sensed loop (:class:`.SensedLoop`).

    ``check``: the run's :meth:`.SimRun.checked`; ``note``: why the pipeline is off.
    """

    pipelined = False
    gone = False

    def __init__(self, loop, check, note: str = ''):
        """Step ``loop``, each step through ``check``."""
        self._loop = loop
        self._make = loop.step
        self._check = check
        self.note = note

    @property
    def status(self) -> str:
        """Return ``off (<why>)``: the core steps in the node's process."""
        return f'off ({self.note})'

    def start(self) -> None:
        """Nothing to wait for: the core is here."""

    def step(self, currents, speed):
        """Make one step on ``currents`` at the speed ``speed()`` gives (module docstring)."""
        return self._check(self._make, currents, speed())

    def reset(self):
        """Reset the loop to the static equilibrium; return the true outputs."""
        return self._loop.reset()

    def scene_source(self):
        """Return the stepper: the scene is drawn from its state now."""
        return self._loop.stepper

    def close(self) -> None:
        """Nothing to stop."""
