"""Run independent sweep tasks serially, on local processes, or on a Dask cluster.

Every task is a pure function of its arguments (episodes are seeded per episode), so the
results are identical whatever runs them; they are returned in task order. ``dask`` and
``distributed`` are imported here only, and only when a Dask scheduler is asked for.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from fuzzytune.errors import FuzzytuneError

__all__ = ["run_tasks", "check_scheduler", "SCHEDULERS"]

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
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = {pool.submit(func, t): i for i, t in enumerate(tasks)}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update(1)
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
        try:
            client = Client(scheduler, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as err:
            raise FuzzytuneError(
                f"cannot reach the Dask scheduler at {scheduler!r}: {err}"
            ) from None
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
        for fut in dask_as_completed(futures, loop=client.loop):
            results[index[fut.key]] = fut.result()
            bar.update(1)
        return results
    finally:
        if own:
            client.close()
