"""Size and documentation limits of the moving frame's modules and the guideway interface.

No module over 600 lines, no class over 300, no function over 80; every module and class
with a docstring saying its job (the limits of the redesign, checked here for the files of
the moving frame).
"""

import ast
import pathlib

import pytest

CORE = pathlib.Path(__file__).resolve().parents[1] / 'maglev_sim_ros' / 'core'
FILES = ('mem.py', 'mem_patch.py', 'mem_layout.py', 'mem_matrices.py', 'mem_rows.py',
         'guideway_base.py', 'fem.py', 'beam.py')


@pytest.mark.parametrize('name', FILES)
def test_moving_frame_modules_keep_the_size_limits(name):
    src = (CORE / name).read_text()
    tree = ast.parse(src)
    assert len(src.splitlines()) <= 600, name
    assert ast.get_docstring(tree), f'{name}: no module docstring'
    for node in ast.walk(tree):
        n = node.end_lineno - node.lineno + 1 if hasattr(node, 'end_lineno') else 0
        if isinstance(node, ast.ClassDef):
            assert n <= 300, f'{name}: class {node.name} has {n} lines'
            assert ast.get_docstring(node), f'{name}: class {node.name} has no docstring'
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            assert n <= 80, f'{name}: function {node.name} has {n} lines'
