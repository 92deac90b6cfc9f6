"""The mutation driver's config (.ci/mutation.py) names functions and tests that exist, and
its tally counts a timeout or an unimportable mutant as killed."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def mutation():
    spec = importlib.util.spec_from_file_location("mutation", ROOT / ".ci" / "mutation.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutation"] = module  # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop("mutation", None)


def test_every_target_names_functions_and_test_files_that_exist(mutation):
    for target in mutation.TARGETS:
        text = (ROOT / target.source).read_text(encoding="utf-8")
        spans = mutation.function_spans(text, target.functions)
        assert set(spans) == set(target.functions), target.name
        files = [a.split("::")[0] for a in target.tests if a.startswith("tests/")]
        assert files and all((ROOT / f).is_file() for f in files), target.name


def test_a_stale_function_name_is_refused_naming_it(mutation):
    with pytest.raises(ValueError, match="functions=.*'gone'"):
        mutation.function_spans("def here():\n    return 1\n", ("here", "gone"))


def test_docstring_lines_are_left_out(mutation):
    text = 'def f(x):\n    """Twice\n    x."""\n    return 2 * x\n'
    assert mutation.docstring_lines(text) == {2, 3}


def test_the_kill_rate_counts_timeouts_and_incompetent_mutants_as_killed(mutation):
    rows = [{"outcome": o} for o in ("killed", "survived", "timeout", "incompetent", "no-change")]
    s = mutation.summary({"target": "x", "source": "x.py", "in_scope": 9, "rows": rows})
    assert (s["run"], s["survived"], s["kill_rate"]) == (4, 1, 0.75)
    assert "| 9 | 4 | 2 | 1 | 1 | 75 % |" in mutation.table([s])


def test_annotations_are_left_out(mutation):
    text = "def f(x: int | None) -> int | None:\n    return x | 1\n"
    spans = mutation.annotation_spans(text)
    assert sorted(spans) == [((1, 9), (1, 19)), ((1, 24), (1, 34))]
