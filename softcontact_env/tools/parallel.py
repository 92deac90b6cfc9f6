"""Run a function over many argument tuples: in this process, in spawned processes, or on
Ray, with one BLAS and torch thread per worker (one process per core)."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context

__all__ = [
    "parallel_map",
    "limit_threads",
    "threads_limited",
    "die_with_parent",
    "Terminated",
    "sigterm_interrupts",
]

#: how often a worker's watchdog checks that its parent is alive, in seconds
WATCHDOG_PERIOD_S = 0.5


def limit_threads() -> None:
    # one process per core: keep BLAS and torch to one thread each
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


@contextlib.contextmanager
def threads_limited():
    """:func:`limit_threads` inside the block, in this process; the caller's BLAS and torch
    thread counts are restored after it (a library call leaves the process as it found it)."""
    from threadpoolctl import threadpool_limits

    try:
        import torch
    except ImportError:  # pragma: no cover
        torch = None
    before = torch.get_num_threads() if torch is not None else None
    with threadpool_limits(1):
        if torch is not None:
            torch.set_num_threads(1)
        try:
            yield
        finally:
            if torch is not None:
                torch.set_num_threads(before)


def die_with_parent(parent_pid: int, period_s: float = WATCHDOG_PERIOD_S) -> None:
    """End this process when the process ``parent_pid`` ends, however it ends (a worker
    never outlives the run that started it, even after a ``SIGKILL`` of the run).

    On Linux the kernel sends this process ``SIGKILL`` when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``); everywhere, a daemon thread checks every ``period_s``
    seconds that the parent is still ``parent_pid`` (``os.getppid()`` changes when an orphan
    is re-parented) and exits the process when it is not. Called in each pool worker.

    Parameters
    ----------
    parent_pid : int
        The pid of the process this one must not outlive.
    period_s : float
        The watchdog's polling period, in seconds.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watchdog alone
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            threading.Event().wait(period_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


class Terminated(KeyboardInterrupt):
    """``SIGTERM`` as an interrupt (see :func:`sigterm_interrupts`): handled where Ctrl-C is.

    Attributes
    ----------
    signum : int
        The signal's number (``signal.SIGTERM``).
    """

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(f"signal {signum}")
        self.signum = signum


@contextlib.contextmanager
def sigterm_interrupts():
    """Inside the block, ``SIGTERM`` raises :class:`Terminated` (a ``KeyboardInterrupt``) in
    the main thread, so a run stopped by ``kill`` ends as one stopped by Ctrl-C does: its
    workers ended, its kept work reported. The previous handler is restored after the block;
    outside the main thread the block changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated(signum)

    before = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def _worker_init(parent_pid: int) -> None:
    # a pool worker: dies with the run; SIGINT is the run's to handle (a Ctrl-C in the
    # terminal reaches the whole process group), the run then ends its workers itself
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_threads()


def _end_workers(ex: ProcessPoolExecutor) -> None:
    """Stop ``ex``'s worker processes now (a task in flight is abandoned), and reap them."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5.0)
            if p.is_alive():
                p.kill()
                p.join(1.0)


def _call(fn, args):
    return fn(*args)


def _call_limited(fn, args):
    limit_threads()
    return fn(*args)


def parallel_map(
    fn,
    args_list: list[tuple],
    jobs: int = 1,
    ray_address: str | None = None,
    desc: str = "tasks",
    progress: bool = True,
    on_result=None,
) -> list:
    """``fn(*args)`` for every tuple of ``args_list``, results in order.

    Locally: in this process (``jobs`` = 1) or in ``jobs`` spawned processes (torch and
    PyBullet are not fork-safe once initialised). With ``ray_address``: as Ray tasks of one
    CPU each, on the cluster at that address (``"auto"``: the one this machine belongs to;
    ``"local"``: start one here). On a cluster, every node needs softcontact installed and
    the results and agents folders on a shared file system.

    ``on_result(i, result)`` is called in this process as soon as task ``i`` finishes (in
    the order they finish), e.g. to save each result before the next one arrives.
    """
    from tqdm import tqdm

    done = on_result if on_result is not None else (lambda i, r: None)
    out: list = [None] * len(args_list)
    bar = tqdm(total=len(args_list), disable=not progress, desc=desc)
    if ray_address is not None:
        try:
            import ray
        except ImportError:
            raise ValueError(
                "--ray: ray is not installed (pip install 'softcontact[ray]')"
            ) from None
        if not ray.is_initialized():
            address = None if ray_address == "local" else ray_address
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=1)(_call_limited)
        refs = [remote.remote(fn, args) for args in args_list]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                out[index[ref]] = ray.get(ref)
                done(index[ref], out[index[ref]])
            bar.update(len(ready))
        bar.close()
        return out
    if jobs <= 1:
        with threads_limited():  # the caller's thread settings are restored afterwards
            for i, args in enumerate(args_list):
                out[i] = fn(*args)
                done(i, out[i])
                bar.update()
        bar.close()
        return out
    ex = ProcessPoolExecutor(
        jobs,
        mp_context=get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        futures = {ex.submit(_call, fn, args): i for i, args in enumerate(args_list)}
        for fut in as_completed(futures):
            i = futures[fut]
            out[i] = fut.result()
            done(i, out[i])
            bar.update()
    except BaseException:
        # an interrupt (SIGINT, or SIGTERM turned into one by the caller) or a failure: the
        # workers end now, not when their tasks in flight finish
        _end_workers(ex)
        raise
    ex.shutdown(wait=True)
    bar.close()
    return out
