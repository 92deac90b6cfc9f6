"""Fixtures shared by the leaderboard's reliability tests."""

import sys

import pytest
from test_reliability_bench import POLICIES


@pytest.fixture
def user_policies(tmp_path, monkeypatch):
    """A module ``userpol`` of test policies, importable here and in subprocesses."""
    folder = tmp_path / "pkg"
    folder.mkdir()
    (folder / "userpol.py").write_text(POLICIES)
    monkeypatch.syspath_prepend(str(folder))
    sys.modules.pop("userpol", None)
    return folder
