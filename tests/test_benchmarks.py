"""The benchmarks are run by hand (``make bench-*``), not by the suite: this checks that every
name they import from pjnn_sym (``from pjnn_sym.x import y``) still exists where they take it
from. Attributes used through a module (``runner.CFLAGS``) are not checked."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.name)
def test_every_pjnn_sym_name_a_benchmark_imports_exists(script):
    names = []
    for node in ast.walk(ast.parse(script.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module \
                and node.module.split(".")[0] == "pjnn_sym":
            names += [(node.module, alias.name) for alias in node.names]
        elif isinstance(node, ast.Import):
            names += [(alias.name, None) for alias in node.names
                      if alias.name.split(".")[0] == "pjnn_sym"]
    missing = []
    for module, name in names:
        imported = importlib.import_module(module)
        if name is not None and not hasattr(imported, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ModuleNotFoundError:
                missing.append(f"{module}.{name}")
    assert not missing, f"{script.name} imports names pjnn_sym no longer has: {missing}"

