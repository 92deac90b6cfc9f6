"""PyBullet clients without PyBullet's chatter on stdout."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

import pybullet
from pybullet_utils import bullet_client

__all__ = ["quiet_stdout", "quiet_direct_client"]


@contextlib.contextmanager
def quiet_stdout():
    """Silence the C-level stdout (PyBullet prints ``argv[0]=`` on every new client:
    bullet3 issue #4514), restoring it afterwards; does nothing if stdout has no descriptor."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # e.g. pytest's capture, a notebook
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            try:
                yield
            finally:
                libc = ctypes.CDLL(None)
                libc.fflush(None)  # what the C library buffered goes to /dev/null too
                os.dup2(saved, fd)
    finally:
        os.close(saved)


def quiet_direct_client() -> bullet_client.BulletClient:
    """A new ``DIRECT`` client, without PyBullet's ``argv[0]=`` line on stdout."""
    with quiet_stdout():
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
