"""
A sensed loop stepped in a process of its own, so that its caller's work runs beside it.

One job: :class:`LoopProcess` starts ``python -m maglev_sim_ros.core.loop_process FD``,
which builds the same :class:`.sensed_loop.SensedLoop` as its caller (from a picklable
:class:`LoopSpec`) and then steps it on request. The caller hands in a step's inputs
(:meth:`LoopProcess.submit`: coil currents in A or None for the built-in law, the speed at
the step's end in m/s or None), goes on with its own work (the sim node publishes the
previous step), and takes the outputs when it needs them (:meth:`LoopProcess.collect`,
which writes them into the caller's own :class:`.step_io.StepOutputs` and stepper, its
*mirror*). The two processes run on two CPUs at once; the outputs are bit for bit those of
the same steps in one process (same code, same inputs, same start).

The exchange is one block of shared memory (``memfd``, mapped by both): the caller writes
the inputs, then the request's kind, then its sequence number; the worker waits for a new
number, steps, writes the step's status, time, position, speed and step count, then the
number as *early*, then the other outputs, then the number as *done*. The outputs go into
one of two blocks by the number's parity, so the caller may submit the next step as soon as
the early number is there (:meth:`LoopProcess.collect`'s ``then``) while it still copies
this step's outputs: the worker overlaps the caller's copying too. Both sides
wait by polling that number (a step is ~0.1 ms: a sleep or a semaphore would cost more
than the wait), giving the CPU to any other runnable thread between polls
(``sched_yield``); the worker falls back to sleeping 0.2 ms between polls after a few ms
without a request, and ends when its parent is gone. The order of the stores is what x86-64
guarantees between processes (total store order), so :func:`available` says no on other
machines.

Errors: a step the core refuses comes back as the same exception class with the same text
(:class:`.step_io.StepInputError`, :class:`.step_io.GapClosedError`,
:class:`.step_io.NonFiniteStateError`, :class:`.stepper.SimulationError`); any other as
:class:`CoreProcessError` naming it; a worker that ends or does not answer within
``timeout`` seconds raises :class:`CoreProcessError` and is not used again.
"""

from __future__ import annotations

import mmap
import os
import pickle
import platform
import subprocess
import sys
import time
from typing import NamedTuple

import numpy as np

from .step_io import GapClosedError, NonFiniteStateError, StepInputError, StepOutputs

#: request kinds
STEP, RESET, STOP = 1, 2, 3
#: reply status
OK, ERROR = 1, 2
#: the scalar outputs copied each step, in this order
SCALARS = StepOutputs.SCALARS
#: the stepper's attributes copied each step (time s, position m, speed m/s, m/s^2)
STEPPER_SCALARS = ('t', 's', 'V', 'A')

# header (int64): the request (seq, kind, use currents, speed given, want snapshot); the
# answer's seq once the step's state is written (early) and once all is (done); the error's
# length, the snapshot's field length and step, ready; then per output block (a request's
# seq modulo 2): status, steps, clipped currents, Newton iterations
_REQ, _KIND, _USE_I, _HAS_V, _WANT, _EARLY, _DONE, _ELEN, _NFIELD, _SNAP_SEQ, _READY = \
    range(11)
_STATUS, _STEPS, _CLIP, _ITER = range(4)  # offsets in a block's words
_BLOCK = (12, 16)
_N_HEADER = 24
_N_FLAT = len(StepOutputs.PER_MAGNET) * 8
_N_FIELD_MAX = 1 << 16  # mesh points of a snapshot's deflection field
_N_Q_MAX = 64  # vehicle DOFs
_N_ERR = 1 << 16  # bytes of a pickled error


def _float_layout():
    """Return the slices of the float block: inputs, two output blocks, the snapshot."""
    spans, at = {}, 0
    parts = [('currents', 8), ('speed', 1)]
    for b in (0, 1):
        parts += [(('flat', b), _N_FLAT), (('scalars', b), len(SCALARS)),
                  (('stepper', b), len(STEPPER_SCALARS))]
    parts += [('q', _N_Q_MAX), ('field_x', _N_FIELD_MAX), ('field_w', _N_FIELD_MAX)]
    for name, n in parts:
        spans[name] = slice(at, at + n)
        at += n
    return spans, at


_F, _N_FLOATS = _float_layout()
SIZE = 8 * (_N_HEADER + _N_FLOATS) + _N_ERR


class CoreProcessError(RuntimeError):
    """The core's process failed: it ended, did not answer, or raised something unexpected."""


class LoopSpec(NamedTuple):
    """
    What builds the loop: the arguments of :func:`.simulation.make_stepper` and the loop's.

    ``scenario`` (:class:`.params.Scenario`), ``travel`` (m, or None), ``kernel``,
    ``sensor``, ``actuator`` (:class:`.sensors.SensorParams`,
    :class:`.actuator.ActuatorParams`, or None for ideal ones).
    """

    scenario: object
    travel: float | None
    kernel: str
    sensor: object = None
    actuator: object = None


def available() -> tuple[bool, str]:
    """Return ``(True, '')`` where a loop process can run here, else ``(False, why)``."""
    if platform.machine().lower() not in ('x86_64', 'amd64'):
        return False, f'the shared-memory exchange needs x86-64, not {platform.machine()}'
    if not hasattr(os, 'memfd_create'):
        return False, 'no memfd_create (Linux)'
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:
        cpus = os.cpu_count() or 1
    if cpus < 2:
        return False, f'{cpus} CPU available: nothing to run beside'
    return True, ''


def _views(buf):
    """Return the header (int64) and float views of the shared block ``buf``."""
    head = np.frombuffer(buf, dtype=np.int64, count=_N_HEADER)
    flo = np.frombuffer(buf, dtype=np.float64, count=_N_FLOATS, offset=8 * _N_HEADER)
    return head, flo


def build_loop(spec: LoopSpec):
    """Return the :class:`.sensed_loop.SensedLoop` of ``spec``, its kernels loaded."""
    from .sensed_loop import SensedLoop
    from .simulation import make_stepper
    from .stepper import load_kernels
    stepper = make_stepper(spec.scenario, spec.travel, kernel=spec.kernel)
    loop = SensedLoop(stepper, spec.sensor, spec.actuator)
    load_kernels(stepper)
    return loop


_KNOWN_ERRORS = {cls.__name__: cls for cls in (StepInputError, GapClosedError,
                                               NonFiniteStateError)}


def _error_of(name: str, text: str) -> Exception:
    """Return an exception of the class ``name`` (a core step error) with ``text``."""
    from .stepper import SimulationError
    cls = _KNOWN_ERRORS.get(name) or {'SimulationError': SimulationError}.get(name)
    if cls is None:
        return CoreProcessError(f'{name}: {text}')
    exc = cls.__new__(cls)
    Exception.__init__(exc, text)
    return exc


class LoopProcess:
    """
    The caller's end of one loop process (module docstring).

    ``spec`` builds the loop there; ``timeout`` (s) bounds the start and every answer. A
    collected step goes into the caller's own outputs and stepper (its mirror: the same
    spec's, not stepped): the true outputs, time, position, speed, acceleration and step
    count.
    """

    def __init__(self, spec: LoopSpec, timeout: float = 120.0):
        ok, why = available()
        if not ok:
            raise CoreProcessError(f'no loop process here: {why}')
        self.timeout = float(timeout)
        self._fd = os.memfd_create('maglev_loop')
        os.ftruncate(self._fd, SIZE)
        self._mm = mmap.mmap(self._fd, SIZE)
        self._head, self._flo = _views(self._mm)
        self._seq = 0
        self.in_flight = False
        self.dead = ''  # why the process cannot be used any more
        self.snapshot = None  # (q, field_x, field_w) of the last step that asked for one
        try:
            self._proc = subprocess.Popen(
                [sys.executable, '-m', 'maglev_sim_ros.core.loop_process', str(self._fd)],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,  # the caller's stdout is its own
                pass_fds=(self._fd,), start_new_session=True)
        except OSError:
            self.close()  # the shared block, with no worker to stop
            raise
        try:
            self._proc.stdin.write(pickle.dumps(spec))
            self._proc.stdin.close()
        except OSError as exc:
            self._fail(f'the core process did not take its settings ({exc})')

    def wait_ready(self) -> None:
        """Wait until the worker has built its loop (CoreProcessError if it fails)."""
        self._wait(lambda: self._head[_READY] != 0, 'start')
        if self._head[_READY] < 0:
            self._fail('the core process could not build the loop: '
                       + self._error_text()[1])

    # ------------------------------------------------------------------ requests
    def submit(self, currents, speed, want_snapshot: bool = False) -> None:
        """
        Start one step: ``currents`` (8, A; None: the built-in law), ``speed`` (m/s, None).

        ``want_snapshot``: the worker also copies the vehicle displacements and the
        guideway's deflection field after the step (:attr:`snapshot`).
        """
        if self.in_flight:
            raise RuntimeError('a step is in flight: collect it first')
        f, h = self._flo, self._head
        if currents is not None:
            f[_F['currents']] = currents
        if speed is not None:
            f[_F['speed'].start] = speed
        h[_USE_I] = currents is not None
        h[_HAS_V] = speed is not None
        h[_WANT] = want_snapshot
        self._request(STEP)
        self.in_flight = True

    def collect(self, out: StepOutputs, stepper, then=None) -> StepOutputs:
        """
        Wait for the step in flight; write its outputs into ``out`` and ``stepper``.

        Returns ``out``; raises the step's error (module docstring). ``then()``, if given,
        runs as soon as the step's time, position, speed and step count are in
        ``stepper`` and before its other outputs are copied: the caller may submit the
        next step from there (the worker writes each step's outputs into the other of two
        blocks, so the next step cannot overwrite these).
        """
        seq = self._seq
        self.in_flight = False
        self._wait(lambda: self._head[_EARLY] >= seq, 'step')
        return self._take(seq, out, stepper, then)

    def discard(self) -> None:
        """Wait for a step in flight, if any, and drop its outputs and its error."""
        if self.in_flight:
            self.in_flight = False
            seq = self._seq
            self._wait(lambda: self._head[_DONE] >= seq, 'step')

    def reset(self, out: StepOutputs, stepper) -> StepOutputs:
        """Reset the loop to its start (a step in flight is dropped); outputs as collect."""
        self.discard()
        self._request(RESET)
        seq = self._seq
        self._wait(lambda: self._head[_EARLY] >= seq, 'reset')
        return self._take(seq, out, stepper, None)

    def close(self) -> None:
        """Stop the worker (a step in flight is dropped) and free the shared block."""
        proc = getattr(self, '_proc', None)
        if proc is not None and proc.poll() is None:
            self.timeout = min(self.timeout, 5.0)  # s: a worker that hangs is killed below
            try:
                self.discard()
                self._request(STOP)
                self._answer('stop')
            except CoreProcessError:
                pass  # dead or silent: killed below
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if getattr(self, '_mm', None) is not None:
            self._head = self._flo = None
            try:
                self._mm.close()
            except BufferError:  # a view still held (a traceback's frame): freed with it
                pass
            self._mm = None
            os.close(self._fd)

    # ------------------------------------------------------------------ plumbing
    def _request(self, kind: int) -> None:
        """Publish a request of ``kind`` (its inputs are written already)."""
        if self.dead:
            raise CoreProcessError(self.dead)
        self._head[_KIND] = kind
        self._seq += 1
        self._head[_REQ] = self._seq  # last: the worker reads the rest after this

    def _answer(self, what: str) -> None:
        """Wait for the whole answer to the last request; raise its error."""
        seq = self._seq
        self._wait(lambda: self._head[_DONE] >= seq, what)
        if self._head[_BLOCK[seq & 1] + _STATUS] == ERROR:
            raise _error_of(*self._error_text())

    def _wait(self, done, what: str) -> None:
        """Poll ``done()``; CoreProcessError if the worker ends or takes over ``timeout``."""
        if self.dead:
            raise CoreProcessError(self.dead)
        spins = 0
        deadline = None
        while not done():
            spins += 1
            if spins > 64:
                os.sched_yield()  # another process may need this CPU (the worker, say)
            if spins & 1023 == 0:
                if self._proc.poll() is not None:
                    self._fail(f'the core process ended during the {what} '
                               f'(exit code {self._proc.returncode})')
                now = time.monotonic()
                if deadline is None:
                    deadline = now + self.timeout
                elif now > deadline:
                    self._proc.kill()
                    self._fail(f'the core process did not answer the {what} within '
                               f'{self.timeout:g} s')

    def _fail(self, why: str) -> None:
        """Mark the process unusable and raise CoreProcessError(``why``)."""
        self.dead = why
        self.in_flight = False
        raise CoreProcessError(why)

    def _error_text(self) -> tuple[str, str]:
        """Return the worker's last error as ``(class name, text)``."""
        n = int(self._head[_ELEN])
        at = 8 * (_N_HEADER + _N_FLOATS)
        return pickle.loads(self._mm[at:at + n])

    def _take(self, seq: int, out: StepOutputs, stepper, then) -> StepOutputs:
        """Take the answer ``seq`` (its state written): raise, or copy it (see collect)."""
        b = seq & 1
        words = _BLOCK[b]
        if self._head[words + _STATUS] == ERROR:
            self._wait(lambda: self._head[_DONE] >= seq, 'step')
            raise _error_of(*self._error_text())
        f, h = self._flo, self._head
        stepper.t, stepper.s, stepper.V, stepper.A = f[_F['stepper', b]].tolist()
        stepper.n_steps = int(h[words + _STEPS])
        if then is not None:
            then()
        self._wait(lambda: self._head[_DONE] >= seq, 'step')
        out.flat[:] = f[_F['flat', b]]
        for name, v in zip(SCALARS, f[_F['scalars', b]].tolist()):
            setattr(out, name, v)
        out.currents_clipped = int(h[words + _CLIP])
        out.newton_iterations = int(h[words + _ITER])
        n = int(h[_NFIELD])
        if n and h[_SNAP_SEQ] == seq:
            nq = len(stepper.q)
            self.snapshot = (f[_F['q']][:nq].copy(), f[_F['field_x']][:n].copy(),
                             f[_F['field_w']][:n].copy())
            h[_NFIELD] = 0
        return out


# ---------------------------------------------------------------------- the worker
def _publish_state(head, flo, st, b: int) -> None:
    """Write the stepper ``st``'s time, position, speed and step count into block ``b``."""
    flo[_F['stepper', b]] = [st.t, st.s, st.V, st.A]
    head[_BLOCK[b] + _STEPS] = st.n_steps
    head[_BLOCK[b] + _STATUS] = OK


def _publish_outputs(head, flo, out, b: int) -> None:
    """Write the outputs ``out`` into block ``b``."""
    flo[_F['flat', b]] = out.flat
    flo[_F['scalars', b]] = [getattr(out, name) for name in SCALARS]
    head[_BLOCK[b] + _CLIP] = out.currents_clipped
    head[_BLOCK[b] + _ITER] = out.newton_iterations


def _publish_snapshot(head, flo, stepper, seq: int) -> None:
    """Write the vehicle displacements and the deflection field after the step ``seq``."""
    X, w = stepper.deflection_field()
    n = min(len(X), _N_FIELD_MAX)
    flo[_F['q']][:len(stepper.q)] = stepper.q
    flo[_F['field_x']][:n] = X[:n]
    flo[_F['field_w']][:n] = w[:n]
    head[_SNAP_SEQ] = seq
    head[_NFIELD] = n


def _publish_error(mm, head, exc) -> None:
    """Write ``exc`` as ``(class name, text)`` into the shared block."""
    blob = pickle.dumps((type(exc).__name__, str(exc)[:_N_ERR // 8]))
    at = 8 * (_N_HEADER + _N_FLOATS)
    mm[at:at + len(blob)] = blob
    head[_ELEN] = len(blob)


def _serve(mm, head, flo, loop, parent: int) -> None:
    """Answer requests until STOP or until the parent process is gone."""
    last = 0
    idle = 0
    while True:
        seq = int(head[_REQ])
        if seq == last:
            idle += 1
            if idle > 64:
                os.sched_yield()  # the caller may need this CPU
            if idle > 4000:  # a few ms without a request: poll gently, check the parent
                time.sleep(0.0002)
                if os.getppid() != parent:
                    return
            continue
        idle = 0
        last = seq
        kind = int(head[_KIND])
        if kind == STOP:
            head[_BLOCK[seq & 1] + _STATUS] = OK
            head[_EARLY] = head[_DONE] = seq
            return
        b = seq & 1
        try:
            if kind == STEP:
                currents = flo[_F['currents']].copy() if head[_USE_I] else None
                speed = float(flo[_F['speed'].start]) if head[_HAS_V] else None
                out = loop.step(currents, speed=speed)
            else:
                out = loop.reset()
        except Exception as exc:  # the caller raises it (module docstring)
            _publish_error(mm, head, exc)
            head[_BLOCK[b] + _STATUS] = ERROR
            head[_EARLY] = seq
            head[_DONE] = seq
            continue
        _publish_state(head, flo, loop.stepper, b)
        head[_EARLY] = seq  # the caller may submit the next step from here
        _publish_outputs(head, flo, out, b)
        if kind == STEP and head[_WANT]:
            _publish_snapshot(head, flo, loop.stepper, seq)
        head[_DONE] = seq  # last: the caller reads the outputs after this


def main(argv=None) -> int:
    """Run the worker on the shared block open as file descriptor ``argv[1]``."""
    argv = sys.argv if argv is None else argv
    parent = os.getppid()
    fd = int(argv[1])
    mm = mmap.mmap(fd, SIZE)
    head, flo = _views(mm)
    try:
        loop = build_loop(pickle.loads(sys.stdin.buffer.read()))
    except Exception as exc:  # the caller reports it
        _publish_error(mm, head, exc)
        head[_READY] = -1
        return 1
    head[_READY] = 1
    _serve(mm, head, flo, loop, parent)
    return 0


if __name__ == '__main__':
    sys.exit(main())
