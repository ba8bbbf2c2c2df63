"""Shared fixtures: a ROS peer, one ``study paper --quick`` run, and ROS domains given back."""

from maglev_sim_ros.ros.isolation import release_domains
import pytest


@pytest.fixture(autouse=True)
def _release_ros_domains():
    yield
    release_domains()


@pytest.fixture
def peer():
    """Yield a ROS peer on a domain of its own (``test_ros_sim.Peer``), closed afterwards."""
    from test_ros_sim import _domain_id, Peer
    p = Peer(_domain_id())
    yield p
    p.close()


@pytest.fixture(scope='session')
def paper_quick(tmp_path_factory):
    """
    Return the directory of one ``study paper --quick --jobs 2`` run, in a real process.

    Run once per session: ``cmd_paper`` calls every study through the function its own
    subcommand runs, so the per-figure tests of ``test_studies_paper.py`` and
    ``test_study_cli.py`` check their study's JSON from this run instead of each running it
    again, and the report test checks ``REPORT.md`` of the same run.
    """
    from test_study_cli import study
    out = tmp_path_factory.mktemp('paper_quick')
    proc = study('paper', '--out', str(out), '--quick', '--jobs', '2', timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ''  # no progress bar without a terminal
    return out
