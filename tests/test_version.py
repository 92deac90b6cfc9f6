"""One version source: the installed distribution's version is softcontact_env.__version__
(pyproject.toml reads it through setuptools' dynamic ``attr``)."""

import re
from importlib.metadata import version
from pathlib import Path

import pytest

import softcontact_env

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def test_the_installed_version_is_the_packages():
    assert version("softcontact") == softcontact_env.__version__


def test_pyproject_names_no_version_of_its_own():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert re.fullmatch(r"\d+\.\d+\.\d+", softcontact_env.__version__)
