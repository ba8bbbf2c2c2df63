"""
The writer process of :class:`.recorder.Recorder`: frames on stdin, an MCAP file out.

``python -m maglev_sim_ros.recording._writer FD`` writes to the open file descriptor FD.
Its input is a stream of frames (:data:`.recorder.FRAME` headers, each followed by its
payload): the settings first, then channels, metadata records and messages. Its output is
status lines on stdout: ``error <reason>`` once if writing fails, and ``done <json>`` at
the end: ``in_file``, the messages per topic that the file holds, and ``cpu_s``, the CPU
time the writer took (s).

It ignores SIGINT and SIGTERM (it runs in its own session anyway): it ends when its input
ends, which is also what happens when the recording process dies, and then finishes the
file. See the recorder's docstring for the flush policy. After a read that found less than
``READ_BURST`` bytes it sleeps ``NAP`` s, so that it reads in bursts and the recording
process's writes to the pipe wake nobody.
"""

from __future__ import annotations

import json
import os
import resource
import select
import signal
import sys
import time

from mcap.writer import CompressionType, Writer

from .recorder import CHANNEL, FLUSH, FRAME, IDLE_FLUSH, MESSAGE, METADATA, START

READ_BURST = 256 * 1024  # a read this large is followed by another at once
NAP = 0.02  # s to sleep after a smaller read (the pipe holds 1 MiB, ~50 ms at 10x)
_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}


class _File:
    """
    The stream the ``mcap`` writer writes to.

    Buffered here, written out with ``os.write`` at :meth:`flush`, so that the offset of the last
    complete write-out is known, and a failed one can be cut back to it.
    """

    def __init__(self, fd: int):
        self.fd = fd
        self.buf = bytearray()
        self.on_disk = 0  # bytes written out so far

    def write(self, data) -> int:
        self.buf += data
        return len(data)

    def tell(self) -> int:
        return self.on_disk + len(self.buf)

    def flush(self) -> None:
        buf = self.buf
        while buf:
            n = os.write(self.fd, buf)
            self.on_disk += n
            del buf[:n]


class _Session:
    """
    One recording.

    The frames read from the recorder's pipe, turned into the ``mcap`` writer's calls on the output
    file.
    """

    def __init__(self, fd: int):
        self.file = _File(fd)
        self.writer = None
        self.settings = {}
        self.schemas = {}  # schema name -> id
        self.channels = {}  # recorder's channel id -> (mcap channel id, topic)
        self.in_file = {}  # topic -> messages in the file (written out)
        self.pending = {}  # topic -> messages added since the last write-out
        self.good = 0  # file offset after the last complete write-out
        self.flushed_stamp = None
        self.last_stamp = None
        self.failed = ''

    # -- input
    def handle(self, kind: bytes, cid: int, t1: int, t2: int, payload) -> None:
        if kind == MESSAGE:
            mcap_id, topic = self.channels[cid]
            self.writer.add_message(mcap_id, t1, bytes(payload), t2)
            self.pending[topic] = self.pending.get(topic, 0) + 1
            self.last_stamp = t1
            if self.flushed_stamp is None:
                self.flushed_stamp = t1
            if self.file.buf or t1 - self.flushed_stamp >= self.settings['flush_period_ns']:
                self.write_out()  # mcap ended a chunk (chunk_size), or it is time to
        elif kind == CHANNEL:
            c = json.loads(bytes(payload))
            sid = self.schemas.get(c['schema_name'])
            if sid is None:
                sid = self.writer.register_schema(c['schema_name'], c['schema_encoding'],
                                                  c['schema'].encode())
                self.schemas[c['schema_name']] = sid
            mcap_id = self.writer.register_channel(c['topic'], c['message_encoding'], sid,
                                                   c['metadata'])
            self.channels[cid] = (mcap_id, c['topic'])
            self.in_file.setdefault(c['topic'], 0)
        elif kind == METADATA:
            d = json.loads(bytes(payload))
            self.writer.add_metadata(d['name'], d['data'])
            self.write_out()
        elif kind == FLUSH:
            self.write_out()
        elif kind == START:
            self.settings = s = json.loads(bytes(payload))
            self.writer = Writer(self.file, chunk_size=s['chunk_size'],
                                 compression=_COMPRESSION[s['compression']])
            self.writer.start(s['profile'], s['library'])
            self.write_out()

    # -- output
    def write_out(self) -> None:
        """End the chunk in progress and write everything buffered to the file."""
        self.writer.flush()  # ends the chunk, then calls _File.flush
        self.good = self.file.on_disk
        for topic, n in self.pending.items():
            self.in_file[topic] = self.in_file.get(topic, 0) + n
        self.pending = {}
        self.flushed_stamp = self.last_stamp

    def fail(self, exc: BaseException) -> None:
        if self.failed:
            return
        try:
            os.ftruncate(self.file.fd, self.good)  # cut a partly written record away
        except OSError:
            pass
        n = sum(self.in_file.values())
        at = '' if self.flushed_stamp is None else f' up to {self.flushed_stamp * 1e-9:.3f} s'
        what = getattr(exc, 'strerror', None) or str(exc) or type(exc).__name__
        code = f'[Errno {exc.errno}] ' if getattr(exc, 'errno', None) else ''
        self.failed = (f'write error: {code}{what}; the file keeps {n} messages{at} '
                       f'({self.good} bytes)')
        print(f'error {self.failed}', flush=True)

    def finish(self) -> None:
        self.writer.finish()
        self.file.flush()
        for topic, n in self.pending.items():
            self.in_file[topic] = self.in_file.get(topic, 0) + n
        self.pending = {}


def _frames(fd: int, session: _Session, idle: float):
    """
    Read frames from ``fd`` until it ends.

    Between bursts, after ``idle`` s without input, write out what is buffered.
    """
    buf = bytearray()
    head = FRAME.size
    poller = select.poll()
    poller.register(fd, select.POLLIN | select.POLLHUP)
    while True:
        if session.writer is not None and session.pending and not session.failed:
            if not poller.poll(idle * 1e3):
                try:
                    session.write_out()
                except Exception as exc:
                    session.fail(exc)
                continue
        chunk = os.read(fd, 1 << 20)
        if not chunk:
            return
        if len(chunk) < READ_BURST:
            # let input gather in the pipe: a writer that waits on the pipe is woken by
            # every write of the recording process and, on a busy machine, preempts it
            # there (measured: 0.5 ms per 64 KiB write instead of 0.05 ms)
            time.sleep(NAP)
        buf += chunk
        at = 0
        while len(buf) - at >= head:
            kind, cid, t1, t2, size = FRAME.unpack_from(buf, at)
            if len(buf) - at - head < size:
                break
            if not session.failed:
                payload = memoryview(buf)[at + head:at + head + size]
                try:
                    session.handle(kind, cid, t1, t2, payload)
                except Exception as exc:
                    session.fail(exc)
                finally:
                    payload.release()
            at += head + size
        del buf[:at]


def keep_to_one_cpu() -> None:
    """
    Run this process on one CPU only: the last the recording process may use, if two or more.

    The writer works in bursts (parsing, compressing, writing a chunk). Left free, the
    kernel ran a burst on whichever core was free at that moment, often the one where the
    ``sim`` node's step loop was about to wake from its sleep to the next deadline: in 5 s
    of realtime at 1 kHz on this project's 2-core machine, 61 wake-ups came more than 1 ms
    late and 127 steps missed their deadline, against 7 and 11 with the writer kept to one
    CPU (the loop then wakes on the other). Where only one CPU is allowed, nothing changes.
    """
    try:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) >= 2:
            os.sched_setaffinity(0, {cpus[-1]})
    except (AttributeError, OSError):  # not Linux, or not allowed: run anywhere
        pass


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    keep_to_one_cpu()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    if hasattr(signal, 'SIGXFSZ'):  # over a file size limit: EFBIG, not death
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    session = _Session(int(argv[0]))
    try:
        _frames(sys.stdin.fileno(), session, IDLE_FLUSH)
    except Exception as exc:  # a broken stream: keep what was written
        session.fail(exc)
    if session.writer is not None and not session.failed:
        try:
            session.finish()
        except Exception as exc:
            session.fail(exc)
    try:
        os.close(session.file.fd)
    except OSError:
        pass
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print('done ' + json.dumps({'in_file': session.in_file,
                                'cpu_s': usage.ru_utime + usage.ru_stime}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
