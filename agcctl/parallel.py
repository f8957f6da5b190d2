"""Run independent chunks of work on local threads or on a Dask cluster, results in order.

Both executors call the same module-level function on the same chunks and return the
results in chunk order, so a computation that reduces them in that order gives the same
numbers bit for bit on any number of workers and on either executor (on the same machine).
The compiled kernels release the GIL, so local threads run on all cores; work that holds
the GIL (the MPC's Python loop) asks for local processes instead (``processes=True``).
"""

from __future__ import annotations

import asyncio
import gc
import itertools
import multiprocessing
import os
import pickle
import queue
import re
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from agcctl.errors import AgcctlError
from agcctl.plugins import load_module, loaded_modules

__all__ = ["CLUSTER_POLL_S", "DaskExecutor", "Executor", "LocalExecutor", "SCHEDULER_SCHEMES",
           "SCHEDULER_TIMEOUT_S", "available_cores", "check_scheduler_address", "make_executor",
           "progress_enabled"]

SCHEDULER_TIMEOUT_S = 3.0
"""How long to wait for a Dask scheduler to answer before giving up."""

CLUSTER_POLL_S = 0.5
"""How often :meth:`DaskExecutor.map` checks the cluster while no chunk finishes."""

SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
"""Protocols of a scheduler address (``tcp`` when the address has none)."""

_ADDRESS = re.compile(r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?"
                      r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9._-]*[A-Za-z0-9])?)"
                      r":(?P<port>[0-9]{1,5})$")


def available_cores() -> int:
    """Number of CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def progress_enabled(requested: bool) -> bool:
    """Progress bars are shown when requested, stderr is a terminal and this is no worker.

    A worker process (of :meth:`LocalExecutor.map` with ``processes`` or of a Dask
    nanny) shows none: its bar would share the terminal line of the others; the command's
    own bar counts the chunks as they finish.
    """
    return requested and sys.stderr.isatty() and multiprocessing.parent_process() is None


class Executor(Protocol):
    """Maps a function over chunks; ``shared`` arguments are the same for every chunk.

    Attributes:
        workers: Chunks that run at once.
        remote: The chunks run on other machines' workers (a Dask cluster): callers may
            submit from several threads at once to keep them all busy.
    """

    workers: int
    remote: bool

    def map(self, fn: Callable[..., Any], shared: Sequence[Any], chunks: Sequence[tuple],
            sizes: Sequence[int], desc: str, progress: bool, *, processes: bool = False,
            unit: str = "win") -> list[Any]:
        """Return ``[fn(*shared, *chunk) for chunk in chunks]``, in chunk order.

        ``sizes`` are the chunks' weights on the progress bar (in ``unit``); ``processes``
        asks for local processes instead of threads (for work that holds the GIL; then
        ``fn`` and the arguments must pickle).
        """

    def close(self) -> None:
        """Release the executor's resources."""


class LocalExecutor:
    """Threads in this process (all cores by default).

    Args:
        workers: Number of threads; None means every available core.

    """

    remote = False

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise AgcctlError(f"--workers = {workers}: expected a positive integer")
        self.workers = workers or available_cores()

    def map(self, fn: Callable[..., Any], shared: Sequence[Any], chunks: Sequence[tuple],
            sizes: Sequence[int], desc: str, progress: bool, *, processes: bool = False,
            unit: str = "win") -> list[Any]:
        """Run the chunks on a thread pool, or with ``processes`` a process pool.

        See :class:`Executor`. On Ctrl-C (or any exception) the queued chunks are
        cancelled at once: only the chunks already running on threads finish (a fraction
        of a second), not the whole queue; worker processes are terminated.

        With ``processes``, up to ``workers`` fresh interpreters (``spawn``: nothing of
        this process's threads is inherited) run the chunks; a single chunk or a single
        worker runs on a thread of this process instead.
        """
        at_once = min(self.workers, len(chunks))
        if processes and at_once > 1:
            return _process_map(fn, shared, chunks, at_once, _bar(sizes, desc, progress, unit),
                                sizes)
        pool = ThreadPoolExecutor(self.workers)
        done = False
        try:
            with _bar(sizes, desc, progress, unit) as bar:
                futures = {pool.submit(fn, *shared, *chunk): i
                           for i, chunk in enumerate(chunks)}
                for future in as_completed(futures):
                    bar.update(sizes[futures[future]])
                results = [future.result() for future in futures]
            done = True
            return results
        finally:
            pool.shutdown(wait=done, cancel_futures=not done)

    def close(self) -> None:
        """Nothing to release."""


class DaskExecutor:
    """Workers of a ``dask.distributed`` cluster.

    Every wait has a deadline: the connection (the Dask handshake included, which the
    client itself does not bound), the first worker, each scattered array and each answer
    of the scheduler take at most ``timeout_s``; a worker that leaves the cluster while
    chunks are pending, or a lost connection to the scheduler, ends :meth:`map` at once.

    Args:
        address: Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
        timeout_s: Seconds to wait for the scheduler (and for a first worker).

    Raises:
        AgcctlError: If the address is not one (checked before connecting), the scheduler
            does not answer within ``timeout_s`` or has no worker within ``timeout_s``.

    """

    remote = True

    def __init__(self, address: str, timeout_s: float = SCHEDULER_TIMEOUT_S) -> None:
        check_scheduler_address(address)
        self.address, self.timeout_s = address, timeout_s
        _handshake_within(address, timeout_s)
        from dask.distributed import Client

        failure, interrupt = None, None
        try:
            self.client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
        except Exception as exc:  # whatever answers (or not) there, it is no scheduler
            failure = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        except KeyboardInterrupt as exc:
            interrupt = type(exc)
        if failure is not None or interrupt is not None:
            # The half-made Client is only referenced by the exception's traceback, which
            # is gone now: close it while its event loop still runs, instead of in
            # Client.__del__ at exit (a 6-s timeout and a traceback).
            gc.collect()
            if interrupt is not None:
                raise interrupt
            raise AgcctlError(f"--scheduler {address}: no Dask scheduler there (waited up to "
                              f"{timeout_s:g} s; {failure})")
        try:
            self._seen = set(self._workers_now())
            if not self._seen:
                try:
                    self.client.wait_for_workers(1, timeout=timeout_s)
                except TimeoutError:
                    raise AgcctlError(f"--scheduler {address}: the scheduler has no worker "
                                      f"(none joined within {timeout_s:g} s)") from None
                self._seen = set(self._workers_now())
        except BaseException:
            self.client.close()
            raise
        self.workers = max(1, len(self._seen))

    def _workers_now(self) -> dict:
        """The scheduler's workers (address: threads), asked with a deadline."""
        try:
            return self.client.nthreads(callback_timeout=self.timeout_s)
        except (TimeoutError, OSError) as exc:
            raise AgcctlError(f"--scheduler {self.address}: the scheduler did not answer "
                              f"within {self.timeout_s:g} s ({type(exc).__name__})") from None

    def _check_cluster(self) -> None:
        """Refuse to wait on: a lost connection, a worker gone while chunks are pending."""
        if self.client.status != "running":
            raise AgcctlError(f"--scheduler {self.address}: the connection to the scheduler "
                              f"was lost mid-run (client {self.client.status})")
        now = set(self._workers_now())
        lost = sorted(self._seen - now)
        if lost:
            raise AgcctlError(f"--scheduler {self.address}: worker {lost[0]} left the cluster "
                              "mid-run; the command does not wait for the chunks it held")
        self._seen |= now

    def map(self, fn: Callable[..., Any], shared: Sequence[Any], chunks: Sequence[tuple],
            sizes: Sequence[int], desc: str, progress: bool, *, processes: bool = False,
            unit: str = "win") -> list[Any]:
        """Scatter the shared arrays once, run the chunks on the workers; see :class:`Executor`.

        ``processes`` changes nothing: the workers are whatever the cluster runs.

        Raises:
            AgcctlError: A worker left the cluster while chunks were pending, the
                connection to the scheduler was lost, the scheduler stopped answering, or
                a chunk killed every worker that ran it; the message names the address.
        """
        from distributed import CancelledError, KilledWorker

        futures: list = []
        try:
            self._check_cluster()
            shared = [self.client.scatter(a, broadcast=True, timeout=self.timeout_s)
                      if isinstance(a, np.ndarray) else a for a in shared]
            futures = [self.client.submit(fn, *shared, *chunk, pure=False) for chunk in chunks]
            order = {future.key: i for i, future in enumerate(futures)}
            finished: queue.Queue = queue.Queue()
            for future in futures:
                future.add_done_callback(finished.put)
            with _bar(sizes, desc, progress, unit) as bar:
                for _ in futures:
                    while True:
                        try:
                            future = finished.get(timeout=CLUSTER_POLL_S)
                            break
                        except queue.Empty:  # nothing finished lately: is the cluster there?
                            self._check_cluster()
                    bar.update(sizes[order[future.key]])
            return self.client.gather(futures)
        except KilledWorker as exc:
            self._cancel(futures)
            raise AgcctlError(f"--scheduler {self.address}: a chunk killed every worker that "
                              f"ran it ({' '.join(str(exc).split())})") from None
        except (CancelledError, TimeoutError, OSError) as exc:
            self._cancel(futures)
            raise AgcctlError(f"--scheduler {self.address}: the cluster stopped answering "
                              f"mid-run ({type(exc).__name__})") from None
        except BaseException:  # Ctrl-C included: the cluster drops the queued chunks
            self._cancel(futures)
            raise

    def _cancel(self, futures: list) -> None:
        try:
            self.client.cancel(futures)
        except Exception:  # noqa: BLE001 - a lost connection has nothing to cancel
            pass

    def close(self) -> None:
        """Disconnect from the scheduler (the cluster keeps running)."""
        self.client.close()


def _handshake_within(address: str, timeout_s: float) -> None:
    """Connect to ``address`` and complete the Dask handshake within ``timeout_s``, or refuse.

    ``Client(timeout=…)`` bounds the connect but not the handshake after it: a server that
    accepts and never answers would hold the command forever.

    Raises:
        AgcctlError: Naming the address, when nothing answers there or the handshake does
            not end in time.

    """
    from distributed.comm import connect

    async def handshake() -> None:
        comm = await asyncio.wait_for(connect(address, timeout=timeout_s), timeout_s)
        await comm.close()

    pool = ThreadPoolExecutor(1)  # a loop of its own: the caller may run one (a notebook)
    try:
        pool.submit(asyncio.run, handshake()).result()
    except TimeoutError:
        raise AgcctlError(f"--scheduler {address}: no Dask scheduler there (it accepted the "
                          f"connection but did not answer within {timeout_s:g} s)") from None
    except Exception as exc:  # noqa: BLE001 - refused, reset, not Dask: no scheduler
        raise AgcctlError(f"--scheduler {address}: no Dask scheduler there (waited up to "
                          f"{timeout_s:g} s; {type(exc).__name__}: "
                          f"{' '.join(str(exc).split())})") from None
    finally:  # Ctrl-C included: the handshake ends by its own deadline
        pool.shutdown(wait=False)


def check_scheduler_address(address: str) -> None:
    """Refuse a ``--scheduler`` that is no ``[PROTOCOL://]HOST:PORT`` address.

    Raises:
        AgcctlError: Naming the address and the expected form.

    """
    match = _ADDRESS.match(address.strip())
    if (match is None or (match["scheme"] or "tcp").lower() not in SCHEDULER_SCHEMES
            or not 0 < int(match["port"]) < 65536):
        raise AgcctlError(f"--scheduler {address!r}: not a scheduler address; expected "
                          "[PROTOCOL://]HOST:PORT with PROTOCOL one of "
                          f"{', '.join(SCHEDULER_SCHEMES)}, e.g. tcp://10.0.0.5:8786")


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """A :class:`DaskExecutor` for a scheduler address, else a :class:`LocalExecutor`."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)


def _bar(sizes: Sequence[int], desc: str, progress: bool, unit: str = "win") -> tqdm:
    return tqdm(total=int(sum(sizes)), desc=desc, unit=unit, unit_scale=True,
                disable=not progress, leave=False, file=sys.stderr)


_UNGUARDED_EXIT = 3
"""Exit code of a worker process whose import of the main module started workers itself."""


def _run_in_child(conn: Connection, payload: bytes,
                  plugins: Sequence[tuple[str, str]] = ()) -> None:
    """Run the pickled ``(fn, args)`` in a worker; send back ``(True, result)`` or ``(False, exc)``.

    The worker first loads the parent's plug-in modules (``plugins``, from
    :func:`agcctl.plugins.loaded_modules`), so the laws they register are registered here
    too. The work is unpickled here, not by :mod:`multiprocessing` before this runs, so that
    a function whose module cannot be imported in the worker (an import error in a plug-in)
    comes back as one error naming it instead of a traceback and a bare exit code.
    Ctrl-C is left to the parent, which terminates the worker. Progress bars here take a
    thread lock: tqdm's default one is a named semaphore under ``spawn``, which a terminated
    worker could not release (the resource tracker would warn when the command ends).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tqdm.set_lock(threading.RLock())
    try:
        for module, origin in plugins:
            load_module(module, origin)
        fn, args = pickle.loads(payload)
    except AgcctlError as exc:  # a plug-in that does not load here: its own one line
        outcome = (False, exc)
    except Exception as exc:  # noqa: BLE001 - an import error of the work's module
        outcome = (False, AgcctlError(f"worker process: cannot load its work "
                                      f"({type(exc).__name__}: {' '.join(str(exc).split())})"))
    else:
        try:
            outcome = (True, fn(*args))
        except Exception as exc:  # noqa: BLE001 - raised again in the parent
            outcome = (False, exc)
    try:
        conn.send(outcome)
    except Exception as exc:  # noqa: BLE001 - a result that does not pickle
        conn.send((False, AgcctlError(f"worker process: its result cannot be sent back ({exc})")))
    conn.close()


def _no_result(index: int, exitcode: int | None) -> AgcctlError:
    """The error of a worker process that ended without sending its result back."""
    if exitcode == _UNGUARDED_EXIT:
        main = getattr(sys.modules.get("__main__"), "__file__", None) or "the main module"
        return AgcctlError(f"worker process of chunk {index} could not start: {main} starts "
                           "worker processes when it is imported; put its work under "
                           "'if __name__ == \"__main__\":'")
    how = (f"killed by {signal.Signals(-exitcode).name}" if exitcode is not None
           and exitcode < 0 and -exitcode in signal.valid_signals() else f"exit code {exitcode}")
    return AgcctlError(f"worker process of chunk {index} ended without a result ({how}; "
                       "killed, out of memory, or a crash)")


def _process_map(fn: Callable[..., Any], shared: Sequence[Any], chunks: Sequence[tuple],
                 workers: int, bar: tqdm, sizes: Sequence[int]) -> list[Any]:
    """Return ``[fn(*shared, *chunk) for chunk in chunks]``, ``workers`` processes at once.

    Each chunk runs in a spawned process of its own, with the plug-ins of this one, and
    sends its result back over a pipe:
    no semaphores, so nothing for a resource tracker to find when an interrupted command
    ends at once (:func:`agcctl.errors.exit_now_if_interrupted`). A worker that dies ends
    the map at once with one error naming the chunk and the cause.

    Raises:
        AgcctlError: The work does not pickle, a worker cannot load it, or a worker ended
            without a result (killed; or the main module, imported again in the worker,
            starts workers itself: a missing ``if __name__ == "__main__":``).

    """
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        os._exit(_UNGUARDED_EXIT)  # a worker importing an unguarded main: the parent says so
    context = multiprocessing.get_context("spawn")
    plugins = loaded_modules()
    results: list[Any] = [None] * len(chunks)
    running: dict[Connection, tuple[int, Any]] = {}
    waiting = iter(range(len(chunks)))

    def start(index: int) -> None:
        try:
            payload = pickle.dumps((fn, (*shared, *chunks[index])))
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise AgcctlError(f"worker process: {getattr(fn, '__qualname__', fn)} or its "
                              f"arguments cannot be sent to a worker ({exc})") from None
        reader, writer = context.Pipe(duplex=False)
        process = context.Process(target=_run_in_child, daemon=True,
                                  args=(writer, payload, plugins))
        process.start()
        writer.close()
        running[reader] = (index, process)

    try:
        with bar:
            for index in itertools.islice(waiting, workers):
                start(index)
            while running:
                for reader in wait(list(running)):
                    index, process = running.pop(reader)
                    try:
                        outcome = reader.recv()
                    except EOFError:  # the worker died (killed, out of memory)
                        outcome = None
                    reader.close()
                    process.join()
                    if outcome is None:
                        raise _no_result(index, process.exitcode)
                    ok, value = outcome
                    if not ok:
                        raise value
                    results[index] = value
                    bar.update(sizes[index])
                    for index in itertools.islice(waiting, 1):
                        start(index)
        return results
    finally:  # after an error or Ctrl-C the running chunks stop: SIGKILL, so that a worker
        # still starting (its SIGTERM handled by the main module it imports) says nothing
        for reader, (_, process) in running.items():
            process.kill()
            process.join()
            reader.close()
