"""The generated folder's record (SHA256SUMS), the checks on --out, the writers' lock and the
clean-up of killed runs (pjnn_sym.fileio); small trees in tmp_path, no design is built."""

from __future__ import annotations

import builtins
import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from pjnn_sym import codegen, fileio
from pjnn_sym.errors import ValidationError
from pjnn_sym.fileio import (add_files, check_target, is_generated_folder, prepare_target,
                             read_record, write_tree_atomically)

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = json.dumps({"generator": {"name": "pjnn_sym"}, "design": "toy"}).encode()
TREE = {"manifest.json": MANIFEST, "toy.c": b"int toy(void) { return 1; }\n",
        "Makefile": b"all:\n", "mcu/main.c": b"int main(void) { return 0; }\n",
        "plots/plan.png": b"\x89PNG plan"}


def snapshot(root: Path) -> dict:
    """Every path under ``root`` → its bytes (files), link target (links) or None (folders)."""
    found = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            key = path.relative_to(root).as_posix()
            if path.is_symlink():
                found[key] = ("link", os.readlink(path))
            else:
                found[key] = path.read_bytes() if path.is_file() else None
    return found


def tree_of(folder: Path) -> dict[str, bytes]:
    return {k: v for k, v in snapshot(folder).items() if isinstance(v, bytes)}


def recorded(files: dict[str, bytes]) -> dict[str, bytes]:
    """``files`` with the SHA256SUMS the tool writes beside them."""
    lines = "".join(f"{hashlib.sha256(data).hexdigest()}  {path}\n"
                    for path, data in sorted(files.items()))
    return {**files, "SHA256SUMS": lines.encode()}


@pytest.fixture
def folder(tmp_path) -> Path:
    """A generated folder ``tmp_path/out`` holding TREE."""
    return write_tree_atomically(tmp_path / "out", TREE)


def refused(target, match: str) -> ValidationError:
    """Writing TREE to ``target`` is refused with ``match``, and nothing is written."""
    parent = Path(target).parent
    while not parent.exists():
        parent = parent.parent
    before = snapshot(parent)
    with pytest.raises(ValidationError, match=match) as caught:
        write_tree_atomically(target, TREE)
    assert caught.value.field == "--out"
    assert snapshot(parent) == before
    return caught.value


def test_the_record_lists_every_file_in_sha256sum_format(folder):
    assert tree_of(folder) == recorded(TREE)
    assert read_record(folder) == {p: hashlib.sha256(d).hexdigest() for p, d in TREE.items()}
    assert is_generated_folder(folder)
    assert sorted(os.listdir(folder.parent)) == ["out"]


@pytest.mark.skipif(shutil.which("sha256sum") is None, reason="no sha256sum")
def test_sha256sum_checks_the_folder(folder):
    result = subprocess.run(["sha256sum", "--strict", "-c", "SHA256SUMS"], cwd=folder,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.count(": OK") == len(TREE)


def test_regenerating_a_recorded_folder_replaces_it(folder):
    new = {"manifest.json": MANIFEST, "other.c": b"x"}
    assert write_tree_atomically(folder, new) == folder
    assert tree_of(folder) == recorded(new)
    assert sorted(os.listdir(folder.parent)) == ["out"]


def test_a_missing_path_or_an_empty_folder_is_written(tmp_path):
    (tmp_path / "empty").mkdir()
    for target in (tmp_path / "empty", tmp_path / "new" / "deeper"):
        write_tree_atomically(target, TREE)
        assert tree_of(target) == recorded(TREE)


@pytest.mark.parametrize("name, built", [
    ("notes.txt", False), ("plots/c_demo.png", False), ("toy_demo", True), ("toy.o", True),
    ("libtoy.a", True), ("libtoy.so", True), ("toy_demo.csv", True), ("mcu/demo_host", True),
    ("mcu/demo.elf", True), ("mcu/demo.map", True)])
def test_a_file_the_tool_did_not_write_is_refused_by_name(folder, name, built):
    """A user's file, or what `make` built (`make clean` first: build products are not
    recorded), is named; the folder is left byte for byte."""
    (folder / name).write_bytes(b"mine")
    error = refused(folder, rf"holds '{name}', which pjnn_sym did not write, so pjnn_sym does "
                    "not replace it")
    assert f"move '{name}' out of it, or choose another --out" in error.valid
    assert ("run make clean in it first" in error.valid) == built


def test_a_folder_or_a_link_the_tool_did_not_write_is_refused(folder):
    (folder / "thesis").mkdir()
    refused(folder, r"holds 'thesis/', which pjnn_sym did not write")
    (folder / "thesis").rmdir()
    (folder / "link").symlink_to("toy.c")
    refused(folder, r"holds 'link', which pjnn_sym did not write")


def test_the_first_of_several_offenders_is_named_and_the_others_counted(folder):
    for name in ("b.o", "a.txt", "c_demo"):
        (folder / name).write_bytes(b"")
    error = refused(folder, r"holds 'a.txt'")
    assert "(and 2 more: b.o, c_demo)" in error.problem


def test_a_recorded_file_that_was_edited_or_removed_is_refused(folder):
    (folder / "toy.c").write_bytes(b"edited")
    refused(folder, r"'toy.c' in .* was changed since it was written \(hash differs\)")
    (folder / "toy.c").unlink()
    refused(folder, r"'toy.c' in .* is recorded but missing")


def test_a_manifest_does_not_make_a_folder_generated(tmp_path):
    """The review's case: a pjnn_sym manifest.json beside a thesis no longer makes a folder
    replaceable; without a record it is refused as written by an older pjnn_sym."""
    target = tmp_path / "work"
    target.mkdir()
    (target / "manifest.json").write_bytes(MANIFEST)
    (target / "thesis.tex").write_text("\\chapter{Years of work}\n")
    error = refused(target, r"has no SHA256SUMS record \(written by an older pjnn_sym\?\): "
                    r"pjnn_sym cannot tell its files from yours \(it holds 'thesis.tex'\)")
    assert "move this one away" in error.valid
    assert not is_generated_folder(target)
    (target / "thesis.tex").unlink()  # a manifest alone: refused all the same
    refused(target, r"has no SHA256SUMS record \(written by an older pjnn_sym\?\): pjnn_sym "
            r"cannot tell its files from yours, so pjnn_sym does not replace it")


def test_a_foreign_folder_is_refused_as_not_generated(tmp_path):
    target = tmp_path / "src"
    target.mkdir()
    (target / "main.c").write_text("int main(void) { return 0; }\n")
    refused(target, r"--out: .* non-empty folder that pjnn_sym did not generate \(it holds "
            r"'main.c' and no SHA256SUMS record\)")


@pytest.mark.parametrize("record, match", [
    (b"not a record\n", r"SHA256SUMS' does not parse: line 1"),
    (b"", r"does not list manifest.json"),
    (("0" * 64 + "  ../escape\n").encode(), r"does not parse: line 1 names '../escape'"),
])
def test_a_record_that_is_not_pjnn_syms_is_refused(folder, record, match):
    (folder / "SHA256SUMS").write_bytes(record)
    refused(folder, match)


def test_a_record_with_a_foreign_manifest_is_refused(tmp_path):
    target = tmp_path / "forged"
    target.mkdir()
    files = {"manifest.json": b'{"generator": {"name": "other"}}'}
    for path, data in recorded(files).items():
        (target / path).write_bytes(data)
    refused(target, r"manifest.json in .* is not a manifest whose generator.name is 'pjnn_sym'")


def test_the_files_to_write_are_checked(tmp_path):
    for files, match in [({"manifest.json": MANIFEST, "../x": b""}, "not a relative path"),
                         ({"manifest.json": MANIFEST, "SHA256SUMS": b""}, "written by pjnn_sym"),
                         ({"manifest.json": MANIFEST, "a": b"", "a/b": b""}, "both a file"),
                         ({"toy.c": b""}, "not a pjnn_sym manifest")]:
        with pytest.raises(ValidationError, match=match) as caught:
            write_tree_atomically(tmp_path / "out", files)
        assert caught.value.field == "files"
    assert list(tmp_path.iterdir()) == []


def test_keep_carries_the_recorded_study_files(tmp_path):
    study = {"report.md": b"# study\n", "plots/study_pole.png": b"pole"}
    target = write_tree_atomically(tmp_path / "out", {**TREE, **study})
    design = {k: v for k, v in TREE.items() if not k.startswith("plots/")}
    write_tree_atomically(target, design, keep=("report.md", "plots"),
                          keep_if_same="manifest.json")
    carried = {**design, **study, "plots/plan.png": TREE["plots/plan.png"]}
    assert tree_of(target) == recorded(carried)
    # files writing into plots/ replace the old plots/ whole; report.md is still carried
    write_tree_atomically(target, TREE, keep=("report.md", "plots"))
    assert tree_of(target) == recorded({**TREE, "report.md": study["report.md"]})
    # another manifest: nothing is carried
    other = {**design, "manifest.json": MANIFEST.replace(b"toy", b"new")}
    write_tree_atomically(target, other, keep=("report.md", "plots"),
                          keep_if_same="manifest.json")
    assert tree_of(target) == recorded(other)


def test_codegen_write_keeps_the_study_while_the_manifest_is_unchanged(tmp_path):
    target = tmp_path / "toy"
    write_tree_atomically(target, {**TREE, "report.md": b"study"})
    codegen.write(codegen.GeneratedFolder("toy", dict(TREE), ()), target)
    assert (target / "report.md").read_bytes() == b"study"
    assert set(read_record(target)) == set(TREE) | {"report.md"}
    changed = {**TREE, "manifest.json": MANIFEST.replace(b"toy", b"new")}
    codegen.write(codegen.GeneratedFolder("toy", changed, ()), target)
    assert tree_of(target) == recorded(changed)


def test_add_files_records_them_beside_build_products(folder):
    (folder / "toy.o").write_bytes(b"object")  # after `make`: left alone, not recorded
    add_files(folder, {"plots/c_demo.png": b"demo", "notes/new.txt": b"n"})
    record = read_record(folder)
    assert record["plots/c_demo.png"] == hashlib.sha256(b"demo").hexdigest()
    assert "toy.o" not in record and (folder / "toy.o").read_bytes() == b"object"
    add_files(folder, {"plots/c_demo.png": b"demo 2"})  # a recorded file may be replaced
    assert read_record(folder)["plots/c_demo.png"] == hashlib.sha256(b"demo 2").hexdigest()
    (folder / "toy.o").unlink()
    assert is_generated_folder(folder)
    write_tree_atomically(folder, TREE)  # the added files are the tool's: no refusal


def test_add_files_refuses_what_would_lose_a_file_it_did_not_write(folder, tmp_path):
    (folder / "plots" / "mine.png").write_bytes(b"mine")
    cases = [({"plots/mine.png": b"x"}, r"holds 'plots/mine.png', which pjnn_sym did not write"),
             ({"toy.c/x": b"x"}, r"holds 'toy.c', which is not a folder")]
    for files, match in cases:
        before = snapshot(tmp_path)
        with pytest.raises(ValidationError, match=match):
            add_files(folder, files)
        assert snapshot(tmp_path) == before
    (folder / "toy.c").write_bytes(b"edited")
    with pytest.raises(ValidationError, match=r"'toy.c' in .* was changed"):
        add_files(folder, {"plots/c_demo.png": b"x"})
    with pytest.raises(ValidationError, match="would change the folder's design"):
        add_files(folder, {"manifest.json": MANIFEST})
    with pytest.raises(ValidationError, match="does not exist"):
        add_files(tmp_path / "nowhere", {"a": b""})


def test_a_users_file_named_like_staging_is_never_taken_for_it(folder, tmp_path):
    """Only names with the ``pjnn-`` mark are staging: ``.notes.original.new`` is the user's
    (refused by regeneration, left alone by add_files), and so is a ``.out.settings.old``
    folder beside the target."""
    mine = folder / ".notes.original.new"
    mine.write_bytes(b"mine")
    beside = tmp_path / ".out.settings.old"
    beside.mkdir()
    (beside / "important.txt").write_bytes(b"mine")
    assert not is_generated_folder(folder)
    with pytest.raises(ValidationError, match="notes.original.new"):
        write_tree_atomically(folder, TREE)
    add_files(folder, {"plots/c_demo.png": b"demo"})
    assert mine.read_bytes() == b"mine" and (beside / "important.txt").read_bytes() == b"mine"


def test_staging_left_by_killed_runs_is_removed_by_the_next_write(folder, tmp_path):
    stale = [".out.pjnn-abcdefgh.new", ".out.pjnn-12345678.old", ".out.pjnn-a_b_c_d_.new"]
    (tmp_path / stale[0]).mkdir()
    (tmp_path / stale[0] / "toy.c").write_bytes(b"half")
    (tmp_path / stale[1]).mkdir()
    (tmp_path / stale[2]).write_bytes(b"")
    others = [".out.abc.new", ".other.pjnn-abcdefgh.new", "out.pjnn-abcdefgh.new",
              ".out.pjnn-abcdefgh.bak", ".out.pjnn-ABCDEFGH.new", ".out.abcdefgh.new",
              ".out.settings.old"]  # a user's own names, even of eight letters: kept
    for name in others:
        (tmp_path / name).write_bytes(b"keep me")
    inside = folder / "plots" / ".c_demo.png.pjnn-k2j4h5g6.new"  # a killed write_file_atomically
    inside.write_bytes(b"half")
    assert is_generated_folder(folder)  # ignored by the check...
    write_tree_atomically(folder, TREE)
    assert sorted(os.listdir(tmp_path)) == sorted(others + ["out"])
    assert tree_of(folder) == recorded(TREE)  # ...and gone with the old folder
    inside.write_bytes(b"half")
    add_files(folder, {"plots/c_demo.png": b"demo"})
    assert not inside.exists()


KILLER = """
import os, signal, sys
from pjnn_sym.fileio import write_tree_atomically
real, calls = os.rename, []
def rename(source, destination):
    calls.append(source)
    if len(calls) == int(sys.argv[2]):
        os.kill(os.getpid(), signal.SIGKILL)
    real(source, destination)
os.rename = rename
write_tree_atomically(sys.argv[1], {"manifest.json": b'{"generator": {"name": "pjnn_sym"}}',
                                    "new.c": b"new"})
"""


@pytest.mark.parametrize("rename", [1, 2])
def test_a_write_killed_before_or_between_its_renames_loses_nothing(tmp_path, rename):
    """SIGKILL at the first rename (old folder aside) or the second (new folder in): the old
    folder stays (beside, when killed between them), and the next run cleans up."""
    target = write_tree_atomically(tmp_path / "out", {**TREE, "report.md": b"study"})
    before = tree_of(target)
    result = subprocess.run([sys.executable, "-c", KILLER, str(target), str(rename)],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == -signal.SIGKILL, result.stderr
    left = sorted(p.name for p in tmp_path.iterdir())
    if rename == 1:
        assert tree_of(target) == before and len(left) == 2 and left[0].endswith(".new")
    else:
        assert not target.exists() and sorted(n[-4:] for n in left) == [".new", ".old"]
    write_tree_atomically(target, TREE, keep=("report.md",), keep_if_same="manifest.json")
    assert tree_of(target) == recorded({**TREE, "report.md": b"study"})  # the old one's study
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_a_failed_rename_leaves_the_old_folder_and_no_staging(folder, tmp_path, monkeypatch):
    before = snapshot(tmp_path)
    real, calls = os.rename, []

    def rename(source, destination):
        calls.append(source)
        if len(calls) == 2:
            raise OSError(errno.EXDEV, "Invalid cross-device link", str(source))
        real(source, destination)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(ValidationError, match="Invalid cross-device link") as caught:
        write_tree_atomically(folder, {"manifest.json": MANIFEST})
    monkeypatch.undo()
    assert isinstance(caught.value, OSError) and caught.value.errno == errno.EXDEV
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("code, advice", [(errno.ENOSPC, "free space"),
                                          (errno.EROFS, "writable filesystem"),
                                          (errno.EACCES, "may write to")])
def test_filesystem_faults_are_validation_errors_on_out(folder, tmp_path, monkeypatch, code,
                                                        advice):
    """A fault while staging (disk full, ...) is one ValidationError on --out naming the path
    and the cause; the old folder is intact and no staging is left."""
    before = snapshot(tmp_path)
    real_open, calls = builtins.open, []

    def failing_open(path, mode="r", *args, **kwargs):
        if "w" in mode:
            calls.append(path)
            if len(calls) == 3:
                raise OSError(code, os.strerror(code), str(path))
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", failing_open)
    with pytest.raises(ValidationError) as caught:
        write_tree_atomically(folder, TREE)
    monkeypatch.undo()
    error = caught.value
    assert error.field == "--out" and os.strerror(code) in error.problem and advice in error.valid
    assert str(folder) in error.problem and str(error).startswith("--out: writing")
    assert snapshot(tmp_path) == before


def test_a_symlink_to_a_folder_is_written_through(folder, tmp_path):
    link = tmp_path / "link"
    link.symlink_to("out")
    assert prepare_target(link) == folder.resolve()
    write_tree_atomically(link, {"manifest.json": MANIFEST, "new.c": b"new"})
    assert link.is_symlink() and os.readlink(link) == "out"
    assert tree_of(link) == recorded({"manifest.json": MANIFEST, "new.c": b"new"})
    assert sorted(os.listdir(tmp_path)) == ["link", "out"]


@pytest.mark.parametrize("points_to, match", [("nowhere", "which does not exist"),
                                              ("file.txt", "which is not a folder")])
def test_a_dangling_link_or_a_link_to_a_file_is_refused(tmp_path, points_to, match):
    (tmp_path / "file.txt").write_bytes(b"text")
    link = tmp_path / "link"
    link.symlink_to(points_to)
    error = refused(link, rf"'{link}' is a symbolic link to '{points_to}', {match}")
    assert not isinstance(error, OSError)


def test_a_target_under_a_file_or_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "file.txt").write_bytes(b"text")
    error = refused(tmp_path / "file.txt" / "out", r"is under '.*file.txt', which is a file")
    assert not isinstance(error, OSError)
    refused(tmp_path / "file.txt", r"exists and is not a folder")


def test_a_target_inside_a_generated_folder_is_refused(folder):
    for target in (folder / "sub", folder / "plots", folder / "plots" / "deeper" / "x"):
        refused(target, rf"is inside '{folder}', a folder generated by pjnn_sym")
    legacy = folder.parent / "legacy"
    legacy.mkdir()
    (legacy / "manifest.json").write_bytes(MANIFEST)
    refused(legacy / "sub", "is inside .*legacy', a folder generated by pjnn_sym")


@pytest.mark.parametrize("cwd, out", [("out", "."), ("out/plots", ".."), ("out/mcu", "sub")])
def test_the_current_folder_and_its_parents_are_refused(folder, cwd, out):
    """`--out .` run from within generated/<name> (or `..` from its plots/) is refused."""
    code = ("from pjnn_sym.errors import ValidationError\n"
            "from pjnn_sym.fileio import prepare_target\n"
            "try:\n"
            f"    prepare_target({out!r})\n"
            "except ValidationError as error:\n"
            "    print(error)\n")
    before = snapshot(folder.parent)
    result = subprocess.run([sys.executable, "-c", code], cwd=folder.parent / cwd,
                            capture_output=True, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("--out: ")
    assert ("the current folder or holds it" in result.stdout
            or "a folder generated by pjnn_sym" in result.stdout)
    assert snapshot(folder.parent) == before


def test_files_can_be_added_from_within_the_folder(folder):
    """`pjnn-sym plot-demo name_demo.csv` run inside generated/<name>: add_files('.') is fine
    (the folder is not replaced)."""
    code = ("from pjnn_sym.fileio import add_files\n"
            "add_files('.', {'plots/c_demo.png': b'demo'})\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=folder, capture_output=True,
                            text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert result.returncode == 0, result.stderr
    assert "plots/c_demo.png" in read_record(folder)


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_a_read_only_parent_is_refused_before_any_staging(tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        refused(parent / "out", r"is not writable \(permission denied\)")
        refused(parent / "new" / "out", r"'.*ro' is not writable")
    finally:
        parent.chmod(0o755)


def test_an_unwritable_parent_is_refused_early(tmp_path, monkeypatch):
    """The same check as above, also as root: os.access says no before anything is written."""
    parent = tmp_path / "ro"
    parent.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda path, mode, **kw: (
        Path(path) != parent and real(path, mode, **kw)))
    refused(parent / "out", r"cannot be written: '.*ro' is not writable")
    with pytest.raises(ValidationError, match="is not writable"):
        prepare_target(parent / "deeper" / "out")
    assert list(parent.iterdir()) == []


def test_prepare_target_writes_nothing_and_refuses_a_name_too_long(tmp_path):
    assert prepare_target(tmp_path / "a" / "b") == tmp_path.resolve() / "a" / "b"
    assert list(tmp_path.iterdir()) == []
    refused(tmp_path / ("x" * 250), "is too long for its staging folder")


def test_check_target_refuses_what_prepare_target_refuses(folder):
    (folder / "notes.txt").write_bytes(b"")
    for check in (check_target, prepare_target):
        with pytest.raises(ValidationError, match="holds 'notes.txt'"):
            check(folder)


def test_prepare_plain_folder_refuses_generated_and_unusable_folders(folder, tmp_path):
    """A campaign's or `inspect --plots`' folder: new or plain, never a generated one."""
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "campaign.json").write_bytes(b"{}")
    (tmp_path / "file.txt").write_bytes(b"")
    before = snapshot(tmp_path)
    assert fileio.prepare_plain_folder(tmp_path / "new" / "plots") == (
        tmp_path.resolve() / "new" / "plots")
    assert fileio.prepare_plain_folder(tmp_path / "plain", "--plots") == (
        tmp_path.resolve() / "plain")
    for path, match in [(folder, "is a folder generated by pjnn_sym"),
                        (folder / "plots", "is inside .*, a folder generated by pjnn_sym"),
                        (tmp_path / "file.txt", "exists and is not a folder"),
                        (tmp_path / "file.txt" / "plots", "which is a file, not a folder")]:
        with pytest.raises(ValidationError, match=match) as caught:
            fileio.prepare_plain_folder(path, "--plots")
        assert caught.value.field == "--plots" and not isinstance(caught.value, OSError)
    assert snapshot(tmp_path) == before


def test_prepare_plain_folder_refuses_an_unwritable_folder(tmp_path, monkeypatch):
    real = os.access
    monkeypatch.setattr(os, "access", lambda path, mode, **kw: (
        Path(path) != tmp_path.resolve() and real(path, mode, **kw)))
    with pytest.raises(ValidationError, match="is not writable"):
        fileio.prepare_plain_folder(tmp_path, "--plots")
    with pytest.raises(ValidationError, match="is not writable"):
        fileio.prepare_plain_folder(tmp_path / "new", "--plots")


def test_generated_folder_of_finds_the_folder_holding_a_path(folder, tmp_path):
    (tmp_path / "link").symlink_to("out")
    for path in (folder, folder / "plots" / "c_demo.png", tmp_path / "link" / "new" / "x.png"):
        assert fileio.generated_folder_of(path) == folder.resolve()
    assert fileio.generated_folder_of(tmp_path / "elsewhere" / "x.png") is None


def test_concurrent_writers_are_serialised(tmp_path):
    """Threads writing one folder at once: every write succeeds, the folder is one complete
    tree with its record, and nothing is left beside it."""
    target, writers, rounds = tmp_path / "out", 6, 4
    trees = [{"manifest.json": MANIFEST, "data.bin": bytes([i]) * 200_000,
              f"only_{i}.txt": b"%d" % i} for i in range(writers)]
    barrier, errors = threading.Barrier(writers), []

    def write(i):
        try:
            barrier.wait()
            for _ in range(rounds):
                write_tree_atomically(target, trees[i])
        except BaseException as error:  # reported by the main thread
            errors.append(error)

    threads = [threading.Thread(target=write, args=(i,)) for i in range(writers)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    assert tree_of(target) in [recorded(tree) for tree in trees]
    assert is_generated_folder(target)
    assert sorted(os.listdir(tmp_path)) == ["out"]


WRITER = """
import sys
from pjnn_sym.fileio import write_tree_atomically
for _ in range(15):
    write_tree_atomically(sys.argv[1], {"manifest.json": b'{"generator": {"name": "pjnn_sym"}}',
                                        "who.txt": sys.argv[2].encode() * 100_000})
"""


def test_concurrent_processes_are_serialised(tmp_path):
    target = tmp_path / "out"
    runs = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), who], cwd=ROOT,
                             stderr=subprocess.PIPE, text=True) for who in "ab"]
    for run in runs:
        assert run.wait() == 0, run.stderr.read()
        run.stderr.close()
    assert (target / "who.txt").read_bytes() in (b"a" * 100_000, b"b" * 100_000)
    assert is_generated_folder(target)
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_output_error_is_a_validation_error_and_an_os_error(folder, monkeypatch):
    monkeypatch.setattr(fileio.tempfile, "mkdtemp", lambda **kw: (_ for _ in ()).throw(
        OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG), "x")))
    with pytest.raises(fileio.OutputError) as caught:
        write_tree_atomically(folder, TREE)
    error = caught.value
    assert isinstance(error, ValidationError) and isinstance(error, OSError)
    assert error.errno == errno.ENAMETOOLONG and error.valid == "a shorter --out path"
    assert str(error).startswith("--out: writing")
