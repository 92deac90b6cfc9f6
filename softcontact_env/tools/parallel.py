"""Run a function over many argument tuples: in this process, in spawned processes, or on
Ray, with one BLAS and torch thread per worker (one process per core)."""

from __future__ import annotations

import contextlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context

__all__ = ["parallel_map", "limit_threads", "threads_limited"]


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
    with ProcessPoolExecutor(
        jobs, mp_context=get_context("spawn"), initializer=limit_threads
    ) as ex:
        futures = {ex.submit(_call, fn, args): i for i, args in enumerate(args_list)}
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                out[i] = fut.result()
                done(i, out[i])
                bar.update()
        except BaseException:
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        bar.close()
        return out
