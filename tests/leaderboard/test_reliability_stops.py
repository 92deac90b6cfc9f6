"""Issue 29: nothing lost, nothing left running. A signalled or killed ``softcontact-bench
--jobs 2`` leaves no worker behind; late failures (a corrupt input, a full disk) keep the
run's episodes and say how to resume."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_reliability_bench import POLICIES, REPO, _args, _config, _default_signals

from leaderboard.cli import COLUMN_TYPES, COLUMNS
from leaderboard.store import EpisodeStore


@pytest.fixture
def user_policies(tmp_path, monkeypatch):
    """test_reliability_bench's module ``userpol``, importable here and in subprocesses."""
    folder = tmp_path / "pkg"
    folder.mkdir()
    (folder / "userpol.py").write_text(POLICIES)
    monkeypatch.syspath_prepend(str(folder))
    sys.modules.pop("userpol", None)
    return folder


def _children_of(pid: int) -> set[int]:
    """The pids of every live descendant of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...: comm may hold spaces and parentheses
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z":
            parents[int(entry)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier and c not in found}
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(p)
    return alive


def _start_two_job_run(tmp_path, pythonpath, seeds=6):
    """``softcontact-bench --jobs 2 --no-batch`` in a subprocess, with ``userpol:Slow``
    holding each worker's third episode until the run is signalled. Returns the process,
    its stderr file and the run's folder once both workers run and two episodes are on
    disk (a state, not a time)."""
    cfg = _config(tmp_path, "'userpol:Slow'", seeds=seeds)
    out = tmp_path / "lb"
    args = _args(cfg, out)
    args[args.index("--jobs") + 1] = "2"
    args.append("--no-batch")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(pythonpath), str(REPO)]),
        "SOFTCONTACT_TEST_GATE": "1",
    }
    err_path = tmp_path / "stderr.txt"
    err = open(err_path, "w")  # noqa: SIM115 (closed by the caller through proc.err)
    proc = subprocess.Popen(
        [sys.executable, "-m", "leaderboard.cli", *args],
        cwd=tmp_path,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=err,
        preexec_fn=_default_signals,
    )
    proc.err, proc.err_path = err, err_path
    journal = out / "episodes.partial.csv"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.is_file() and journal.read_bytes().count(b"\n") >= 3:
            if len(_children_of(proc.pid)) >= 2:
                break
        time.sleep(0.05)
    if proc.poll() is not None:
        err.close()
        pytest.fail(f"the run ended early: {err_path.read_text()[-3000:]}")
    return proc, out


def _wait_gone(pids: set[int], timeout_s: float) -> set[int]:
    deadline = time.monotonic() + timeout_s
    while _alive(pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return _alive(pids)


def _cleanup(proc, pids):
    for p in _alive(pids | {proc.pid}):
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait()
    proc.err.close()


@pytest.mark.slow  # ~15 s: two spawned workers import the stack
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_no_worker_survives_a_sigkill_of_the_run(tmp_path, user_policies):
    proc, _ = _start_two_job_run(tmp_path, user_policies)
    workers = _children_of(proc.pid)
    try:
        assert len(workers) >= 2  # the two workers (and the resource tracker)
        proc.kill()
        proc.wait()
        left = _wait_gone(workers, 5.0)
        assert not left, f"{len(left)} process(es) outlived the run by 5 s"
    finally:
        _cleanup(proc, workers)


@pytest.mark.slow  # ~15 s each: two spawned workers import the stack
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_end_the_workers_and_say_how_to_resume(
    tmp_path, user_policies, sig, code
):
    proc, out = _start_two_job_run(tmp_path, user_policies)
    workers = _children_of(proc.pid)
    try:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"no exit 60 s after {sig.name}")
        assert proc.returncode == code
        left = _wait_gone(workers, 5.0)
        assert not left, f"{len(left)} worker(s) outlived the run by 5 s"
        proc.err.flush()
        last = proc.err_path.read_text().strip().splitlines()[-1]
        kept, notes = EpisodeStore(out / "episodes.csv", COLUMNS, COLUMN_TYPES).read_journal()
        assert 2 <= len(kept) < 6 and not notes
        assert last.startswith("softcontact-bench: interrupted;") and "--resume" in last
        assert f"{len(kept)} of 6 episodes" in last
    finally:
        _cleanup(proc, workers)
