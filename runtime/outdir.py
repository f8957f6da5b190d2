"""Ownership of a replay's output folder: one run at a time.

A run takes an exclusive ``fcntl.flock`` on the lock file :data:`LOCK_FILE` inside the
folder before it reads or writes anything there, and writes its PID into it. The kernel
releases the lock when the process ends in any way (SIGKILL included), so a killed run
never blocks the next one; a second run while the first is alive is refused with one line
naming the folder and the owner's PID. The owner removes the lock file when it is done.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from pathlib import Path

from agcctl.errors import AgcctlError

__all__ = ["FolderLock", "LOCK_FILE"]

LOCK_FILE = ".replay.lock"
"""The lock file inside the output folder (present while a run owns it)."""

_OWNER_WAIT_S = 0.5
"""How long a refused run waits for the owner's PID to appear in a just-created lock file."""


class FolderLock:
    """An output folder owned by this process (see :meth:`acquire`)."""

    def __init__(self, folder: Path, fd: int, created_folder: bool) -> None:
        self.folder = folder
        self.path = folder / LOCK_FILE
        self.created_folder = created_folder
        self._fd: int | None = fd

    @classmethod
    def acquire(cls, folder: Path, *, create: bool) -> FolderLock:
        """Own ``folder`` (exclusive, non-blocking), creating it if ``create``.

        Args:
            folder: The output folder.
            create: Create the folder if it does not exist (a fresh replay); otherwise a
                missing folder is an error (a resume).

        Returns:
            The lock; :meth:`release` it.

        Raises:
            AgcctlError: If another process owns the folder (the message gives its PID),
                or the folder is missing (``create`` false) or cannot be created or locked.

        """
        created_folder = False
        if not folder.is_dir():
            if not create:
                raise AgcctlError(f"{folder}: no replay to resume (no such folder)")
            try:
                folder.mkdir(parents=True)
                created_folder = True
            except FileExistsError:
                if not folder.is_dir():
                    raise AgcctlError(f"{folder}: exists and is not a folder") from None
            except OSError as exc:
                raise AgcctlError(f"{folder}: cannot create the output folder: "
                                  f"{exc.strerror}") from None
        path = folder / LOCK_FILE
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise AgcctlError(f"{path}: cannot open the lock file: {exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = _owner(fd)
                os.close(fd)
                raise AgcctlError(
                    f"{folder}: in use by another replay (PID {owner}); wait for it to end or "
                    "stop it, or choose another --out") from None
            except OSError as exc:
                os.close(fd)
                raise AgcctlError(f"{path}: cannot lock: {exc.strerror}") from None
            if _same_file(path, fd):
                break
            os.close(fd)  # its owner removed it between our open and flock: take a new one
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return cls(folder, fd, created_folder)

    def release(self) -> None:
        """Remove the lock file and unlock (and remove the folder if this run made it empty)."""
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None
        if self.created_folder:
            with contextlib.suppress(OSError):
                self.folder.rmdir()  # only if empty (a fresh run that never started)


def _same_file(path: Path, fd: int) -> bool:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)


def _owner(fd: int) -> str:
    """The PID written in a lock file that another process holds."""
    end = time.monotonic() + _OWNER_WAIT_S
    while True:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        if text.isdigit() or time.monotonic() >= end:
            return text if text.isdigit() else "unknown"
        time.sleep(0.02)
