"""
Run ament_flake8 as an ament_python package's test does (ROS reviewers' configuration).

The configuration is ament_flake8's own (99 columns, single quotes, Google import order,
flake8-builtins, -comprehensions, -docstrings), not this repository's ``setup.cfg``. Every
file is checked: the backlog of files left out while their findings were fixed is cleared.
"""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    monkeypatch.chdir(ROOT)
    rc, errors = main_with_errors(argv=[])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
