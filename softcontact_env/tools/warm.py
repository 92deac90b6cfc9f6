"""Compile numba's kernels now (``make`` runs this after installing): one step of each
backend on the compiled path fills numba's on-disk cache, so a user's first step loads the
kernels instead of compiling them (about 20 s, see :mod:`softcontact_env.kernels`)::

    python -m softcontact_env.tools.warm
"""

from __future__ import annotations

import sys
import time

from softcontact_env.envs import BACKENDS, SoftContactEnv

__all__ = ["main", "warm"]


def warm(backends: tuple[str, ...] = BACKENDS) -> dict[str, float]:
    """One reset and step of ``static_cubes`` on each backend's compiled path.

    Parameters
    ----------
    backends : tuple of str
        The backends to warm (:data:`softcontact_env.envs.BACKENDS`).

    Returns
    -------
    dict of str to float
        The wall time of each backend's reset and step, s (compiling or loading).
    """
    times = {}
    for backend in backends:
        t0 = time.perf_counter()
        env = SoftContactEnv(backend=backend, duration_s=0.1, step_path="compiled")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
        times[backend] = time.perf_counter() - t0
    return times


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m softcontact_env.tools.warm",
        description="Compile the numba kernels into numba's on-disk cache: one step of each "
        "backend on the compiled path (make runs this after installing).",
    )
    parser.parse_args(argv)
    for backend, seconds in warm().items():
        print(f"{backend}: kernels ready in {seconds:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
