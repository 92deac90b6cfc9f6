"""The type check's baseline (.ci/typecheck.py): more errors in a file than the baseline
allows fail; fewer pass and let --update shrink it; --update never raises an entry."""

import importlib.util
import json
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def typecheck(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("typecheck", ROOT / ".ci" / "typecheck.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "BASELINE", tmp_path / "baseline.json")
    module.BASELINE.write_text(json.dumps({"a.py": 2, "b.py": 1}))

    def fake(counts):
        out = "".join(
            f"{f}:{i + 1}: error: x  [misc]\n" for f, n in counts.items() for i in range(n)
        )
        monkeypatch.setattr(module, "run_mypy", lambda: (Counter(counts), out))

    module.fake = fake
    return module


def test_more_errors_than_the_baseline_fail_naming_the_file(typecheck, capsys):
    typecheck.fake({"a.py": 3})
    assert typecheck.main([]) == 1
    assert "a.py: 3 errors, the baseline allows 2" in capsys.readouterr().out


def test_an_error_in_a_new_file_fails(typecheck):
    typecheck.fake({"a.py": 2, "new.py": 1})
    assert typecheck.main([]) == 1


def test_fewer_errors_pass_and_update_only_shrinks(typecheck, capsys):
    typecheck.fake({"a.py": 1})
    assert typecheck.main([]) == 0
    assert "--update" in capsys.readouterr().out
    assert typecheck.main(["--update"]) == 0
    assert json.loads(typecheck.BASELINE.read_text()) == {"a.py": 1}
    typecheck.fake({"a.py": 2})  # the error comes back: the shrunk baseline refuses it
    assert typecheck.main(["--update"]) == 1
