"""setuptools' build backend, building out of tree: ``pip install .`` and ``pip wheel .``
leave no ``build/`` nor ``*.egg-info`` in the source tree.

setuptools writes both into the folder it builds in. This backend copies the tree (without
``.git``, ``.venv``, ``results`` and the caches) to a temporary folder and builds there; the
wheel, the sdist and the metadata land where the frontend asked. The editable hooks are
setuptools' own (an editable install points at this tree, so it is built here: ``make``'s
``pip install -e`` leaves ``softcontact.egg-info``, which .gitignore lists).
"""

from __future__ import annotations

import os
import shutil
import tempfile

from setuptools import build_meta as _setuptools
from setuptools.build_meta import (  # noqa: F401  (the hooks this backend does not change)
    build_editable,
    get_requires_for_build_editable,
    get_requires_for_build_sdist,
    get_requires_for_build_wheel,
    prepare_metadata_for_build_editable,
)

_SKIP = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "dist",
    "results",
    "site",
    "*.egg-info",
    "__pycache__",
    ".mypy_cache",
    ".pytest_cache",
    ".ruff_cache",
    ".hypothesis",
)


def _out_of_tree(hook, directory: str, *args):
    """Run the setuptools ``hook`` in a copy of the tree; ``directory`` (where its result
    goes) made absolute first."""
    directory = os.path.abspath(directory)
    root = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="softcontact-build-") as tmp:
        copy = os.path.join(tmp, "src")
        shutil.copytree(root, copy, ignore=_SKIP, symlinks=True)
        os.chdir(copy)
        try:
            return hook(directory, *args)
        finally:
            os.chdir(root)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    return _out_of_tree(
        _setuptools.build_wheel,
        wheel_directory,
        config_settings,
        None if metadata_directory is None else os.path.abspath(metadata_directory),
    )


def build_sdist(sdist_directory, config_settings=None):
    return _out_of_tree(_setuptools.build_sdist, sdist_directory, config_settings)


def prepare_metadata_for_build_wheel(metadata_directory, config_settings=None):
    return _out_of_tree(
        _setuptools.prepare_metadata_for_build_wheel, metadata_directory, config_settings
    )
