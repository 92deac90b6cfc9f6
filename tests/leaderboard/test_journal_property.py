"""Issue 29: a property over journal rows. Whatever happened to the rows on disk (lost,
torn, not UTF-8, a broken or impossible number, another run's digest, a failed episode,
duplicated, split between ``episodes.csv`` and the journal), ``--resume`` reuses each row
exactly (byte for byte) or drops it and runs its episode again, and the tables equal an
uninterrupted run's byte for byte.

A change that keeps a row parseable and plausible (0.38 N read as 0.39 N) cannot be told
from a true row: rows carry no checksum, so this property covers every damage that makes a
row unreadable or impossible, not a plausible forgery."""

import contextlib
import io
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_reliability_bench import _args

from leaderboard.cli import COLUMNS, main

CONFIG = (
    "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 3}}\n"
    "policies: [fixed, adaptive_rls]\n"
    "scenario_overrides: {task.duration_s: 0.5}\nsettle_s: 0.2\n"
)
HEADER = ",".join(COLUMNS).encode()
BAD_NUMBERS = ["-5.0", "nan", "inf", "-inf", "abc", ""]
#: columns that must be finite and >= 0 (or a fraction): every value of BAD_NUMBERS is
#: impossible there (a return may be negative: only its non-numbers are)
NUMBER_COLUMNS = ["rmse_n", "mae_n", "max_overshoot_n", "wall_s", "time_in_band"]


def _quiet(args) -> tuple[int, str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        code = main(args)
    return code, buf.getvalue()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run: its folder's bytes."""
    root = tmp_path_factory.mktemp("reference")
    cfg = root / "bench.yaml"
    cfg.write_text(CONFIG)
    out = root / "lb"
    assert _quiet(_args(cfg, out))[0] == 0
    return cfg, {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}


def _cells(line: bytes) -> list[bytes]:
    return line.split(b",")  # no cell of these rows holds a comma or a quote


def _damage(line: bytes, how: tuple) -> list[bytes]:
    """The lines ``line`` becomes (none: lost)."""
    kind = how[0]
    if kind == "keep":
        return [line]
    if kind == "lost":
        return []
    if kind == "twice":
        return [line, line]
    if kind == "torn":
        return [line[: how[1] % len(line)]]
    if kind == "not utf-8":
        k = how[1] % len(line)
        return [line[:k] + b"\xff\xfe" + line[k:]]
    cells = _cells(line)
    if kind == "number":
        cells[COLUMNS.index(how[1])] = how[2].encode()
    elif kind == "steps":
        cells[COLUMNS.index("steps")] = how[1].encode()
    elif kind == "other seed":
        cells[COLUMNS.index("seed")] = b"999"  # a seed this run does not play
    elif kind == "other digest":
        cells[COLUMNS.index("config")] = b"0" * len(cells[COLUMNS.index("config")])
    elif kind == "failed":
        cells[COLUMNS.index("failed")] = b"RuntimeError: boom"
    return [b",".join(cells)]


DAMAGE = st.one_of(
    st.just(("keep",)),
    st.just(("lost",)),
    st.just(("twice",)),
    st.tuples(st.just("torn"), st.integers(0, 10_000)),
    st.tuples(st.just("not utf-8"), st.integers(0, 10_000)),
    st.tuples(st.just("number"), st.sampled_from(NUMBER_COLUMNS), st.sampled_from(BAD_NUMBERS)),
    st.tuples(st.just("number"), st.just("return"), st.sampled_from(BAD_NUMBERS[1:])),
    st.tuples(st.just("steps"), st.sampled_from(["0", "-3", "1.5", "x"])),
    st.just(("other seed",)),
    st.just(("other digest",)),
    st.just(("failed",)),
)

#: hypothesis examples (each a resumed run); SOFTCONTACT_PROPERTY_EXAMPLES raises it
MAX_EXAMPLES = int(os.environ.get("SOFTCONTACT_PROPERTY_EXAMPLES", "20"))

#: damage that leaves the row as it was (reused byte for byte)
INTACT = ("keep", "twice")


@pytest.mark.slow  # ~20 s: 20 resumed runs of 6 short episodes
@settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    plan=st.lists(st.tuples(DAMAGE, st.booleans()), min_size=6, max_size=6),
    finished_first=st.booleans(),
)
def test_each_row_is_reused_exactly_or_recomputed_and_the_tables_equal(
    reference, plan, finished_first
):
    cfg, ref = reference
    lines = ref["episodes.csv"].rstrip(b"\n").split(b"\n")
    assert lines[0] == HEADER and len(lines) == 7
    rows = lines[1:]
    out = Path(tempfile.mkdtemp(prefix="lb-", dir=cfg.parent))
    try:
        finished, journal = [HEADER], [HEADER]
        for row, (how, in_journal) in zip(rows, plan, strict=True):
            (journal if in_journal else finished).extend(_damage(row, how))
        (out / "episodes.csv").write_bytes(b"\n".join(finished) + b"\n")
        if len(journal) > 1 or not finished_first:
            (out / "episodes.partial.csv").write_bytes(b"\n".join(journal) + b"\n")
        code, text = _quiet([*_args(cfg, out), "--resume"])
        assert code == 0
        intact = sum(how[0] in INTACT for how, _ in plan)
        assert f"({intact} reused)" in text
        for name in ("summary.csv", "summary.json"):
            assert (out / name).read_bytes() == ref[name], name
        got = (out / "episodes.csv").read_bytes().rstrip(b"\n").split(b"\n")
        wall = COLUMNS.index("wall_s")
        for row, new, (how, _) in zip(rows, got[1:], plan, strict=True):
            if how[0] in INTACT:
                assert new == row  # reused exactly
            else:  # run again: the same row but for its wall time
                a, b = _cells(row), _cells(new)
                assert a[:wall] + a[wall + 1 :] == b[:wall] + b[wall + 1 :]
        assert not (out / "episodes.partial.csv").exists()
    finally:
        shutil.rmtree(out, ignore_errors=True)
