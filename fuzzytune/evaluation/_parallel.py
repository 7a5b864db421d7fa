"""Run independent sweep tasks serially, on local processes, or on a Dask cluster.

Every task is a pure function of its arguments (episodes are seeded per episode), so the
results are identical whatever runs them; they are returned in task order. ``dask`` and
``distributed`` are imported here only, and only when a Dask scheduler is asked for.

The doors of the pools (used by the sweep here and by the tuner's population maps):

- local workers watch their parent (:func:`watch_parent`, the pool initializer): on Linux
  ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, everywhere a watchdog thread that exits when the
  parent process is gone, so a SIGKILL of ``fuzzytune sweep``/``tune`` leaves no worker
  behind; workers ignore SIGINT (Ctrl-C is the parent's: it stops the pool, one line);
- a worker that dies is reported in one line (:class:`BrokenProcessPool`, Dask's
  ``KilledWorker`` or, when it held scattered data, ``FutureCancelledError``), naming the
  scheduler address for Dask;
- a Dask address is probed before use (:func:`connect_client`): connect, handshake and an
  ``identity`` request within a deadline (:data:`CONNECT_TIMEOUT_S`), and the peer must say
  it is a Dask scheduler, else one line naming the address.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from fuzzytune.errors import FuzzytuneError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "SCHEDULERS",
    "check_scheduler",
    "connect_client",
    "local_pool",
    "run_tasks",
    "stop_pool",
    "terminate_as_interrupt",
    "watch_parent",
    "worker_died",
]

#: Deadline (seconds) to connect to a Dask scheduler and hear it say it is one.
CONNECT_TIMEOUT_S = 6.0
_PR_SET_PDEATHSIG = 1

log = logging.getLogger(__name__)

T = TypeVar("T")
SCHEDULERS = ("serial", "processes", "<dask address>", "<dask Client>")


def _progress(total: int, enabled: bool, desc: str) -> Any:
    # tqdm ships no type hints (types-tqdm is not a dependency)
    from tqdm.auto import tqdm  # type: ignore[import-untyped]

    return tqdm(total=total, disable=not enabled, desc=desc, unit="task", leave=False)


def _start_method() -> str:
    """``spawn`` (safe with threads), unless ``__main__`` cannot be re-imported (stdin)."""
    main = sys.modules.get("__main__")
    main_file = getattr(main, "__file__", None)
    if (
        main_file
        and not os.path.exists(main_file)
        and "fork" in multiprocessing.get_all_start_methods()
    ):
        return "fork"
    return "spawn"


_ADDRESS_HELP = (
    "known: None, 'serial', 'processes', a Dask scheduler address such as "
    "'tcp://host:8786' or 'host:8786', or a distributed.Client"
)


def check_scheduler(scheduler: Any) -> None:
    """Refuse a scheduler :func:`run_tasks` cannot use, before any work starts.

    A string other than ``"serial"``/``"processes"`` must be a Dask address with a port
    (``tcp://host:8786``, ``host:8786``, ``tls://...``, ``inproc://...``); other objects must
    be a ``distributed.Client``.

    Raises
    ------
    FuzzytuneError
        One line naming the scheduler and what was expected.
    """
    if scheduler is None or scheduler in ("serial", "processes"):
        return
    if isinstance(scheduler, str):
        if not _is_address(scheduler):
            raise FuzzytuneError(f"scheduler {scheduler!r} is not a Dask address; {_ADDRESS_HELP}")
        return
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - declared dependency
        raise FuzzytuneError(f"unknown scheduler {scheduler!r}; {_ADDRESS_HELP}") from None
    if not isinstance(scheduler, Client):
        raise FuzzytuneError(f"unknown scheduler {scheduler!r}; {_ADDRESS_HELP}")


def _is_address(text: str) -> bool:
    """``scheme://location`` with a port for network schemes, or ``host:port``."""
    scheme, sep, loc = text.partition("://")
    if not sep:
        scheme, loc = "tcp", text
    if not loc or any(c.isspace() for c in text):
        return False
    if scheme == "inproc":
        return True
    if scheme not in ("tcp", "tls", "ucx", "ws", "wss"):
        return False
    host, colon, port = loc.rpartition(":")
    return bool(colon and host and port.isdigit())


# ---------------------------------------------------------------------------------------------
# local workers: die with the parent, leave Ctrl-C to it
# ---------------------------------------------------------------------------------------------


def _set_pdeathsig() -> bool:
    """Linux: ask the kernel to SIGKILL this process when its parent exits."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        return False


def _watchdog(parent_pid: int, period_s: float) -> None:
    while True:
        time.sleep(period_s)
        if os.getppid() != parent_pid:  # re-parented: the parent is gone
            os._exit(1)


def watch_parent(parent_pid: int, init: Callable[..., None] | None = None, *args: Any) -> None:
    """Initializer of a local worker process: end with the parent, ignore Ctrl-C.

    ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux, and on every platform a daemon thread that
    exits the worker once ``os.getppid()`` is no longer ``parent_pid`` (also the case where
    the parent died before this ran). SIGINT is ignored: a Ctrl-C reaches the whole process
    group, and the parent stops the pool; SIGTERM gets its default action (the pool's
    ``terminate()``). Then ``init(*args)`` when given.
    """
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        # a forked worker inherits the parent's SIGTERM handler (terminate_as_interrupt):
        # the pool's terminate() must end it quietly, not raise KeyboardInterrupt in it
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    except (ValueError, OSError):  # pragma: no cover - not the main thread
        pass
    _set_pdeathsig()
    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(
        target=_watchdog, args=(parent_pid, 0.5), name="fuzzytune-parent-watch", daemon=True
    ).start()
    if init is not None:
        init(*args)


def local_pool(
    workers: int,
    ctx: Any,
    *,
    initializer: Callable[..., None] | None = None,
    initargs: tuple[Any, ...] = (),
) -> ProcessPoolExecutor:
    """A ``ProcessPoolExecutor`` whose workers run :func:`watch_parent` first."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=watch_parent,
        initargs=(os.getpid(), initializer, *initargs),
    )


def stop_pool(pool: ProcessPoolExecutor, *, wait: bool) -> None:
    """Shut ``pool`` down; with ``wait=False`` (an interrupt, an error) terminate its workers
    at once instead of letting them finish the queued tasks."""
    if wait:
        pool.shutdown(wait=True, cancel_futures=True)
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            proc.terminate()
    for proc in procs:
        with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
            proc.join(timeout=2.0)


def worker_died(err: BaseException, *, where: str) -> FuzzytuneError:
    """One line for a worker process that died (killed, out of memory) under ``where``."""
    return FuzzytuneError(
        f"{where}: a worker process died while running ({type(err).__name__}: "
        f"{(str(err).splitlines() or [''])[0] or 'terminated abruptly'}); was it killed or out "
        "of memory? Retry, or run with fewer workers"
    )


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM in the main thread raises ``KeyboardInterrupt`` (so a
    ``kill`` stops the workers and ends with one line, exit 130, like Ctrl-C)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, _raise)
    except (ValueError, OSError):  # pragma: no cover
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


# ---------------------------------------------------------------------------------------------
# Dask
# ---------------------------------------------------------------------------------------------


def _probe_scheduler(address: str, timeout_s: float) -> dict[str, Any]:
    """Connect to ``address``, handshake, ask ``identity``; all within ``timeout_s``."""
    import asyncio

    from distributed.comm.core import connect
    from distributed.security import Security

    async def probe() -> Any:
        args = Security().get_connection_args("client")
        comm = await connect(address, timeout=timeout_s, **args)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            with contextlib.suppress(Exception):
                comm.abort()

    box: dict[str, Any] = {}

    def main() -> None:
        try:
            box["reply"] = asyncio.run(asyncio.wait_for(probe(), timeout_s))
        except BaseException as err:  # reported by the caller
            box["error"] = err

    # its own thread and event loop: works under a caller's running loop too, and a peer
    # that never answers cannot hold us past the deadline
    thread = threading.Thread(target=main, name="fuzzytune-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout_s + 2.0)
    if thread.is_alive():
        raise TimeoutError(f"no answer within {timeout_s:g} s")
    if "error" in box:
        raise box["error"]
    reply = box.get("reply")
    return reply if isinstance(reply, dict) else {"type": repr(reply)[:60]}


def connect_client(
    address: str,
    *,
    timeout_s: float | None = None,
    error: type[FuzzytuneError] = FuzzytuneError,
) -> Any:
    """A ``distributed.Client`` for the Dask scheduler at ``address``, checked first.

    Raises ``error`` in one line naming the address, within about ``timeout_s`` seconds (default
    :data:`CONNECT_TIMEOUT_S`)
    (twice that at most), when nothing listens there, when the peer accepts and stays silent,
    when it does not speak Dask's protocol, or when it is a Dask worker rather than a
    scheduler.
    """
    if timeout_s is None:
        timeout_s = CONNECT_TIMEOUT_S
    where = f"--scheduler {address}"
    try:
        info = _probe_scheduler(address, timeout_s)
    except TimeoutError as err:  # asyncio.TimeoutError is TimeoutError on 3.11
        raise error(
            f"{where}: no Dask scheduler answered within {timeout_s:g} s ({_first_line(err)}); "
            "expected a running dask scheduler at that address"
        ) from None
    except OSError as err:
        raise error(
            f"{where}: cannot reach a Dask scheduler ({_first_line(err)}); expected a running "
            "dask scheduler at that address"
        ) from None
    except Exception as err:  # garbage in the reply: MemoryError, ValueError, msgpack errors
        raise error(
            f"{where}: is not a Dask scheduler (its reply is not Dask's protocol: "
            f"{type(err).__name__})"
        ) from None
    kind = str(info.get("type", ""))
    if kind != "Scheduler":
        raise error(
            f"{where}: is not a Dask scheduler (it says it is {kind or 'nothing known'}); "
            "expected the address of the scheduler, not of a worker"
        )
    from distributed import Client

    try:
        return Client(address, timeout=f"{timeout_s:g}s", set_as_default=False)
    except Exception as err:
        raise error(
            f"{where}: cannot connect a client ({type(err).__name__}: {_first_line(err)})"
        ) from None


def _first_line(err: BaseException) -> str:
    text = (str(err).splitlines() or [""])[0] or type(err).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def is_killed_worker(err: BaseException) -> bool:
    """True when a Dask worker died under our work: ``KilledWorker`` (it died holding the
    task) or ``FutureCancelledError`` (the scheduler dropped a task whose input, such as a
    scattered objective, was lost with the worker that held it; our own client cancels
    nothing while it waits)."""
    return type(err).__name__ in ("KilledWorker", "FutureCancelledError")


def run_tasks(
    func: Callable[[Any], T],
    tasks: Sequence[Any],
    *,
    scheduler: Any = None,
    progress: bool = False,
    desc: str = "sweep",
    max_workers: int | None = None,
) -> list[T]:
    """``[func(t) for t in tasks]``, possibly in parallel; results in task order.

    Parameters
    ----------
    func : callable
        A module-level function (it is sent to other processes).
    tasks : sequence
        Picklable task descriptions.
    scheduler : None, "serial", "processes", str or distributed.Client
        ``None``/``"processes"``: a local process pool (spawned; ``os.cpu_count()`` workers,
        at most one per task); ``"serial"``: this process; a string such as
        ``"tcp://host:8786"``: the Dask scheduler at that address; a
        ``distributed.Client``: that client.
    progress : bool
        A tqdm progress bar over finished tasks.
    max_workers : int, optional
        Size of the local process pool.
    """
    check_scheduler(scheduler)
    n = len(tasks)
    if n == 0:
        return []
    results: list[Any] = [None] * n
    bar = _progress(n, progress, desc)
    try:
        if scheduler == "serial" or (scheduler in (None, "processes") and n == 1):
            for i, task in enumerate(tasks):
                results[i] = func(task)
                bar.update(1)
        elif scheduler in (None, "processes"):
            workers = max_workers or os.cpu_count() or 1
            workers = max(1, min(workers, n))
            ctx = multiprocessing.get_context(_start_method())
            pool = local_pool(workers, ctx)
            done = False
            try:
                futures = {pool.submit(func, t): i for i, t in enumerate(tasks)}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update(1)
                done = True
            except BrokenProcessPool as err:
                raise worker_died(err, where=desc) from None
            finally:
                stop_pool(pool, wait=done)
        else:
            results = _run_dask(func, tasks, scheduler, bar)
    finally:
        bar.close()
    return results


def _run_dask(func: Callable[[Any], T], tasks: Sequence[Any], scheduler: Any, bar: Any) -> list[T]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_as_completed
    except ImportError as err:  # pragma: no cover - declared dependency
        raise FuzzytuneError(
            "a Dask scheduler needs the 'distributed' package (pip install 'dask[distributed]')"
        ) from err
    own = False
    if isinstance(scheduler, Client):
        client = scheduler
    elif isinstance(scheduler, str):
        client = connect_client(scheduler)
        own = True
    else:
        raise FuzzytuneError(
            f"unknown scheduler {scheduler!r}; known: None, 'serial', 'processes', "
            "a Dask scheduler address or a distributed.Client"
        )
    try:
        futures = client.map(func, list(tasks), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(tasks)
        try:
            for fut in dask_as_completed(futures, loop=client.loop):
                results[index[fut.key]] = fut.result()
                bar.update(1)
        except Exception as err:
            if is_killed_worker(err):
                where = (
                    f"--scheduler {scheduler}" if isinstance(scheduler, str) else desc_of(client)
                )
                raise worker_died(err, where=where) from None
            raise
        return results
    finally:
        if own:
            client.close()


def desc_of(client: Any) -> str:
    """``--scheduler ADDRESS`` of a client (for messages)."""
    address = getattr(getattr(client, "scheduler", None), "address", None)
    return f"--scheduler {address}" if address else "the Dask cluster"
