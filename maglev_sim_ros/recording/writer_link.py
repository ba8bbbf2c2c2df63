"""
The recording process's end of the writer process: start it, feed it, hear it, wait for it.

:class:`WriterLink` starts ``python -m maglev_sim_ros.recording._writer FD`` in a session
of its own (Ctrl-C reaches the recording process only), writes to its stdin without ever
blocking while recording (:meth:`WriterLink.send`), reads its status lines from its stdout
(:meth:`WriterLink.read_status`: ``error <reason>``, ``done <json>``, anything else kept
as what it last said, such as a traceback's last line) and, at the end, hands it the rest,
closes its input and waits for it to finish the file (:meth:`WriterLink.finish`). What the
bytes mean (frames) is :mod:`.recorder`'s and :mod:`._writer`'s business, not this one's.
"""

from __future__ import annotations

import fcntl
import json
import os
import select
import subprocess
import sys
import time

PIPE_SIZE = 1024 * 1024  # bytes: requested capacity of the pipe to the writer (Linux)


class WriterLink:
    """
    One writer process and its two pipes, writing the MCAP file open as ``fd``.

    The process gets its own copy of ``fd``; the caller may close its copy at once. After
    :meth:`finish` (or whenever its lines arrive): :attr:`error`, the writer's first error;
    :attr:`in_file`, the messages per topic the file holds (None until the writer said);
    :attr:`cpu_s`, the writer's CPU time (s).
    """

    def __init__(self, fd: int):
        self._proc = subprocess.Popen(
            [sys.executable, '-m', 'maglev_sim_ros.recording._writer', str(fd)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            pass_fds=(fd,), start_new_session=True)
        self._out = self._proc.stdin.fileno()
        try:
            fcntl.fcntl(self._out, fcntl.F_SETPIPE_SZ, PIPE_SIZE)
        except (AttributeError, OSError):
            pass  # the default capacity (64 KiB) works too, with a larger backlog
        os.set_blocking(self._out, False)
        os.set_blocking(self._proc.stdout.fileno(), False)
        self._status_buf = b''
        self.error = ''  # the writer's first 'error' line
        self.said = ''  # its last line that is not a status (a traceback's last)
        self.in_file = None  # topic -> messages in the file, from its 'done' line
        self.cpu_s = None  # its CPU time (s), from its 'done' line

    @property
    def pid(self) -> int:
        """Return the writer process's id (it stays a child of the recording process)."""
        return self._proc.pid

    def send(self, batch: bytearray) -> bool:
        """
        Hand the head of ``batch`` to the writer, as much as the pipe takes now.

        Never blocks; what was sent leaves ``batch`` (a bytearray drops its head without
        moving the rest). False when the writer is gone (its pipe broken): then
        :attr:`error` or :meth:`ended` says why.
        """
        try:
            self._write(batch)
        except BlockingIOError:  # the pipe is full: the rest waits for the next send
            pass
        except OSError:  # the writer is gone (EPIPE): take in what it said last
            self.read_status()
            return False
        return True

    def _write(self, data: bytearray) -> None:
        """Write ``data`` to the writer's input, dropping what is written from its head."""
        while data:
            n = os.write(self._out, data)
            del data[:n]

    def read_status(self) -> None:
        """Take in the status lines the writer has written so far (never blocks)."""
        out = self._proc.stdout
        if out.closed:
            return
        try:
            while True:
                chunk = os.read(out.fileno(), 65536)
                if not chunk:
                    break
                self._status_buf += chunk
        except (BlockingIOError, OSError):
            pass
        self._parse()

    def _parse(self) -> None:
        """Interpret the complete lines in the buffer; keep a partial last line."""
        *lines, self._status_buf = self._status_buf.split(b'\n')
        for line in lines:
            kind, _, text = line.decode('utf-8', 'replace').partition(' ')
            if kind == 'error' and not self.error:
                self.error = text
            elif kind != 'done' and line.strip():
                self.said = line.decode('utf-8', 'replace').strip()
            elif kind == 'done':
                try:
                    done = json.loads(text)
                    self.in_file = done['in_file']
                    self.cpu_s = float(done['cpu_s'])
                except (ValueError, KeyError, TypeError):
                    self.said = f'unreadable final status {text[:200]!r}'

    def ended(self) -> str:
        """Return why the file is not finished: the writer's exit code and last words."""
        code = self._proc.poll()
        why = f' ({self.said})' if self.said else ''
        return f'the writer process ended (code {code}) before finishing the file{why}'

    def finish(self, rest: bytearray | None, timeout: float) -> str:
        """
        Send ``rest`` (blocking; None: nothing), end the input, wait for the writer to finish.

        At most ``timeout`` s in all; then the writer is killed. Returns '' or why the
        writer did not finish in time; its last lines are taken in either way.
        """
        proc = self._proc
        deadline = time.monotonic() + timeout
        if rest:
            os.set_blocking(self._out, True)
            try:
                self._write(rest)
            except OSError:
                pass  # the writer is gone: its status line says why
        try:
            proc.stdin.close()
        except OSError:
            pass
        self._read_to_end(deadline)
        failure = ''
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            failure = f'the writer did not finish the file within {timeout:g} s'
        proc.stdout.close()
        return failure

    def _read_to_end(self, deadline: float) -> None:
        """Read the writer's last lines until it closes its end or ``deadline`` passes."""
        out = self._proc.stdout.fileno()
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            ready, _, _ = select.select([out], [], [], left)
            if not ready:
                continue
            try:
                chunk = os.read(out, 65536)
            except BlockingIOError:
                continue
            if not chunk:
                break
            self._status_buf += chunk
        self._status_buf += b'\n'
        self.read_status()
