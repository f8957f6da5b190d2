"""Atomic output: after any failure, signal or crash a folder holds the old output or the new.

- :func:`atomic_path` writes one file: into a temporary file beside it, which is fsynced,
  renamed onto the destination, and the folder fsynced.
- :func:`output_set` writes several files as a unit (a command's series and metrics, a
  table's reports, figures and tables): the command writes them into a hidden staging
  folder, which is committed in one step. Into a folder that does not exist yet the
  staging folder is renamed as a whole; into an existing folder the files are moved in
  under a journal, with SIGINT and SIGTERM held until the commit ends, and a commit cut
  short by SIGKILL or a power loss is finished by the next :func:`output_set` on that
  folder (or rolled back, from hard links of the old files, when it cannot be finished).
- :func:`check_output` checks before a command's work that a path can be written, so the
  command fails in a second rather than after its computation.

Temporary files and staging folders are hidden and named after the writer's PID,
``.NAME.agcctl-PID-XXXXXXXX.tmp``: every later write into the same folder removes those
whose process is gone (:func:`sweep_orphans`). Files are created with mode ``0o666`` and
folders with ``0o777``, less the umask. Errors are :class:`agcctl.errors.OutputError`: one
line naming the destination and the operating system's reason.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import signal
import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from agcctl.errors import OutputError, os_reason
from agcctl.json_text import finite_json_text

__all__ = ["BACKUP_DIR", "FAULT_ENV", "JOURNAL_PATTERN", "TEMP_PATTERN", "atomic_path",
           "check_output", "check_outputs", "output_error", "output_set", "pid_alive", "recover",
           "signals_held", "sweep_orphans", "write_text_atomic"]

TEMP_PATTERN = re.compile(r"^\.(?P<base>.+)\.agcctl-(?P<pid>\d+)-[0-9a-f]{8}\.tmp$")
"""Names of temporary files, staging and probe folders: ``.NAME.agcctl-PID-XXXXXXXX.tmp``."""

JOURNAL_PATTERN = re.compile(r"^\.agcctl-journal-(?P<pid>\d+)-[0-9a-f]{8}\.json$")
"""Names of commit journals of :func:`output_set` (in the destination folder)."""

BACKUP_DIR = ".agcctl-backup"
"""Folder inside a staging folder that keeps hard links of the files a commit replaces."""

FAULT_ENV = "AGCCTL_OUTPUT_FAULT"
"""Test hook: ``POINT[=NAME]:SIGNAL`` makes the process send itself SIGNAL (INT, TERM, KILL)
the first time it reaches POINT: ``temp`` (a file is written to its temporary name, not yet
renamed; NAME is the destination's file name), ``staged`` (every file of a set is staged),
``journal`` (the commit journal is written), ``renamed`` (the first file of a set is in
place, the others not yet)."""

_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_fault_fired = False
_kept_stages: set[Path] = set()
"""Staging folders that a failed commit's journal still needs (kept for the next run)."""


# ---------------------------------------------------------------------- errors and names
@contextlib.contextmanager
def output_error(path: str | os.PathLike[str]) -> Iterator[None]:
    """Turn an ``OSError`` inside the block into an :class:`OutputError` naming ``path``."""
    try:
        yield
    except OutputError:
        raise
    except OSError as exc:
        reason = os_reason(exc)
        name = exc.filename
        if name is not None and Path(name) != Path(path) and not TEMP_PATTERN.match(
                Path(name).name) and BACKUP_DIR not in Path(name).parts:
            reason = f"{name}: {reason}"
        raise OutputError(f"cannot write {path}: {reason}") from exc


def _temp_name(base: str) -> str:
    return f".{base}.agcctl-{os.getpid()}-{secrets.token_hex(4)}.tmp"


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this machine (a zombie counts as gone)."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[:1] not in (["Z"], ["X"])


def sweep_orphans(folder: str | os.PathLike[str], keep: Sequence[str] = ()) -> list[Path]:
    """Remove the temporary files and staging folders in ``folder`` whose writer is gone.

    Args:
        folder: The folder to clean (nothing happens if it cannot be listed).
        keep: Names to leave (staging folders that an unfinished journal still needs).

    Returns:
        What was removed.

    """
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        match = TEMP_PATTERN.match(entry.name)
        if match is None or entry.name in keep or pid_alive(int(match["pid"])):
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
        except OSError:
            continue
        removed.append(Path(entry.path))
    return removed


def _fault(point: str, name: str | None = None) -> None:
    """The :data:`FAULT_ENV` test hook."""
    global _fault_fired
    spec = os.environ.get(FAULT_ENV)
    if not spec or _fault_fired:
        return
    where, _, sig = spec.rpartition(":")
    want, _, want_name = where.partition("=")
    if want != point or (want_name and want_name != name):
        return
    _fault_fired = True
    os.kill(os.getpid(), getattr(signal, f"SIG{sig.upper().removeprefix('SIG')}"))


# ---------------------------------------------------------------------- fsync, signals
def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    """Fsync a folder (its entries); file systems that cannot are skipped."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF, errno.EROFS):
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP for the block, then deliver the first that came.

    Outside the main thread (where Python cannot set handlers) the block runs as is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {}
    for sig in _HELD_SIGNALS:
        with contextlib.suppress(ValueError, OSError):
            previous[sig] = signal.signal(sig, lambda signum, _frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if pending:
            signal.raise_signal(pending[0])


@contextlib.contextmanager
def _folder_locked(folder: Path) -> Iterator[bool]:
    """An exclusive ``flock`` on the folder itself; yields whether the file system gave it.

    A commit holds it from its journal's creation to its removal, so a journal found
    while holding it belongs to a process that died (whatever its PID is now).
    """
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            locked = True
        except OSError:  # e.g. NFS without flock on folders
            locked = False
        yield locked
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- checks
def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (stat errors other than ENOENT raise)."""
    while not os.path.lexists(path):
        if path.parent == path:
            break
        path = path.parent
    os.stat(path)  # e.g. a folder above it that may not be searched: EACCES
    return path


def _check_folder_for(path: Path, folder: Path) -> Path:
    """Check that ``folder`` is or can become a folder; return its nearest existing part."""
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise OutputError(f"cannot write {path}: {existing} is a file, not a folder")
    return existing


def _probe(path: Path, folder: Path) -> None:
    """Create and remove a hidden folder in ``folder``: may this process write there?"""
    probe = folder / _temp_name("probe")
    try:
        os.mkdir(probe)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: cannot create files in {folder} "
                          f"({os_reason(exc)})") from None
    with contextlib.suppress(OSError):
        os.rmdir(probe)


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name the same file (links included; by path if one is absent)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def check_output(path: str | os.PathLike[str], *, folder: bool = False,
                 inputs: Iterable[str | os.PathLike[str] | None] = ()) -> None:
    """Check that ``path`` can be written, before any work: fail early with one line.

    Nothing is created (a hidden probe folder is made and removed again).

    Args:
        path: The file (or with ``folder``, the folder) a command will write.
        folder: ``path`` is an output folder rather than a file.
        inputs: Files the command reads (None entries are skipped); writing over one of
            them is refused, since the input would be lost.

    Raises:
        OutputError: If ``path`` is one of the ``inputs``, a file is where a folder goes
            (the path or a folder above it), a folder is where the file goes, or the folder
            cannot be written (permissions, a read-only file system, ``/proc``, ...).

    """
    path = Path(path)
    for source in inputs:
        if source is not None and _same_file(path, Path(source)):
            raise OutputError(f"cannot write {path}: it is the input file {source}; "
                              "write the output to another path")
    with output_error(path):
        if folder:
            if os.path.lexists(path) and not path.is_dir():
                raise OutputError(f"cannot write {path}: it is a file, not a folder")
            where = path
        else:
            if path.is_dir():
                raise OutputError(f"cannot write {path}: it is a folder, not a file")
            where = path.parent
        _probe(path, _check_folder_for(path, where))


def check_outputs(*paths: str | os.PathLike[str],
                  inputs: Iterable[str | os.PathLike[str] | None] = ()) -> None:
    """:func:`check_output` of every file in ``paths``, none of them one of ``inputs``."""
    inputs = list(inputs)
    for path in paths:
        check_output(path, inputs=inputs)


# ---------------------------------------------------------------------- one file
def _create_temp(folder: Path, base: str) -> Path:
    """Create an empty temporary file (mode 0o666 less the umask) in ``folder``."""
    while True:
        tmp = folder / _temp_name(base)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``.

    The temporary file is in the same folder, so the final ``os.replace`` is atomic; it is
    fsynced before and the folder after. On an exception or a signal the temporary file is
    removed and ``path`` is left untouched; one left by a killed process is removed by the
    next write into that folder.

    Args:
        path: The destination file; its folder is created if needed.

    Yields:
        The temporary path to write to (an empty file with the umask's mode).

    Raises:
        OutputError: If the path cannot be written (the message names it and the reason).

    """
    path = Path(path)
    with output_error(path):
        if path.is_dir():
            raise OutputError(f"cannot write {path}: it is a folder, not a file")
        _check_folder_for(path, path.parent)
        path.parent.mkdir(parents=True, exist_ok=True)
        sweep_orphans(path.parent)
        tmp = _create_temp(path.parent, path.name)
    try:
        with output_error(path):
            yield tmp
            _fault("temp", path.name)
            _fsync_file(tmp)
            os.replace(tmp, path)
            _fsync_dir(path.parent)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


# ---------------------------------------------------------------------- a set of files
@contextlib.contextmanager
def output_set(root: str | os.PathLike[str], *, stale: Sequence[str] = ()) -> Iterator[Path]:
    """Write a set of files into ``root`` as a unit: yield a staging folder to write into.

    Write every file of the set under the yielded folder, with the names (and subfolders)
    they are to have under ``root``. When the block ends normally the set is committed:
    afterwards ``root`` holds every staged file, replacing files of the same name, and
    no longer holds the files that match a ``stale`` pattern but are not in the new set.
    On an exception or a signal nothing in ``root`` changes. See the module docstring
    for how a commit survives signals and crashes.

    Args:
        root: The destination folder (created, with its parents, at the commit).
        stale: Glob patterns, relative to ``root``, of files of the previous set that the
            new set drops (e.g. ``pareto-*.png``); they are removed in the commit.

    Yields:
        The staging folder (hidden, beside or inside ``root``).

    Raises:
        OutputError: If the set cannot be written; ``root`` is then as it was.

    """
    root = Path(root)
    with output_error(root):
        if os.path.lexists(root) and not root.is_dir():
            raise OutputError(f"cannot write {root}: it is a file, not a folder")
        home = _check_folder_for(root, root)
        if home == root:
            recover(root)
        else:
            sweep_orphans(home)
        sweep_orphans(root.parent if os.path.isdir(root.parent) else home)
        stage = home / _temp_name("set")
        os.mkdir(stage)
    try:
        yield stage
        _fault("staged")
        with output_error(root):
            _commit(stage, root, stale)
    finally:
        if stage not in _kept_stages:
            shutil.rmtree(stage, ignore_errors=True)


def _files(stage: Path) -> list[str]:
    """Relative names of the files under a staging folder (not its backups or temps)."""
    names = []
    for folder, dirs, files in os.walk(stage):
        dirs[:] = sorted(d for d in dirs if d != BACKUP_DIR or Path(folder) != stage)
        names += [Path(folder, f).relative_to(stage).as_posix() for f in sorted(files)
                  if not TEMP_PATTERN.match(f)]
    return names


def _commit(stage: Path, root: Path, stale: Sequence[str]) -> None:
    members = _files(stage)
    for name in members:
        _fsync_file(stage / name)
    for folder, _, _ in os.walk(stage):
        _fsync_dir(Path(folder))
    if not os.path.lexists(root):  # a new folder: one rename
        root.parent.mkdir(parents=True, exist_ok=True)
        with signals_held():
            os.rename(stage, root)
            _fsync_dir(root.parent)
        return
    for name in members:
        target = root / name
        if target.is_dir():
            raise OutputError(f"cannot write {target}: it is a folder, not a file")
        _check_folder_for(target, target.parent)
    removals = sorted({p.relative_to(root).as_posix() for pattern in stale
                       for p in root.glob(pattern) if p.is_file() or p.is_symlink()}
                      - set(members))
    with _folder_locked(root):
        for name in members:
            (root / name).parent.mkdir(parents=True, exist_ok=True)
        existed = [n for n in members + removals if os.path.lexists(root / n)]
        backed_up = _back_up(stage, root, existed)
        with signals_held():
            journal = _write_journal(root, {"stage": stage.name, "members": members,
                                            "removals": removals, "existed": existed,
                                            "backed_up": backed_up})
            _fault("journal")
            try:
                _roll_forward(stage, root, members, removals, fault=True)
            except OSError:
                _kept_stages.add(stage)  # the journal needs it, unless the roll-back works
                if backed_up:
                    with contextlib.suppress(OSError):
                        _roll_back(stage, root, members, removals, existed)
                        journal.unlink()
                        _kept_stages.discard(stage)
                raise
            journal.unlink()
            _fsync_dir(root)


def _back_up(stage: Path, root: Path, names: list[str]) -> bool:
    """Hard-link the files a commit replaces or removes into the staging folder.

    Returns:
        True when every one is linked, so that the commit can be rolled back.

    """
    for name in names:
        link = stage / BACKUP_DIR / name
        try:
            link.parent.mkdir(parents=True, exist_ok=True)
            if not os.path.lexists(link):
                os.link(root / name, link, follow_symlinks=False)
        except OSError:
            return False
    return True


def _write_journal(root: Path, entry: dict) -> Path:
    path = root / f".agcctl-journal-{os.getpid()}-{secrets.token_hex(4)}.json"
    tmp = _create_temp(root, path.name)
    try:
        tmp.write_text(finite_json_text(entry, str(path), indent=None), encoding="utf-8")
        _fsync_file(tmp)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
    _fsync_dir(root)
    return path


def _roll_forward(stage: Path, root: Path, members: list[str], removals: list[str],
                  fault: bool = False) -> None:
    """Move the staged files into place and drop the removals (idempotent)."""
    for name in members:
        source = stage / name
        if os.path.lexists(source):  # not yet moved (a recovery may find some moved)
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(source, root / name)
            if fault:
                _fault("renamed")
    for name in removals:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(root / name)
    for folder in sorted({(root / n).parent for n in members + removals}):
        _fsync_dir(folder)


def _roll_back(stage: Path, root: Path, members: list[str], removals: list[str],
               existed: list[str]) -> None:
    """Put back the old files of a commit from their hard links (see :func:`_back_up`)."""
    for name in members + removals:
        if name in members and os.path.lexists(stage / name):
            continue  # never moved in
        backup = stage / BACKUP_DIR / name
        if name in existed:
            if os.path.lexists(backup):
                os.replace(backup, root / name)
        else:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(root / name)
    _fsync_dir(root)


def recover(root: str | os.PathLike[str]) -> None:
    """Finish (or roll back) the commits in ``root`` that a killed process left, then clean.

    Called by :func:`output_set` for its folder; best effort: a commit that can be neither
    finished nor rolled back now is left (with its staging folder) for the next run, and a
    commit whose writer is alive is left alone.

    Args:
        root: An output folder.

    """
    root = Path(root)
    try:
        journals = sorted(e.name for e in os.scandir(root) if JOURNAL_PATTERN.match(e.name))
    except OSError:
        journals = []
    unfinished = []
    if journals:
        with _folder_locked(root) as locked:
            for name in journals:
                match = JOURNAL_PATTERN.match(name)
                try:
                    if locked or not pid_alive(int(match["pid"])):
                        _finish(root, root / name)
                        continue
                except (OSError, ValueError, KeyError, TypeError):
                    pass
                with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                    unfinished.append(Path(json.loads(
                        (root / name).read_text(encoding="utf-8"))["stage"]).name)
    sweep_orphans(root, keep=unfinished)


def _finish(root: Path, journal: Path) -> None:
    entry = json.loads(journal.read_text(encoding="utf-8"))
    stage = root / Path(entry["stage"]).name
    members, removals = list(entry["members"]), list(entry["removals"])
    try:
        _roll_forward(stage, root, members, removals)
    except OSError:
        if not entry.get("backed_up"):
            raise
        _roll_back(stage, root, members, removals, list(entry["existed"]))
    journal.unlink()
    _fsync_dir(root)
    shutil.rmtree(stage, ignore_errors=True)
