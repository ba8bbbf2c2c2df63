"""
Environment for a ROS process that only talks to its own peers (tests, benchmarks).

Each run gets its own ``ROS_DOMAIN_ID`` and localhost-only discovery, so parallel runs
cannot hear each other or anything else on the network. Domain IDs come from
``domain_coordinator`` (the package ROS's own launch tests use): an ID in 1..100 is held by
binding a local port for as long as it is in use, so two test or benchmark processes on one
machine never get the same one, and no ID above 101 (whose DDS ports fall into Linux's
ephemeral range) is ever used.
"""

import contextlib
import os
import random
import sys

from .processes import interrupt  # noqa: F401 (the tests' and benchmarks' too)

_held = contextlib.ExitStack()


def held_domain() -> int:
    """
    Reserve a ``ROS_DOMAIN_ID`` (1..100) that no other process on this machine holds.

    It stays reserved until :func:`release_domains` (or the end of this process).

    Raises ``RuntimeError`` when all 100 are taken. ``domain_coordinator`` is a test
    dependency (requirements-test.txt), imported here only when a domain is asked for.
    """
    from domain_coordinator import domain_id
    start = random.randrange(100)  # parallel processes start their search apart

    def selector(counter=iter(range(start, start + 100))):
        """Return the next domain ID to try (1..100), counting on from a random start."""
        return next(counter) % 100 + 1
    return _held.enter_context(domain_id(selector))


def release_domains() -> None:
    """Give back every domain :func:`held_domain` reserved (the test fixture's teardown)."""
    _held.close()


def isolated_env(domain: int, log_dir: str | None = None) -> dict:
    """
    Return a copy of ``os.environ`` for ROS processes on ``domain``, localhost discovery.

    Also defaults the RMW (Fast DDS), the ament index (this interpreter's prefix, where the
    PyPI wheels keep it) and, if given, ``ROS_LOG_DIR``.
    """
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    if log_dir is not None:
        env.setdefault('ROS_LOG_DIR', log_dir)
    return env
