"""Stage 'codegen': the generated C compiles cleanly, has no heap and no writable globals,
equals the CasADi Functions, and the committed folders are reproduced byte for byte."""

from __future__ import annotations

import builtins
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np
import pytest

from conftest import DESIGNS, ROOT, random_inputs, relative_error
from pjnn_sym import ValidationError, codegen, runner
from pjnn_sym.fileio import RECORD_FILE, write_tree_atomically
from pjnn_sym.render import render
from pjnn_sym.sampling import sample_states

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
BUILD_PRODUCTS = (".o", ".a", ".so", ".elf", "_demo.csv", "_demo", "demo_host")  # make check, mcu


@pytest.fixture(scope="session")
def folders(builds, tmp_path_factory):
    """Each design generated afresh into a temporary folder and built with its Makefile (two
    builds at a time: the compiler, not Python, is the cost)."""
    root = tmp_path_factory.mktemp("generated")
    out = {}
    for name, b in builds.items():
        folder = codegen.generate(b)
        out[name] = (folder, codegen.write(folder, root / name))

    def make(path):
        return subprocess.run(["make", "-s", "-C", str(path), "CFLAGS=-O2 " + " ".join(STRICT)],
                              capture_output=True, text=True)

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(zip(out, pool.map(make, [path for _, path in out.values()])))
    for name, result in results.items():
        assert result.returncode == 0 and result.stderr == "", (name, result.stderr)
    return out


@pytest.mark.parametrize("name", DESIGNS)
def test_makefile_builds_both_libraries(folders, name):
    _, path = folders[name]
    assert (path / f"lib{name}.a").stat().st_size > 0
    assert (path / f"lib{name}.so").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", DESIGNS)
@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
def test_c_compiles_warning_free(folders, tmp_path, name, compiler, real):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed on this machine")
    _, path = folders[name]
    # the float build must not promote to double anywhere (pjnn_sym.single)
    flags = STRICT + ([] if real == "double" else ["-Dcasadi_real=float", "-Wdouble-promotion"])
    sources = sorted(path.glob("*.c"))
    assert path / f"{name}.c" in sources
    for source in sources:  # the CasADi functions, and the typed API and demo where present
        result = subprocess.run([compiler, *flags, "-O2", "-c", str(source),
                                 "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
        assert result.returncode == 0 and result.stderr == "", (source.name, result.stderr)


@pytest.mark.parametrize("name", DESIGNS)
def test_no_heap_and_no_writable_globals(folders, name):
    _, path = folders[name]
    symbols = []
    for obj in sorted(path.glob("*.o")):
        symbols += [line for line in subprocess.run(["nm", str(obj)], capture_output=True,
                                                    text=True, check=True).stdout.splitlines()
                    if len(line.split()) >= 2]
    kinds = {line.split()[-2]: line for line in symbols if len(line.split()) >= 2}
    writable = [line for line in symbols if line.split()[-2] in "DdBbCGgSs"]
    assert writable == [], f"writable data in the generated object: {writable}"
    defined = {line.split()[-1] for line in symbols if line.split()[-2] in "Tt"}
    undefined = {line.split()[-1] for line in symbols if line.split()[-2] == "U"} - defined
    allowed = {"sin", "cos", "sincos", "tan", "sqrt", "exp", "log", "pow", "fabs", "tanh",
               "atan2", "fmin", "fmax", "fmod", "floor", "ceil", "memset", "memcpy", "memmove"}
    demo_io = {"fopen", "fclose", "fprintf", "printf", "puts", "putchar", "fputc", "fwrite",
               "atol", "atof", "strtoull", "strtod", "strtol", "stderr", "main",
               "_GLOBAL_OFFSET_TABLE_"}  # -fPIC objects reference the GOT
    assert undefined <= allowed | demo_io, undefined  # libm, string.h (and the demo's stdio)
    library = subprocess.run(["nm", str(path / f"{name}.o")] + [str(p) for p in
                             path.glob(f"{name}_api.o")], capture_output=True, text=True,
                             check=True).stdout.splitlines()
    library = [line for line in library if len(line.split()) >= 2]
    lib_undefined = {line.split()[-1] for line in library if line.split()[-2] == "U"}
    assert lib_undefined <= allowed | {f"{name}_controller_init", f"{name}_controller_start",
                                       f"{name}_controller_step",
                                       f"{name}_plant_step", f"{name}_estimator_step"}, \
        lib_undefined
    for source in path.glob("*.c"):
        text = source.read_text()
        for call in ("malloc", "calloc", "realloc", "free("):
            assert call not in text, (source.name, call)
    assert kinds  # nm listed something


# CasADi's entry points of an exported function f: f itself, then f_<suffix>
ENTRY_SUFFIXES = ("", "_checkout", "_release", "_incref", "_decref", "_n_in", "_n_out",
                  "_default_in", "_name_in", "_name_out", "_sparsity_in", "_sparsity_out",
                  "_work", "_work_bytes")


def _global_symbols(obj) -> set[str]:
    """The global symbols an object file defines (``nm --defined-only``, upper-case kinds)."""
    lines = subprocess.run(["nm", "--defined-only", str(obj)], capture_output=True, text=True,
                           check=True).stdout.splitlines()
    return {line.split()[-1] for line in lines if line.split()[-2] in "TDRBCGSVWu"}


def _api(prefix: str, functions: list[str]) -> set[str]:
    """The exported functions' CasADi entry points and CasADi's version queries."""
    return ({fn + suffix for fn in functions for suffix in ENTRY_SUFFIXES}
            | {f"{prefix}_casadi_version", f"{prefix}_casadi_int_size",
               f"{prefix}_casadi_real_size"})


@pytest.mark.parametrize("name", DESIGNS)
def test_object_defines_only_the_api(folders, name):
    """The generated object's global symbols are the manifest's functions with CasADi's entry
    points (and CasADi's version queries): its runtime helpers (``casadi_copy``, ``casadi_ldl``,
    ...) are static, not ``<name>_copy`` in the user's link namespace."""
    folder, path = folders[name]
    exported = _global_symbols(path / f"{name}.o")
    api = _api(name, [fn.name() for fn in folder.functions])
    assert exported and exported <= api, sorted(exported - api)
    assert {fn.name() for fn in folder.functions} <= exported


def _helper_constructs() -> dict[str, ca.Function]:
    """CasADi Functions whose C needs runtime helpers, some of which CasADi emits uncalled."""
    A, b = ca.MX.sym("A", 4, 4), ca.MX.sym("b", 4)
    x = ca.MX.sym("x")
    table = ca.interpolant("table", "linear", [[0.0, 1.0, 2.0, 3.0]], [0.0, 1.0, 4.0, 9.0])
    return {"solve_qr": ca.Function("solve_qr", [A, b], [ca.solve(A, b, "qr")]),
            "solve_ldl": ca.Function("solve_ldl", [A, b], [ca.solve(A, b, "ldl")]),
            "det": ca.Function("det", [A], [ca.det(A)]),
            "logsumexp": ca.Function("logsumexp", [b], [ca.logsumexp(b)]),
            "interpolant_slope": ca.Function("interpolant_slope", [x],
                                             [ca.jacobian(table(x), x)]),
            "norm_dot_max": ca.Function("norm_dot_max", [A, b],
                                        [ca.norm_2(b) + ca.dot(b, A @ b) + ca.mmax(A)])}


@pytest.mark.parametrize("construct", sorted(_helper_constructs()))
def test_static_helpers_compile_warning_free(tmp_path, construct):
    """Every runtime helper CasADi emits becomes static, the uncalled ones too, without a
    -Wunused-function error in either precision or compiler; the object then defines only the
    function's entry points."""
    fn = _helper_constructs()[construct]
    source, _ = codegen.emit_c(construct, (fn,), "")
    assert "PJNN_SYM_HELPER" in source  # at least one helper
    path = tmp_path / f"{construct}.c"
    path.write_text(source)
    compilers = [c for c in ("gcc", "clang") if shutil.which(c)]
    for compiler in compilers:
        for real in ([], ["-Dcasadi_real=float"]):
            result = subprocess.run([compiler, *STRICT, *real, "-O2", "-c", str(path), "-o",
                                     str(tmp_path / "x.o")], capture_output=True, text=True)
            assert result.returncode == 0 and result.stderr == "", (compiler, real,
                                                                    result.stderr[-2000:])
    exported = _global_symbols(tmp_path / "x.o")
    api = _api(construct, [construct])
    assert exported and exported <= api, sorted(exported - api)


@pytest.mark.parametrize("name", DESIGNS)
def test_compiled_c_equals_casadi_function(builds, folders, name):
    """The generated (single-precision-rewritten) C, built in double, equals every CasADi
    Function at 1000 seeded inputs."""
    folder, path = folders[name]
    dyn = builds[name].dynamics
    rng = np.random.default_rng(12)
    qs, dqs = sample_states(dyn.robot, 1000, seed=12)
    for fn in folder.functions:
        compiled = ca.external(fn.name(), str(path / f"lib{name}.so"))
        assert compiled.n_in() == fn.n_in() and compiled.n_out() == fn.n_out()
        worst = 0.0
        for q, dq in zip(qs, dqs):
            args = random_inputs(fn, rng, q, dq)
            for expected, actual in zip(fn.call(args), compiled.call(args)):
                worst = max(worst, relative_error(actual, expected))
        assert worst < 1e-12, (fn.name(), worst)


@pytest.mark.parametrize("name", DESIGNS)
def test_manifest_describes_every_function(folders, name):
    folder, path = folders[name]
    manifest = json.loads((path / "manifest.json").read_text())
    assert manifest["generator"]["name"] == "pjnn_sym"
    assert manifest["generator"]["casadi"] == ca.__version__
    n = manifest["dimensions"]["n"]
    expected = {f"{name}_{fn}" for fn in ("mass_matrix", "coriolis", "gravity",
                                          "forward_dynamics", "ideal_gains")}
    if "lqr" in manifest:
        expected.add(f"{name}_reference_gains")
    if "controller" in manifest:
        expected |= {f"{name}_{fn}" for fn in ("controller_init", "controller_start",
                                               "controller_step", "plant_step",
                                               "plant_step_p")}
    if "sensing" in manifest:
        expected.add(f"{name}_estimator_step")
    assert set(manifest["functions"]) == expected
    for fn in folder.functions:
        entry = manifest["functions"][fn.name()]
        assert [a["name"] for a in entry["inputs"]] == [fn.name_in(i) for i in range(fn.n_in())]
        assert [a["shape"] for a in entry["inputs"]] == [list(fn.size_in(i)) for i in range(fn.n_in())]
        assert [a["shape"] for a in entry["outputs"]] == [list(fn.size_out(i)) for i in range(fn.n_out())]
    assert manifest["functions"][f"{name}_mass_matrix"]["outputs"][0]["shape"] == [n, n]
    assert manifest["functions"][f"{name}_forward_dynamics"]["inputs"][2]["shape"] == [n - 1, 1]
    assert len(manifest["robot"]["links"]) == n


def _tracked_files(folder):
    """Every file of a committed folder but the study's outputs and build products."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()
            and not p.name.endswith(BUILD_PRODUCTS) and p.name != RECORD_FILE
            and p.relative_to(folder).parts[0] not in codegen.STUDY_OUTPUTS}


@pytest.mark.parametrize("name", DESIGNS)
def test_regeneration_reproduces_committed_folder(builds, name):
    """The committed generated/<name>/ is exactly what the design produces now (not stale)."""
    committed = ROOT / "generated" / name
    # the certificate is the committed one where its key still holds (tests/test_certify.py
    # checks the keys, and recomputes the cart-pendulum's in full)
    certificate = json.loads((committed / "manifest.json").read_text()).get("certificate")
    folder = codegen.generate(builds[name], certificate)
    assert _tracked_files(committed) == set(folder.files), "committed folder has other files"
    for relative, data in folder.files.items():
        assert (committed / relative).read_bytes() == data, (
            f"generated/{name}/{relative} is stale: run `python designs/{name}.py`")


@pytest.mark.slow
def test_design_script_is_deterministic_across_processes(tmp_path):
    """Two runs of a design script, with different hash seeds, write identical bytes (the
    pendubot's full design, certified on a small envelope to keep the test short)."""
    script = tmp_path / "small_pendubot.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(ROOT / 'designs')!r})\n"
        "import pendubot as p\n"
        "from pjnn_sym import make_design\n"
        "from pjnn_sym.cli import design_main\n"
        "def design():\n"
        "    return make_design('pendubot', p.pendubot_robot(), lqr=p.LQR, plan=p.PLAN,\n"
        "                       controller=p.CONTROLLER, limits=p.LIMITS,\n"
        "                       requirements=dict(fall=0.25),\n"
        "                       envelope=dict(mismatch=['nominal'], noise_scale=[1.0], paths=12))\n"
        "if __name__ == '__main__':\n"
        "    design_main(design)\n")
    outputs = []
    out = tmp_path / "run"  # the same command line both times (report.md records it)
    for seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        subprocess.run([sys.executable, str(script), "--out", str(out), "--quiet"], check=True,
                       env=env, cwd=tmp_path)
        outputs.append({p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()})
        shutil.rmtree(out)
    assert outputs[0] == outputs[1]


def test_atomic_write_leaves_old_folder_intact_on_failure(folders, tmp_path, monkeypatch):
    folder, _ = folders["cart_pendulum"]
    target = tmp_path / "cart_pendulum"
    write_tree_atomically(target, {"manifest.json": folder.files["manifest.json"], "old.txt": b"x"})
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    real_open = builtins.open
    calls = {"n": 0}

    def failing_open(path, mode="r", *args, **kwargs):
        if "w" in mode:
            calls["n"] += 1
            if calls["n"] == 3:
                raise OSError("disk full (simulated)")
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", failing_open)
    with pytest.raises(OSError, match="simulated"):
        codegen.write(folder, target)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cart_pendulum"]  # no staging left
    codegen.write(folder, target)
    assert _tracked_files(target) == set(folder.files)


def test_refuses_to_replace_a_folder_it_did_not_generate(folders, tmp_path):
    folder, _ = folders["cart_pendulum"]
    precious = tmp_path / "src"
    precious.mkdir()
    (precious / "main.c").write_text("int main(void) { return 0; }\n")
    with pytest.raises(ValidationError, match=r"--out: .* non-empty folder that pjnn_sym did not generate"):
        codegen.write(folder, precious)
    assert (precious / "main.c").exists()


def test_quantized_tables_do_not_depend_on_the_last_bits():
    """Numbers that go into the C (tables, weights) are put on a grid of 10 significant digits of
    their column's peak: a 1-ulp change (another BLAS, libm or CPU) almost always gives the same
    bits, also for entries near zero, where per-value rounding keeps the noise. Almost: a value
    near a rounding boundary still flips (tests/test_ledger.py), which the record of numbers
    handles."""
    from pjnn_sym.ledger import quantized, rounded

    rng = np.random.default_rng(5)
    table = np.column_stack([rng.normal(0, 1, 2000), 1e-13 * rng.normal(0, 1, 2000)
                             + np.where(np.arange(2000) < 1000, 0, 1.0)])
    table[:, 0] *= np.logspace(-18, 0, 2000)  # a column crossing zero over many scales
    # what another machine changes: the last bit of the computation, i.e. ~1 ulp of the
    # column's scale (a value near zero is a difference of values of that scale)
    peak = np.max(np.abs(table), axis=0)
    nudged = table + np.spacing(peak) * rng.choice([-1.0, 1.0], table.shape)
    assert np.array_equal(quantized(nudged, axis=0), quantized(table, axis=0))
    assert not np.array_equal(rounded(nudged), rounded(table))  # per-value rounding keeps noise
    assert np.max(np.abs(quantized(table, axis=0) - table)) <= 5e-10 * np.max(np.abs(table))


def test_render_fills_every_placeholder_and_refuses_the_rest():
    """A template below templates/ (subfolders too) with each @KEY@ replaced; a value without
    a placeholder or a placeholder without a value is refused. The runner renders with it."""
    assert render("make/library.mk") == "check: all\n"
    makefile = render("Makefile", NAME="robot", OBJECTS="robot.o", DEMO="",
                      CHECK=render("make/library.mk"))
    assert makefile == codegen.makefile("robot") and "NAME := robot\n" in makefile
    assert "@" not in makefile.replace("$@", "")
    with pytest.raises(KeyError, match="no placeholder @COLOUR@"):
        render("mcu/main.c", COLOUR="red")
    with pytest.raises(KeyError, match=r"placeholders \['@CHECK@', '@DEMO@'\] have no value"):
        render("Makefile", NAME="robot", OBJECTS="robot.o")
    assert runner.render is render


def test_makefile_of_a_design_without_a_controller():
    """No API, no demo: ``check`` only builds the libraries."""
    makefile = codegen.makefile("robot", controller=False)
    assert "OBJECTS := robot.o\n" in makefile and "all: lib$(NAME).a lib$(NAME).so\n" in makefile
    assert "\ncheck: all\n\nclean:\n" in makefile and "_demo" not in makefile.replace(
        "$(NAME)_demo.csv", "")
    with_demo = codegen.makefile("robot", controller=True)
    assert "OBJECTS := robot.o robot_api.o\n" in with_demo
    assert "\ncheck: $(NAME)_demo\n\t./$(NAME)_demo $(NAME)_demo.csv\n\nclean:\n" in with_demo
