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
from test_reliability_bench import REPO, _args, _config, _default_signals

from leaderboard.cli import COLUMN_TYPES, COLUMNS
from leaderboard.store import EpisodeStore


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


# -- item 4: every output and input checked first; a late failure keeps the episodes -------
def _bench_args(tmp_path, *extra):
    cfg = _config(tmp_path, "fixed", seeds=2)
    return _args(cfg, tmp_path / "lb", *extra)


def _set(args, opt, value):
    args = list(args)
    args[args.index(opt) + 1] = value
    return args


@pytest.mark.parametrize(
    ("make", "opt", "value", "match"),
    [
        (lambda t: (t / "md").mkdir(), "--markdown", "md", "--markdown"),
        (lambda t: (t / "figs").write_text(""), "--figures", "figs", "--figures"),
        (lambda t: (t / "lb" / "summary.json").mkdir(parents=True), None, None, "summary.json"),
        (lambda t: (t / "lb" / "LEADERBOARD.md").mkdir(parents=True), None, None, "LEADERBOARD"),
    ],
)
def test_an_output_that_cannot_be_written_stops_the_run_before_any_episode(
    tmp_path, capsys, make, opt, value, match
):
    from leaderboard.cli import main

    make(tmp_path)
    args = _bench_args(tmp_path)
    if opt is not None:
        args = _set(args, opt, str(tmp_path / value))
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-bench: ") and match in err[0], err
    assert "is a f" in err[0]  # "is a folder, not a file" / "is a file, not a folder"
    assert not (tmp_path / "lb" / "episodes.partial.csv").exists()


def _agent_folder(tmp_path, evaluations: bytes):
    import json

    run = tmp_path / "agents" / "ppo-seed0"
    run.mkdir(parents=True)
    info = {"hyperparams_digest": "d", "seconds": 1.0, "timesteps": 64, "final_eval_return": 0}
    (run / "train.json").write_text(json.dumps(info))
    (run / "evaluations.npz").write_bytes(evaluations)
    return run


def test_a_corrupt_evaluations_npz_is_found_in_the_preflight_naming_it(tmp_path):
    import io
    import types

    import numpy as np

    from leaderboard.cli import _preflight_inputs
    from leaderboard.report import read_evaluations

    buf = io.BytesIO()
    np.savez(buf, timesteps=np.arange(3), rmse_n=np.ones((3, 2)), unsafe=np.zeros((3, 2), bool))
    good = buf.getvalue()
    run = _agent_folder(tmp_path, good[: len(good) // 2])  # truncated, as a full disk leaves
    cfg = types.SimpleNamespace(agent_runs=[("ppo", 0)])
    (problem,) = _preflight_inputs(cfg, tmp_path / "agents")
    assert str(run / "evaluations.npz") in problem and "not a readable npz" in problem
    (run / "evaluations.npz").write_bytes(good)
    assert _preflight_inputs(cfg, tmp_path / "agents") == []
    assert read_evaluations(run)["rmse_n"].shape == (3, 2)
    np.savez(run / "evaluations.npz", timesteps=np.arange(2), rmse_n=np.ones((3, 2)))
    with pytest.raises(ValueError, match="evaluations.npz: has no 'unsafe'"):
        read_evaluations(run)


def test_a_figure_that_fails_late_still_writes_the_tables(tmp_path, capsys, monkeypatch):
    import leaderboard.cli as cli

    def broken(cfg, agents_dir, path):
        raise ValueError("results/agents/ppo-seed0/evaluations.npz: not a readable npz")

    monkeypatch.setattr(cli, "learning_curve_figure", broken)
    args = _set(_bench_args(tmp_path), "--figures", str(tmp_path / "figs"))
    assert cli.main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "learning curves not drawn" in err[0] and "evaluations.npz" in err[0]
    assert (tmp_path / "lb" / "LEADERBOARD.md").is_file()
    assert (tmp_path / "lb" / "episodes.csv").is_file()


def _disk_full(path):
    import errno

    return OSError(errno.ENOSPC, "No space left on device", str(path))


def test_a_full_disk_at_the_tables_is_one_line_that_says_how_to_resume(
    tmp_path, capsys, monkeypatch
):
    import leaderboard.cli as cli

    real = cli.write_text_atomic

    def full(path, text):
        if Path(path).name == "summary.json":
            raise _disk_full(path)
        real(path, text)

    monkeypatch.setattr(cli, "write_text_atomic", full)
    args = _bench_args(tmp_path)
    assert cli.main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "summary.json: No space left on device" in err[0]
    assert "2 of 2 episodes" in err[0] and "--resume" in err[0]
    monkeypatch.setattr(cli, "write_text_atomic", real)
    assert cli.main(args + ["--resume"]) == 0
    assert "(2 reused)" in capsys.readouterr().out


def test_a_full_disk_at_the_journal_keeps_the_episodes_before_it(tmp_path, capsys, monkeypatch):
    import leaderboard.cli as cli

    real, calls = EpisodeStore.append, []

    def full(self, row):
        calls.append(1)
        if len(calls) == 2:
            raise _disk_full(self.journal)
        real(self, row)

    monkeypatch.setattr(EpisodeStore, "append", full)
    args = _bench_args(tmp_path, "--no-batch")
    assert cli.main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], err
    assert "1 of 2 episodes are in" in err[0] and "episodes.partial.csv" in err[0]
    assert "Traceback" not in err[0]
    monkeypatch.setattr(EpisodeStore, "append", real)
    assert cli.main(args + ["--resume"]) == 0
    assert "(1 reused)" in capsys.readouterr().out


# -- items 4 and 6: softcontact-eval checks its outputs first; user errors are one line ----
def _eval(tmp_path, *args):
    from leaderboard.evaluate import main

    base = ["--scenario", "static_cubes", "--duration-s", "0.3", "--no-progress"]
    if "--out" not in args:
        base += ["--out", str(tmp_path / "ev")]
    return main([*base, *args])


@pytest.mark.parametrize(
    ("policy", "match"),
    [
        ("userpol:Raises", "policy Raises on static_cubes (reduced, seed 0) failed: RuntimeError"),
        ("os:system", "policy system on static_cubes (reduced, seed 0) failed: TypeError"),
        ("..x:Y", "'..x:Y': must be 'module:Class'"),
        (":Y", "':Y': must be 'module:Class'"),
        ("x:", "'x:': must be 'module:Class'"),
        ("results/agents/no-such-run", "no such run folder"),
        ("./no-such-run", "no such run folder"),
    ],
)
def test_eval_user_errors_are_one_line_and_exit_2(tmp_path, capsys, user_policies, policy, match):
    assert _eval(tmp_path, "--policy", policy) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-eval: ") and match in err[0], err


@pytest.mark.parametrize(
    ("make", "opt", "value", "match"),
    [
        (lambda t: (t / "f").write_text(""), "--out", "f", "is a file, not a folder"),
        (lambda t: (t / "ev" / "summary.json").mkdir(parents=True), None, None, "is a folder"),
        (lambda t: (t / "v.mp4").mkdir(), "--video", "v.mp4", "is a folder, not a file"),
        (lambda t: (t / "f").write_text(""), "--video", "f/v.mp4", "not writable"),
    ],
)
def test_eval_outputs_are_checked_before_any_episode(tmp_path, capsys, make, opt, value, match):
    make(tmp_path)
    args = ["--policy", "fixed"] + ([opt, str(tmp_path / value)] if opt else [])
    assert _eval(tmp_path, *args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-eval: ") and match in err[0], err
    assert "episode(s)" not in captured.out  # no episode ran


def test_eval_full_disk_is_one_line(tmp_path, capsys, monkeypatch):
    import leaderboard.evaluate as ev

    def full(path, text):
        raise _disk_full(path)

    monkeypatch.setattr(ev, "write_text_atomic", full)
    assert _eval(tmp_path, "--policy", "fixed") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "summary.json: No space left on device" in err[0], err
