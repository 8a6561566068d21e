"""Atomic writing of a generated folder: all files or none, never a half-written folder, and
never over a file pjnn_sym did not write.

Every generated folder holds ``SHA256SUMS``, written last: one line ``<sha256 hex>  <path>``
per file of the folder but itself, sorted by path (``sha256sum``'s format: ``sha256sum -c
SHA256SUMS`` checks the folder). A folder is recognised as generated, and may be replaced, only
if its record lists a pjnn_sym ``manifest.json``, every recorded file is there with its hash,
and the folder holds nothing else (no note, no build product: ``make clean`` first). Writers of
one parent folder are serialised by a lock; the leftovers of a killed run are removed by the
next one. Filesystem faults raise :class:`OutputError`, a ValidationError on ``--out``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path


from .errors import ValidationError

MARKER_FILE = "manifest.json"
RECORD_FILE = "SHA256SUMS"  # the record of the files pjnn_sym wrote in a generated folder
GENERATOR = "pjnn_sym"
_MARK = "pjnn-"  # in every staging name, so that no user file is ever taken for one
_RANDOM = rf"{_MARK}[a-z0-9_]{{8}}"  # the random part of tempfile's names (mkstemp, mkdtemp)
_STALE_FILE = re.compile(rf"\..+\.{_RANDOM}\.new")  # the staging file of write_file_atomically
_STAGING_ROOM = 19  # bytes mkdtemp adds to a name: "." + ".pjnn-" + 8 random + ".new"
_RECORD_LINE = re.compile(r"([0-9a-f]{64})  (.+)")
_BUILD_SUFFIXES = (".o", ".a", ".so", ".csv", ".elf", ".map")  # what the Makefiles build
_BUILD_ENDINGS = ("_demo", "demo_host")


class OutputError(ValidationError, OSError):
    """A filesystem fault on ``--out`` (permission, read-only filesystem, no space, a name too
    long, ...): a :class:`~pjnn_sym.errors.ValidationError` that is also an ``OSError``, with the
    fault's ``errno``, ``strerror`` and ``filename``, for callers that catch either."""

    __str__ = BaseException.__str__  # the ValidationError's message, not OSError's "[Errno n]"


_ADVICE = {
    errno.EACCES: "a --out in a folder you may write to",
    errno.EPERM: "a --out in a folder you may write to",
    errno.EROFS: "a --out on a writable filesystem",
    errno.ENOSPC: "free space on its filesystem, or a --out on another one",
    errno.EDQUOT: "free space in your quota, or a --out on another filesystem",
    errno.ENOTDIR: "a --out whose every ancestor is a folder",
    errno.ENAMETOOLONG: "a shorter --out path",
}


def _fault(error: OSError, target, field: str = "--out") -> OutputError:
    """The :class:`OutputError` of ``error`` raised while writing ``target`` (the option
    ``field``)."""
    where = "" if error.filename in (None, str(target)) else f" at {str(error.filename)!r}"
    fault = OutputError(field, f"writing {str(target)!r} failed{where}: "
                        f"{error.strerror or error}",
                        _ADVICE.get(error.errno, "a --out pjnn_sym can write to"))
    fault.errno, fault.strerror, fault.filename = error.errno, error.strerror, error.filename
    return fault


@contextlib.contextmanager
def _filesystem(target, field: str = "--out") -> Iterator[None]:
    """Turn an ``OSError`` raised inside into an :class:`OutputError` on ``target``."""
    try:
        yield
    except OutputError:
        raise
    except OSError as error:
        raise _fault(error, target, field) from error


def _check_relative(relative, field: str) -> str:
    """``relative`` if it is a relative POSIX path inside a folder, else ValidationError."""
    parts = relative.split("/") if isinstance(relative, str) else [""]
    if any(part in ("", ".", "..") for part in parts) or any(c in relative for c in "\\\n\r\0"):
        raise ValidationError(field, f"{relative!r} is not a relative path inside the folder",
                              "a relative POSIX path such as 'plots/plan.png', without '.', "
                              "'..', backslashes or newlines")
    return relative


def _ancestors(relative: str) -> list[str]:
    """The folders of ``relative`` inside its folder: ``a/b/c`` → ``a``, ``a/b``."""
    parts = relative.split("/")
    return ["/".join(parts[:i]) for i in range(1, len(parts))]


def _check_files(files: Mapping[str, bytes]) -> None:
    """Refuse paths that are not relative, the record's own name, and a file that is also the
    folder of another."""
    for relative in files:
        _check_relative(relative, "files")
        if relative == RECORD_FILE:
            raise ValidationError("files", f"{RECORD_FILE!r} is written by pjnn_sym itself",
                                  f"paths other than {RECORD_FILE}")
        clash = next((folder for folder in _ancestors(relative) if folder in files), None)
        if clash is not None:
            raise ValidationError("files", f"{clash!r} is both a file and the folder of "
                                  f"{relative!r}", "each path either a file or a folder")


def _hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _file_hash(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _is_pjnn_manifest(data: bytes | None) -> bool:
    """Whether ``data`` is a JSON manifest whose ``generator.name`` is pjnn_sym."""
    try:
        manifest = json.loads(data) if data is not None else None
    except ValueError:
        return False
    generator = manifest.get("generator") if isinstance(manifest, dict) else None
    return isinstance(generator, dict) and generator.get("name") == GENERATOR


def _read_or_none(path: Path) -> bytes | None:
    """The bytes of the regular file ``path``; None if it is not one or cannot be read."""
    try:
        return path.read_bytes() if path.is_file() and not path.is_symlink() else None
    except OSError:
        return None


def format_record(files: Mapping[str, bytes]) -> bytes:
    """``SHA256SUMS`` of ``files`` (relative path → bytes): ``<sha256 hex>  <path>\\n`` per
    file, sorted by path, the format of ``sha256sum`` (so ``sha256sum -c SHA256SUMS`` checks
    the folder)."""
    return _format_digests({relative: _hash(data) for relative, data in files.items()})


def _format_digests(record: Mapping[str, str]) -> bytes:
    return "".join(f"{digest}  {relative}\n" for relative, digest in sorted(record.items())
                   ).encode()


def _parse_record(data: bytes) -> dict[str, str]:
    """The record in ``data``; ValueError naming the first line that is not ``<hex>  <path>``."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError("it is not UTF-8 text") from None
    if text and not text.endswith("\n"):
        raise ValueError("its last line does not end with a newline")
    record: dict[str, str] = {}
    for number, line in enumerate(text.split("\n")[:-1], 1):
        match = _RECORD_LINE.fullmatch(line)
        if match is None:
            raise ValueError(f"line {number} ({line!r}) is not '<sha256 in hex>  <path>'")
        digest, relative = match.groups()
        try:
            _check_relative(relative, RECORD_FILE)
        except ValidationError:
            raise ValueError(f"line {number} names {relative!r}, not a path inside the "
                             "folder") from None
        if relative == RECORD_FILE or relative in record:
            raise ValueError(f"line {number} lists {relative!r} again or the record itself")
        record[relative] = digest
    return record


def read_record(folder: str | os.PathLike) -> dict[str, str]:
    """The record of a generated folder: relative path → SHA-256 (hex) of every file pjnn_sym
    wrote in it.

    Raises
    ------
    ValidationError
        On ``--out``: ``folder`` has no ``SHA256SUMS`` or it does not parse.
    """
    path = Path(folder) / RECORD_FILE
    data = _read_or_none(path)
    if data is None:
        raise ValidationError("--out", f"{str(folder)!r} has no {RECORD_FILE} record (a regular "
                              "file)", "a folder written by pjnn_sym")
    try:
        return _parse_record(data)
    except ValueError as error:
        raise ValidationError("--out", f"{str(path)!r} does not parse: {error}",
                              f"a {RECORD_FILE} written by pjnn_sym (move the folder away or "
                              "choose another --out)") from None


def _entries(folder: Path) -> dict[str, str]:
    """Every path under ``folder`` (relative, POSIX) → ``"file"``, ``"dir"`` or ``"other"``
    (a symbolic link, a FIFO, ...), links not followed."""
    found: dict[str, str] = {}
    pending = [""]
    while pending:
        prefix = pending.pop()
        with os.scandir(folder / prefix) as listing:
            for entry in listing:
                relative = f"{prefix}/{entry.name}" if prefix else entry.name
                if entry.is_dir(follow_symlinks=False):
                    found[relative] = "dir"
                    pending.append(relative)
                else:
                    found[relative] = "file" if entry.is_file(follow_symlinks=False) else "other"
    return found


def _looks_built(relative: str) -> bool:
    """Whether ``relative`` is named like a product of the folder's Makefiles."""
    name = relative.rsplit("/", 1)[-1]
    return name.endswith(_BUILD_SUFFIXES) or name.endswith(_BUILD_ENDINGS)


def _verify(folder: Path, consequence: str, foreign_ok: bool = False,
            writable: bool = True) -> dict[str, str]:
    """The record of ``folder`` if it is a generated folder (see the module's docstring).

    Raises ValidationError on ``--out`` naming the first offending path (sorted), ending in
    ``consequence`` (e.g. "so pjnn_sym does not replace it"). With ``foreign_ok``, paths the
    record does not list are allowed (the build products beside which ``add_files`` writes).
    With ``writable``, the folder and its subfolders must be writable (to be removed or added
    to). Staging files left by a killed :func:`write_file_atomically` are ignored.
    """
    where = str(folder)
    entries = _entries(folder)
    if entries.get(RECORD_FILE) != "file":
        if not entries:
            raise ValidationError("--out", f"{where!r} is an empty folder, not one pjnn_sym "
                                  f"generated, {consequence}", "a folder generated by pjnn_sym")
        if _is_pjnn_manifest(_read_or_none(folder / MARKER_FILE)):
            others = sorted(set(entries) - {MARKER_FILE})
            example = f" (it holds {others[0]!r})" if others else ""
            raise ValidationError("--out", f"{where!r} has no {RECORD_FILE} record (written by an "
                                  "older pjnn_sym?): pjnn_sym cannot tell its files from "
                                  f"yours{example}, {consequence}",
                                  "a folder with a record: move this "
                                  "one away (or delete it if nothing in it is yours), or "
                                  "choose another --out")
        raise ValidationError("--out", f"{where!r} is a non-empty folder that pjnn_sym did not "
                              f"generate (it holds {min(entries)!r} and "
                              f"no {RECORD_FILE} record), {consequence}",
                              "a new path, an empty folder or a folder generated by pjnn_sym: "
                              "choose another --out")
    record = read_record(folder)
    if MARKER_FILE not in record:
        raise ValidationError("--out", f"{where!r}/{RECORD_FILE} does not list {MARKER_FILE}, "
                              f"so it is not pjnn_sym's record, {consequence}",
                              "a folder generated by pjnn_sym: choose another --out")
    folders = {parent for relative in record for parent in _ancestors(relative)}
    problems = []  # (path, problem, what would be valid)
    if writable and not os.access(folder, os.W_OK | os.X_OK):
        problems.append((".", f"{where!r} is not writable", "a writable folder: chmod u+w it, or "
                         "choose another --out"))
    for relative in sorted((set(record) | set(entries)) - {RECORD_FILE}):
        kind = entries.get(relative)
        shown = f"{relative}/" if kind == "dir" else relative
        if relative in record:
            if kind is None:
                problems.append((relative, f"{relative!r} in {where!r} is recorded but missing",
                                 "every recorded file in place: restore it, or move the "
                                 "folder away, or choose another --out"))
            elif kind != "file" or _file_hash(folder / relative) != record[relative]:
                problems.append((relative, f"{relative!r} in {where!r} was changed since it was "
                                 "written (hash differs)", f"the file as pjnn_sym wrote it: move "
                                 f"{relative!r} out of the folder (or restore it), or choose "
                                 "another --out"))
        elif kind == "dir" and relative in folders:
            if writable and not os.access(folder / relative, os.W_OK | os.X_OK):
                problems.append((relative, f"{shown!r} in {where!r} is not writable",
                                 f"a writable folder: chmod u+w {shown!r}, or choose "
                                 "another --out"))
        elif kind == "file" and _STALE_FILE.fullmatch(relative.rsplit("/", 1)[-1]):
            continue
        elif not foreign_ok:
            advice = ("a folder holding only what pjnn_sym wrote: " + (
                "run make clean in it first (pjnn_sym does not record what make builds), or "
                if kind == "file" and _looks_built(relative) else "")
                + f"move {shown!r} out of it, or choose another --out")
            problems.append((relative, f"{where!r} holds {shown!r}, which pjnn_sym did not "
                             "write", advice))
    if problems:
        _, problem, valid = problems[0]
        others = [path for path, _, _ in problems[1:]]
        more = (f" (and {len(others)} more: {', '.join(others[:3])}"
                f"{', ...' if len(others) > 3 else ''})" if others else "")
        raise ValidationError("--out", f"{problem}{more}, {consequence}", valid)
    if not _is_pjnn_manifest(_read_or_none(folder / MARKER_FILE)):
        raise ValidationError("--out", f"{MARKER_FILE} in {where!r} is not a manifest whose "
                              f"generator.name is {GENERATOR!r}, {consequence}",
                              "a folder generated by pjnn_sym: choose another --out")
    return record


def is_generated_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder pjnn_sym generated and nobody changed since: its
    ``SHA256SUMS`` lists a pjnn_sym ``manifest.json`` and every file and folder in it, with the
    hashes they have."""
    path = Path(path)
    try:
        return path.is_dir() and not path.is_symlink() and bool(
            _verify(path, "so it is not recognised", writable=False))
    except (ValidationError, OSError):
        return False


def check_target(target: str | os.PathLike) -> None:
    """Refuse to replace anything but a missing path, an empty folder or a generated folder.

    A generated folder is one :func:`is_generated_folder` recognises: nothing in it that
    pjnn_sym did not write (a note, what ``make`` built: run ``make clean`` first), nothing
    changed or missing since.

    Raises
    ------
    ValidationError
        On ``--out``, naming ``target`` and its first offending path.
    """
    target = Path(target)
    with _filesystem(target):
        if not os.path.lexists(target):
            return
        if target.is_symlink() or not target.is_dir():
            raise ValidationError("--out", f"{str(target)!r} exists and is not a folder",
                                  "a new path or a folder previously generated by pjnn_sym")
        if any(target.iterdir()):
            _verify(target, "so pjnn_sym does not replace it")


def _holds_generated(folder: Path) -> bool:
    """Whether ``folder`` holds a pjnn_sym manifest.json, or a SHA256SUMS that lists one."""
    if _is_pjnn_manifest(_read_or_none(folder / MARKER_FILE)):
        return True
    record = _read_or_none(folder / RECORD_FILE)
    try:
        return record is not None and MARKER_FILE in _parse_record(record)
    except ValueError:
        return False


def _name_max(folder: Path) -> int:
    """The longest file name ``folder``'s filesystem takes (255 if it does not say)."""
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def _cwd() -> Path | None:
    """The real current folder; None if it was deleted."""
    try:
        return Path(os.path.realpath(os.getcwd()))
    except FileNotFoundError:
        return None


def _real_path(target: str | os.PathLike, field: str) -> Path:
    """The real, absolute path of ``target``: a link to a folder is followed; a dangling link,
    a link to a non-folder and the filesystem's root are refused."""
    given, path = str(target), Path(target)
    if path.is_symlink():
        if not path.exists():
            raise ValidationError(field, f"{given!r} is a symbolic link to "
                                  f"{os.readlink(path)!r}, which does not exist",
                                  "a link to an existing folder, or a path that is no link")
        if not path.is_dir():
            raise ValidationError(field, f"{given!r} is a symbolic link to "
                                  f"{os.readlink(path)!r}, which is not a folder",
                                  "a link to an existing folder, or a path that is no link")
    resolved = Path(os.path.realpath(path))
    if resolved == resolved.parent:
        raise ValidationError(field, f"{given!r} is the root of the filesystem",
                              "a folder below it, e.g. generated/<name>")
    return resolved


def _nearest_ancestor(resolved: Path, given: str, field: str) -> Path:
    """The nearest existing ancestor of ``resolved``; refused if an ancestor is a file or a
    generated folder."""
    nearest = Path(resolved.anchor)
    for ancestor in reversed(resolved.parents):
        if not os.path.lexists(ancestor):
            break
        if not ancestor.is_dir():
            raise ValidationError(field, f"{given!r} is under {str(ancestor)!r}, which is a "
                                  "file, not a folder", _ADVICE[errno.ENOTDIR])
        if _holds_generated(ancestor):
            raise ValidationError(field, f"{given!r} is inside {str(ancestor)!r}, a folder "
                                  "generated by pjnn_sym (its regeneration would delete it)",
                                  f"a {field} outside every generated folder")
        nearest = ancestor
    return nearest


def _check_writable(folder: Path, given: str, field: str) -> None:
    """Refuse ``given`` if the existing folder ``folder`` (it or an ancestor) is not writable."""
    if not os.access(folder, os.W_OK | os.X_OK):
        reason = ("its filesystem is read-only" if os.statvfs(folder).f_flag & os.ST_RDONLY
                  else "permission denied")
        raise ValidationError(field, f"{given!r} cannot be written: {str(folder)!r} is not "
                              f"writable ({reason})", f"a {field} in a folder you may write to")


def _check_path_value(value: object, field: str) -> None:
    """Refuse what cannot be a path at all: not a str or os.PathLike (bytes included), empty,
    or holding a NUL byte."""
    if not isinstance(value, (str, os.PathLike)) or isinstance(value, bytes):
        raise ValidationError(field, f"{value!r} is not a path", "a str or pathlib.Path")
    text = os.fspath(value)
    if not isinstance(text, str) or not text or "\x00" in text:
        raise ValidationError(field, f"{text!r} is not a usable path",
                              "a non-empty path without NUL bytes")


def _resolve(target: str | os.PathLike, replace: bool = True) -> Path:
    """The real, absolute path to write ``target`` to, after every check on the path itself
    (not on what the folder holds: that is :func:`check_target`); without ``replace`` (files
    added into the folder), only those that do not concern staging beside it and swapping it."""
    _check_path_value(target, "--out")
    given = str(target)
    with _filesystem(target):
        resolved = _real_path(target, "--out")
        nearest = _nearest_ancestor(resolved, given, "--out")
        if not replace:
            return resolved
        if len(os.fsencode(resolved.name)) + _STAGING_ROOM > _name_max(nearest):
            raise ValidationError("--out", f"the name {resolved.name!r} of {given!r} is too long "
                                  "for its staging folder beside it", _ADVICE[errno.ENAMETOOLONG])
        _check_writable(nearest, given, "--out")
        if os.path.lexists(resolved):
            if not resolved.is_dir():
                raise ValidationError("--out", f"{given!r} exists and is not a folder",
                                      "a new path or a folder previously generated by pjnn_sym")
            cwd = _cwd()
            if cwd is not None and (resolved == cwd or resolved in cwd.parents):
                raise ValidationError("--out", f"{given!r} is the current folder or holds it: "
                                      "replacing it would leave you in a deleted folder",
                                      "running pjnn-sym from outside it, e.g. from the "
                                      "repository with --out generated/<name>")
    return resolved


def prepare_plain_folder(folder: str | os.PathLike, field: str = "--out") -> Path:
    """Check a plain output folder (a campaign's, ``inspect --plots``) before any expensive
    work; the path to write into. Nothing is written.

    Refused: a dangling link or a link to a non-folder, a path that exists and is not a folder,
    a path under a file, a generated folder or a path inside one (its files are written by
    :func:`write_tree_atomically` or :func:`add_files`, which record them), and a folder (or,
    if it does not exist, its nearest existing ancestor) that is not writable.

    Returns
    -------
    Path
        The absolute path, symbolic links resolved.

    Raises
    ------
    ValidationError
        On ``field``, naming the path and what would be valid.
    """
    _check_path_value(folder, field)
    given = str(folder)
    with _filesystem(folder, field):
        resolved = _real_path(folder, field)
        nearest = _nearest_ancestor(resolved, given, field)
        if os.path.lexists(resolved):
            if not resolved.is_dir():
                raise ValidationError(field, f"{given!r} exists and is not a folder",
                                      "a new path or a folder")
            if _holds_generated(resolved):
                raise ValidationError(field, f"{given!r} is a folder generated by pjnn_sym, "
                                      "whose files pjnn_sym records as it writes them",
                                      f"a {field} outside every generated folder")
            nearest = resolved
        _check_writable(nearest, given, field)
    return resolved


def generated_folder_of(path: str | os.PathLike) -> Path | None:
    """The folder pjnn_sym generated that holds ``path`` (or is it), real and absolute: the
    nearest that holds a pjnn_sym ``manifest.json`` or a ``SHA256SUMS`` listing one; None if
    there is none. Whether its record holds is for :func:`add_files` to check."""
    resolved = Path(os.path.realpath(path))
    for folder in (resolved, *resolved.parents):
        if folder.is_dir() and _holds_generated(folder):
            return folder
    return None


@contextlib.contextmanager
def _locked(parent: Path, name: str) -> Iterator[None]:
    """Hold the lock of the writers of ``parent/name`` (blocks until the previous one is done)."""
    # flock on a descriptor of the parent folder itself, which Linux and the BSDs allow: no lock
    # file is left in the parent, and none has to be removed (removing one races: a writer
    # waiting on the unlinked file and a newcomer locking a fresh file of the same name would
    # both go ahead). It serialises every writer in the parent, not only those of ``name``:
    # coarse, but a write takes a second. Where a folder cannot be flocked (NFS emulates flock
    # by POSIX locks, which need a descriptor open for writing), ``.<name>.lock`` is locked
    # instead and left in place, for the same reason.
    fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
    except OSError as error:
        os.close(fd)
        if error.errno not in (errno.EBADF, errno.EINVAL, errno.ENOLCK, errno.EOPNOTSUPP):
            raise
        fd = os.open(parent / f".{name}.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except BaseException:
            os.close(fd)
            raise
    except BaseException:
        os.close(fd)
        raise
    try:
        yield
    finally:
        os.close(fd)  # releases the lock


def prepare_target(target: str | os.PathLike) -> Path:
    """Check the output folder ``target`` before any expensive work; the path to write it to.

    A symbolic link to a folder is written through (the real folder is replaced, the link keeps
    working). Refused: a dangling link or a link to a non-folder, a path under a file or inside
    a folder pjnn_sym generated, a parent (nearest existing ancestor) that is not writable, the
    current folder or one holding it, a name too long to stage beside, and what
    :func:`check_target` refuses. Nothing is written. Every writer of this module runs the same
    check again under the writers' lock.

    Returns
    -------
    Path
        The absolute path, symbolic links resolved, to write to.

    Raises
    ------
    ValidationError
        On ``--out``, naming the path and what would be valid (also for filesystem faults).
    """
    resolved = _resolve(target)
    with _filesystem(target):
        if resolved.parent.is_dir():
            with _locked(resolved.parent, resolved.name):  # not half-way through add_files
                check_target(resolved)
    return resolved


def _leftovers(parent: Path, name: str, suffixes: str = "new|old") -> list[Path]:
    """The staging (``.new``) and retired (``.old``) siblings of ``parent/name`` that this
    module names ``.<name>.pjnn-<8 random characters>.new|old`` (tempfile's names)."""
    pattern = re.compile(rf"\.{re.escape(name)}\.{_RANDOM}\.(?:{suffixes})")
    return [parent / entry for entry in sorted(os.listdir(parent)) if pattern.fullmatch(entry)]


def _restore_retired(target: Path) -> None:
    """Put back the old folder of a run killed between its two renames: ``target`` missing, its
    retired copy ``.<name>.*.old`` intact (the newest, if several)."""
    if os.path.lexists(target):
        return
    retired = [path for path in _leftovers(target.parent, target.name, "old")
               if is_generated_folder(path)]
    if retired:
        os.rename(max(retired, key=lambda path: path.lstat().st_ctime_ns), target)


def _remove_leftovers(target: Path) -> None:
    """Remove what killed runs left beside ``target``: staging and retired folders (or files)."""
    for path in _leftovers(target.parent, target.name):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _write_synced(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def write_file_atomically(path: str | os.PathLike, data: bytes) -> Path:
    """Write one file atomically: a temporary file ``.<name>.<random>.new`` in the same folder,
    then a rename (filesystem faults raise :class:`OutputError`)."""
    path = Path(path)
    with _filesystem(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, staging = tempfile.mkstemp(prefix=f".{path.name}.{_MARK}", suffix=".new",
                                           dir=path.parent)
        try:
            with os.fdopen(handle, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
            os.chmod(staging, 0o644)
            os.replace(staging, path)
        finally:
            if os.path.exists(staging):
                os.remove(staging)
    return path


def _carried(folder: Path, record: Mapping[str, str], files: Mapping[str, bytes],
             keep: tuple[str, ...], keep_if_same: str | None) -> dict[str, bytes]:
    """The recorded files of the old ``folder`` under the entries ``keep`` that ``files``
    writes nothing at or under, with their recorded bytes (none unless the old folder's
    ``keep_if_same`` had the bytes ``files`` gives it)."""
    if keep_if_same is not None and record.get(keep_if_same) != _hash(files[keep_if_same]):
        return {}
    carried = {}
    for entry in keep:
        if any(relative == entry or relative.startswith(f"{entry}/") for relative in files):
            continue
        for relative, digest in sorted(record.items()):
            if relative == entry or relative.startswith(f"{entry}/"):
                data = (folder / relative).read_bytes()
                if _hash(data) != digest:
                    raise ValidationError("--out", f"{relative!r} in {str(folder)!r} was changed "
                                          "while being carried over (hash differs)",
                                          "an unchanged folder: run again, without editing "
                                          "it meanwhile")
                carried[relative] = data
    return carried


def _swap(staging: Path, target: Path) -> None:
    """Put the folder ``staging`` at ``target`` by renames on one filesystem, removing the old
    ``target`` (put back if the second rename fails)."""
    if not os.path.lexists(target):
        os.rename(staging, target)
        return
    retired = Path(tempfile.mkdtemp(prefix=f".{target.name}.{_MARK}", suffix=".old",
                                     dir=target.parent))
    os.rmdir(retired)
    os.rename(target, retired)
    try:
        os.rename(staging, target)
    except BaseException:
        os.rename(retired, target)
        raise
    shutil.rmtree(retired, ignore_errors=True)  # what a fault leaves, the next writer removes


def write_tree_atomically(target: str | os.PathLike, files: Mapping[str, bytes],
                          keep: tuple[str, ...] = (), keep_if_same: str | None = None) -> Path:
    """Write ``files`` (relative path → bytes) as the generated folder ``target``, atomically,
    with its record ``SHA256SUMS`` written last.

    ``target`` is checked by :func:`prepare_target` (before anything is written, and again under
    the writers' lock). Under the lock, the leftovers of killed runs beside ``target`` are
    removed; everything is written to a staging sibling, then the old folder is swapped out by
    two renames and removed. On any error the old folder is left as it was and the staging is
    removed. The recorded files of the old folder under the entries ``keep`` (e.g. the study's
    ``report.md`` and ``plots``) are carried over, and recorded again, unless ``files`` writes
    something at or under the entry, or the old folder's ``keep_if_same`` (a path of ``files``)
    had other bytes.

    Parameters
    ----------
    target : path
        The folder; a symbolic link to a folder is written through.
    files : mapping of str to bytes
        The folder's files; ``manifest.json`` must be a pjnn_sym manifest.
    keep : tuple of str
        Entries of the old folder to carry over.
    keep_if_same : str, optional
        Carry ``keep`` only if this file is unchanged (e.g. ``"manifest.json"``).

    Returns
    -------
    Path
        ``target`` as given.

    Raises
    ------
    ValidationError
        On ``--out`` for a refused target or a filesystem fault (:class:`OutputError`); on
        ``files`` or ``keep`` for paths that are not relative.
    """
    _check_files(files)
    if not _is_pjnn_manifest(files.get(MARKER_FILE)):
        raise ValidationError("files", f"{MARKER_FILE} is missing or is not a pjnn_sym manifest",
                              f"a {MARKER_FILE} whose generator.name is {GENERATOR!r}")
    for entry in keep:
        _check_relative(entry, "keep")
    if keep_if_same is not None and keep_if_same not in files:
        raise ValidationError("keep_if_same", f"{keep_if_same!r} is not in files",
                              "a path of files, e.g. 'manifest.json'")
    resolved = prepare_target(target)
    with _filesystem(target):
        resolved.parent.mkdir(parents=True, exist_ok=True)
        with _locked(resolved.parent, resolved.name):
            if _resolve(target) != resolved:
                raise ValidationError("--out", f"{str(target)!r} changed while being written "
                                      f"(it led to {str(resolved)!r})",
                                      "a path that stays put: run again")
            _restore_retired(resolved)
            check_target(resolved)
            _remove_leftovers(resolved)
            record = read_record(resolved) if (resolved / RECORD_FILE).is_file() else {}
            tree = {**files, **_carried(resolved, record, files, keep, keep_if_same)}
            staging = Path(tempfile.mkdtemp(prefix=f".{resolved.name}.{_MARK}", suffix=".new",
                                            dir=resolved.parent))
            try:
                for relative, data in sorted(tree.items()):
                    _write_synced(staging / relative, data)
                _write_synced(staging / RECORD_FILE, format_record(tree))
                os.chmod(staging, 0o755)
                _swap(staging, resolved)
            except BaseException:
                shutil.rmtree(staging, ignore_errors=True)
                raise
    return Path(target)


def add_files(target: str | os.PathLike, files: Mapping[str, bytes]) -> Path:
    """Write ``files`` (relative path → bytes) into the generated folder ``target`` and record
    them in its ``SHA256SUMS``, e.g. ``plots/c_demo.png`` of ``pjnn-sym plot-demo``.

    Under the writers' lock, each file is written by :func:`write_file_atomically`, then
    ``SHA256SUMS``. The folder's record must hold (every recorded file intact, a pjnn_sym
    manifest); paths it does not record (what ``make`` built) are allowed and left alone, but
    never overwritten. A recorded file may be replaced; ``manifest.json`` may not.

    Returns
    -------
    Path
        ``target`` as given.

    Raises
    ------
    ValidationError
        On ``--out`` if ``target`` is not a generated folder, or would lose a file pjnn_sym did
        not write, or for a filesystem fault; on ``files`` for a path that is not relative.
    """
    _check_files(files)
    if MARKER_FILE in files:
        raise ValidationError("files", f"{MARKER_FILE} would change the folder's design",
                              "other paths (regenerate the folder to change its manifest)")
    resolved = _resolve(target, replace=False)
    where = str(target)
    with _filesystem(target):
        if not resolved.is_dir():
            raise ValidationError("--out", f"{where!r} does not exist", "a folder generated by "
                                  "pjnn_sym (run pjnn-sym generate first)")
        with _locked(resolved.parent, resolved.name):
            record = _verify(resolved, "so pjnn_sym does not add to it", foreign_ok=True)
            entries = _entries(resolved)
            for relative in sorted(files):
                clash = next((folder for folder in _ancestors(relative)
                              if entries.get(folder, "dir") != "dir"), None)
                if clash is not None:
                    raise ValidationError("--out", f"{where!r} holds {clash!r}, which is not a "
                                          f"folder, where {relative!r} goes",
                                          f"a folder there: move {clash!r} out of it")
                kind = entries.get(relative)
                if kind is not None and (kind != "file" or relative not in record):
                    raise ValidationError("--out", f"{where!r} holds {relative!r}, which "
                                          "pjnn_sym did not write, so it is not overwritten",
                                          f"no file there: move {relative!r} out of it, "
                                          "or write elsewhere")
            _remove_leftovers(resolved)
            for relative, kind in entries.items():
                if (kind == "file" and relative not in record
                        and _STALE_FILE.fullmatch(relative.rsplit("/", 1)[-1])):
                    (resolved / relative).unlink()
            for relative, data in sorted(files.items()):
                write_file_atomically(resolved / relative, data)
                record[relative] = _hash(data)
            write_file_atomically(resolved / RECORD_FILE, _format_digests(record))
    return Path(target)
