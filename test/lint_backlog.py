"""
The files the ament linters do not check yet, and what the linter tests share.

``test_flake8.py`` and ``test_pep257.py`` run ament_flake8 and ament_pep257 over the
package as ROS reviewers do; the files below still have findings (about 1 200 of
ament_pep257 when the list was made, most of them docstring layout: the summary on the
line after the opening quotes, a one-line summary, the imperative mood; and import order,
quotes and builtins for ament_flake8) and are left out until they are fixed. A file
fixed comes off the list; nothing is added to it.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

NOT_YET_CLEAN = (
    # maglev_sim_ros/core/
    # (these came with the stepper's redesign, written before the linters ran)
    'maglev_sim_ros/core/backend_numba.py', 'maglev_sim_ros/core/backend_numpy.py',
    'maglev_sim_ros/core/operators.py', 'maglev_sim_ros/core/compiled.py',
    'maglev_sim_ros/core/mem_patch.py',
    'maglev_sim_ros/core/stepper.py',
    # test/
    'test/test_compiled.py', 'test/test_stepper.py',
)


def excluded() -> list:
    """Return the listed files as paths relative to the repository root."""
    return list(NOT_YET_CLEAN)
