"""
The package's code stays in parts a reader can take in (issue 12).

No module over 600 lines, no class over 300, no function over 80, a docstring on every
module and class saying its one job, and in the ROS glue (``ros/``) on every function too
(the limits are :mod:`code_shape`'s). No module is excepted: a part that grows past a
limit is split by its jobs, not let through.
"""

from pathlib import Path

from code_shape import FUNCTION_LINES, shape_findings

PACKAGE = Path(__file__).resolve().parents[1] / 'maglev_sim_ros'


def _findings():
    """(path relative to the package, finding) for every module of the package."""
    for path in sorted(PACKAGE.rglob('*.py')):
        rel = path.relative_to(PACKAGE).as_posix()
        for finding in shape_findings(path, function_docstrings=rel.startswith('ros/')):
            yield rel, finding


def test_modules_classes_and_functions_stay_within_their_limits():
    found = [f'{rel}: {finding}' for rel, finding in _findings()]
    assert not found, f'over the limits (or without a docstring): {found}'


def test_the_check_sees_a_function_that_is_too_long_and_one_without_a_docstring(tmp_path):
    body = '\n'.join(f'    x{i} = {i}' for i in range(FUNCTION_LINES))
    src = tmp_path / 'long.py'
    src.write_text(f'"""A module."""\n\n\ndef f():\n{body}\n')
    assert shape_findings(src) == [f'long.py: function f has {FUNCTION_LINES + 1} lines']
    with_docstrings = shape_findings(src, function_docstrings=True)
    assert with_docstrings[-1] == 'long.py: function f has no docstring'
