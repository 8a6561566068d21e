"""Stage 'codegen' — the generated folder of a design (DESIGN.md, "The generated folder").

``generate(build)`` is pure: it returns the folder's files as bytes, deterministic for a given
design and CasADi version (no timestamps, absolute paths or random names). ``write(folder,
out)`` writes them atomically.

The C is CasADi's code generator output, with one post-processing step: CasADi leaves unused
parameters (``iw``, ``w``, ``mem``) in every function, which ``-Wextra -Werror`` rejects, so a
``(void)`` cast of each parameter is inserted at the top of every function body. Every output
is densified, so each one fills a plain column-major array of its full shape.
"""

from __future__ import annotations

import json
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from . import __version__
from .fileio import GENERATOR, write_tree_atomically
from .pipeline import Build

_FUNCTION_DEFINITION = re.compile(
    r"^(?P<head>(?:CASADI_SYMBOL_EXPORT |static )?[A-Za-z_][\w \*]*?\b\w+\((?P<params>[^()]*)\)) \{$")


@dataclass(frozen=True)
class FunctionSpec:
    """One exported function: CasADi name suffix, argument names/expressions, doc."""

    name: str
    inputs: tuple[tuple[str, ca.SX], ...]
    outputs: tuple[tuple[str, ca.SX], ...]
    doc: str


@dataclass(frozen=True)
class GeneratedFolder:
    """The files of ``generated/<name>/`` (relative path → bytes) and the exported Functions."""

    name: str
    files: dict
    functions: tuple


def function_specs(b: Build) -> tuple[FunctionSpec, ...]:
    """The functions of DESIGN.md's table that this stage of the pipeline provides."""
    d = b.dynamics
    return (
        FunctionSpec("mass_matrix", (("q", d.q),), (("M", d.M),),
                     "M(q), the mass matrix of (5), n x n"),
        FunctionSpec("coriolis", (("q", d.q), ("dq", d.dq)), (("C", d.C),),
                     "C(q, dq), Christoffel form, n x n"),
        FunctionSpec("gravity", (("q", d.q),), (("g", d.g),), "g(q) of (5), n"),
        FunctionSpec("forward_dynamics", (("q", d.q), ("dq", d.dq), ("tau_a", d.tau_a)),
                     (("ddq", d.ddq),), "noise-free ddq of (5) by an LDL^T solve"),
    )


def casadi_functions(name: str, specs: tuple[FunctionSpec, ...]) -> tuple[ca.Function, ...]:
    """CasADi Functions named ``<name>_<fn>`` with dense outputs."""
    return tuple(
        ca.Function(f"{name}_{spec.name}", [expr for _, expr in spec.inputs],
                    [ca.densify(expr) for _, expr in spec.outputs],
                    [arg for arg, _ in spec.inputs], [out for out, _ in spec.outputs])
        for spec in specs)


def _silence_unused_parameters(source: str) -> str:
    lines = []
    for line in source.splitlines():
        lines.append(line)
        match = _FUNCTION_DEFINITION.match(line)
        if match:
            params = [p.strip() for p in match.group("params").split(",")]
            names = [re.findall(r"\w+", p)[-1] for p in params if p and p != "void"]
            if names:
                lines.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(lines) + "\n"


def emit_c(name: str, functions: tuple[ca.Function, ...], banner: str) -> tuple[str, str]:
    """CasADi C source and header for ``functions``, post-processed for ``-Wextra``."""
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": True, "verbose": True})
    for fn in functions:
        generator.add(fn)
    with tempfile.TemporaryDirectory() as scratch:
        generator.generate(scratch + "/")
        source = Path(scratch, f"{name}.c").read_text()
        header = Path(scratch, f"{name}.h").read_text()
    return banner + _silence_unused_parameters(source), banner + header


def _shape(expr: ca.SX) -> list[int]:
    return [int(expr.size1()), int(expr.size2())]


def manifest(b: Build, specs: tuple[FunctionSpec, ...]) -> dict:
    """The design's parameters, dimensions and every function's signature (JSON-ready)."""
    d, design = b.dynamics, b.design
    n = d.n
    return {
        "generator": {"name": GENERATOR, "version": __version__, "casadi": ca.__version__},
        "name": design.name,
        "description": design.description,
        "conventions": {
            "state": "x = [q; dq], SI units, angles in rad",
            "joint_order": "actuated joints first, the passive joint last",
            "storage": "every matrix argument is dense and column-major (CasADi)",
            "calling_convention": "CasADi: int f(const casadi_real** arg, casadi_real** res, "
                                  "casadi_int* iw, casadi_real* w, int mem)",
        },
        "dimensions": {"n": n, "n_actuated": n - 1, "n_state": 2 * n},
        "joints": list(b.design.robot.joint_names),
        "robot": b.design.robot.as_dict(),
        # residuals vary in their last bits between BLAS builds; the manifest records the
        # bounds that were checked (the design script prints the measured values)
        "verification": {
            "dynamics_tolerances": b.properties.tolerances,
            "partition_tolerance": b.partition_report.tolerance,
            "samples": {"dynamics": b.properties.samples, "partition": b.partition_report.samples},
        },
        "functions": {
            f"{design.name}_{spec.name}": {
                "doc": spec.doc,
                "inputs": [{"name": arg, "shape": _shape(expr)} for arg, expr in spec.inputs],
                "outputs": [{"name": out, "shape": _shape(expr)} for out, expr in spec.outputs],
            }
            for spec in specs
        },
    }


def makefile(name: str) -> str:
    """A Makefile building ``lib<name>.a`` and ``lib<name>.so``; honours CC, CFLAGS, LDFLAGS."""
    return f"""# Generated by pjnn_sym: builds lib{name}.a and lib{name}.so from {name}.c (C99, no heap).
# Honours CC, CFLAGS and LDFLAGS, e.g.  make CC=arm-none-eabi-gcc CFLAGS="-O2 -Dcasadi_real=float"
NAME := {name}
CFLAGS ?= -O2 -std=c99 -Wall -Wextra -pedantic
LDLIBS ?= -lm
AR ?= ar

.PHONY: all clean
all: lib$(NAME).a lib$(NAME).so

$(NAME).o: $(NAME).c $(NAME).h
\t$(CC) $(CFLAGS) -fPIC -c $(NAME).c -o $@

lib$(NAME).a: $(NAME).o
\t$(AR) rcs $@ $^

lib$(NAME).so: $(NAME).o
\t$(CC) $(LDFLAGS) -shared -o $@ $^ $(LDLIBS)

clean:
\trm -f $(NAME).o lib$(NAME).a lib$(NAME).so
"""


def _json_bytes(data: dict) -> bytes:
    return (json.dumps(data, indent=2, sort_keys=True, ensure_ascii=False) + "\n").encode()


def generate(b: Build) -> GeneratedFolder:
    """All files of the generated folder of ``b.design`` (pure and deterministic)."""
    name = b.design.name
    specs = function_specs(b)
    functions = casadi_functions(name, specs)
    banner = (f"/* Generated by pjnn_sym {__version__} with CasADi {ca.__version__} for design "
              f"'{name}'. Do not edit: regenerate with the design script. */\n")
    source, header = emit_c(name, functions, banner)
    files = {
        f"{name}.c": source.encode(),
        f"{name}.h": header.encode(),
        "Makefile": makefile(name).encode(),
        "manifest.json": _json_bytes(manifest(b, specs)),
    }
    return GeneratedFolder(name, files, functions)


def write(folder: GeneratedFolder, out: str | Path) -> Path:
    """Write ``folder`` to ``out`` atomically (all files or none)."""
    return write_tree_atomically(out, folder.files)
