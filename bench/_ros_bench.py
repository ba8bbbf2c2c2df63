"""Shared helpers of the ROS benchmarks: run the installed executables on a private domain."""

import json
import os
from pathlib import Path
import subprocess
import sys

from maglev_sim_ros.ros.isolation import held_domain, interrupt, isolated_env

BIN = Path(sys.executable).parent


def env(domain):
    return isolated_env(domain, str(Path(__file__).resolve().parents[1] / 'log' / 'ros'))


def domain():
    """Reserve a domain no other process holds, for the rest of this benchmark."""
    return held_domain()


def run_sim(params, domain_id, helpers=(), timeout=600):
    """
    Run ``sim`` with ``params`` (dict) beside ``helpers`` (argv lists); its summary dict.

    ``BENCH_KERNEL`` (environment) sets the ``kernel`` parameter: ``numpy`` measures the
    NumPy path beside the compiled one. ``BENCH_PIPELINE`` sets ``pipeline``: ``never``
    measures fast mode with the core in the node's process.
    """
    for var, name in (('BENCH_KERNEL', 'kernel'), ('BENCH_PIPELINE', 'pipeline')):
        if os.environ.get(var):
            params = {**params, name: os.environ[var]}
    e = env(domain_id)
    procs = [subprocess.Popen([str(BIN / h[0]), *h[1:]], env=e, stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for h in helpers]
    try:
        args = [str(BIN / 'sim'), '--ros-args']
        for k, v in params.items():
            args += ['-p', f'{k}:={v}']
        proc = subprocess.run(args, env=e, stdin=subprocess.DEVNULL, capture_output=True,
                              text=True, timeout=timeout)
        if proc.returncode != 0:
            raise SystemExit(f'sim failed: {proc.stderr[-2000:]}')
        for line in proc.stdout.splitlines():
            if line.startswith('maglev_sim: summary '):
                return json.loads(line[len('maglev_sim: summary '):])
        raise SystemExit('sim printed no summary')
    finally:
        for p in procs:
            interrupt(p, 5.0)
            p.stderr.close()
