"""Ending a child process as Ctrl-C would: the tests', the benchmarks' and ``study margins``'."""

import signal
import subprocess


def interrupt(proc: subprocess.Popen, timeout: float) -> None:
    """
    End ``proc`` as Ctrl-C would (SIGINT).

    It is killed if it is still there after ``timeout`` s; a process that has already
    exited is left alone.
    """
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
