"""Reliability of the tools around the envs (issue 14): a killed leaderboard run resumes to
the same tables, a failing episode is a result, untrusted run folders and results files are
never executed nor trusted, bad settings are one-line errors."""

import base64
import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from leaderboard.cli import COLUMN_TYPES, COLUMNS, main
from leaderboard.store import EpisodeStore

REPO = Path(__file__).resolve().parents[2]

POLICIES = textwrap.dedent(
    """
    import os
    import time

    import numpy as np

    from baselines.policies import FixedGains


    class Slow(FixedGains):
        # the fixed-gain controller, 10 ms per decision. Where SOFTCONTACT_TEST_GATE is set
        # (the interrupted subprocesses), the third episode and every later one wait at their
        # reset until the process is signalled: the run is still in progress when the test
        # interrupts it, however fast or loaded the machine is.
        resets = 0

        def reset(self, info=None):
            super().reset(info)
            Slow.resets += 1
            if os.environ.get("SOFTCONTACT_TEST_GATE") and Slow.resets > 2:
                deadline = time.monotonic() + 120
                while time.monotonic() < deadline:
                    time.sleep(0.05)

        def act(self, obs, info=None):
            time.sleep(0.01)
            return super().act(obs, info)


    class NanAfter(FixedGains):
        # a user policy that returns NaN after 10 steps
        def reset(self, info=None):
            super().reset(info)
            self.k = 0

        def act(self, obs, info=None):
            self.k += 1
            a = super().act(obs, info)
            return a if self.k <= 10 else np.full_like(a, np.nan)


    class Raises(FixedGains):
        def act(self, obs, info=None):
            raise RuntimeError("boom in act")


    class NoReset:
        def __init__(self, env):
            pass

        def act(self, obs, info=None):
            return np.zeros(3)


    def factory_without_reset(env):
        return NoReset(env)


    class BadMode(FixedGains):
        action_mode = "torque"
    """
)


def _config(tmp_path, policies, seeds=1, extra=""):
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(
        "scenarios: [static_cubes]\n"
        f"backends: {{reduced: {{seeds: {seeds}}}}}\n"
        f"policies: [{policies}]\n"
        "scenario_overrides: {task.duration_s: 1.0}\nsettle_s: 0.2\n" + extra
    )
    return cfg


def _args(cfg, out, *extra):
    return [
        "--config",
        str(cfg),
        "--out",
        str(out),
        "--agents-dir",
        str(out.parent / "agents"),
        "--markdown",
        "",
        "--figures",
        "",
        "--jobs",
        "1",
        "--no-progress",
        *extra,
    ]


def _rows(out):
    rows, notes = EpisodeStore(out / "episodes.csv", COLUMNS, COLUMN_TYPES).read()
    return rows, notes


# -- 1 and 3: a SIGKILLed run resumes to the same tables -----------------------------------
def _default_signals() -> None:
    # the child starts with SIGINT and SIGTERM at their defaults and unblocked, whatever the
    # test process inherited or set (dispositions set to "ignore" and blocked masks survive exec)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _interrupt_after_two_episodes(args, out, pythonpath, sig):
    """Run softcontact-bench in a subprocess; send ``sig`` once two episodes are on disk.

    The test waits for a state, not a time: the third episode of ``userpol:Slow`` is held at
    its reset (``SOFTCONTACT_TEST_GATE``), so the run cannot end before the signal. The
    child's stderr goes to a file, not a pipe: a pipe nobody reads fills up and blocks the
    child's last words."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(pythonpath), str(REPO)]),
        "SOFTCONTACT_TEST_GATE": "1",  # userpol.Slow holds its third episode until signalled
    }
    err_path = out.parent / f"stderr-{sig.name}.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "leaderboard.cli", *args],
            cwd=out.parent,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
            text=True,
            preexec_fn=_default_signals,
        )
        csv_path = out / "episodes.partial.csv"
        deadline = time.monotonic() + 120
        try:
            while time.monotonic() < deadline and proc.poll() is None:
                if csv_path.is_file() and csv_path.read_bytes().count(b"\n") >= 3:
                    break  # the header and two episodes are on disk
                time.sleep(0.02)
            assert proc.poll() is None, "the run ended before it could be interrupted"
            proc.send_signal(sig)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                pytest.fail(
                    f"no exit 60 s after {sig.name}; stderr: {err_path.read_text()[-3000:]}"
                )
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    proc.stderr_text = err_path.read_text()
    return proc


@pytest.mark.slow  # ~16 s: a run, a killed run, a resume (make test-all)
def test_sigkilled_run_resumes_to_the_uninterrupted_tables_byte_for_byte(
    tmp_path, user_policies, capsys
):
    cfg = _config(tmp_path, "'userpol:Slow', fixed, adaptive_rls", seeds=3)
    out = tmp_path / "lb"
    args = _args(cfg, out)
    assert main(args) == 0
    reference = {n: (out / n).read_bytes() for n in ("summary.csv", "summary.json")}
    n_total = len(_rows(out)[0])
    assert n_total == 9
    shutil.rmtree(out)

    proc = _interrupt_after_two_episodes(args, out, user_policies, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    kept, notes = _rows(out)
    assert 2 <= len(kept) < n_total and not notes  # every finished episode, nothing torn
    capsys.readouterr()
    assert main(args + ["--resume"]) == 0
    assert f"({len(kept)} reused)" in capsys.readouterr().out
    for name, data in reference.items():
        assert (out / name).read_bytes() == data, name


@pytest.mark.slow  # ~20 s: a subprocess run, interrupted (make test-all)
def test_ctrl_c_keeps_the_finished_episodes_and_says_how_to_resume(tmp_path, user_policies):
    cfg = _config(tmp_path, "'userpol:Slow'", seeds=6)
    out = tmp_path / "lb"
    out.mkdir()
    (out / "episodes.csv").write_text("a previous run's results\n")
    proc = _interrupt_after_two_episodes(_args(cfg, out), out, user_policies, signal.SIGINT)
    assert proc.returncode == 130
    # the previous results stay until this run has finished
    assert (out / "episodes.csv").read_text() == "a previous run's results\n"
    last = proc.stderr_text.strip().splitlines()[-1]
    store = EpisodeStore(out / "episodes.csv", COLUMNS, COLUMN_TYPES)
    kept, notes = store.read_journal()
    assert 2 <= len(kept) < 6 and not notes
    assert last.startswith("softcontact-bench: interrupted;") and "--resume" in last
    assert f"{len(kept)} of 6 episodes" in last


def test_floats_round_trip_exactly_through_episodes_csv(tmp_path):
    store = EpisodeStore(tmp_path / "e.csv", COLUMNS, COLUMN_TYPES)
    store.path.write_text("old results\n")
    row = {c: 0.1 + 1e-17 * i for i, c in enumerate(COLUMNS)}
    row.update({c: 'x,y "q"' for c, t in COLUMN_TYPES.items() if t is str})
    row.update(seed=3, steps=np.int64(50), unsafe=np.bool_(True), rmse_n=np.float64(1 / 3))
    row["mae_n"] = float("nan")
    store.start()
    store.append(row)
    store.close()
    assert store.path.read_text() == "old results\n"  # until the run finishes
    (back,), notes = store.read_journal()
    assert not notes
    assert back["rmse_n"] == 1 / 3 and back["return"] == row["return"]
    assert np.isnan(back["mae_n"]) and back["unsafe"] is True and back["steps"] == 50
    assert back["policy"] == 'x,y "q"'


def test_bad_rows_are_dropped_and_recomputed_never_rewritten(tmp_path, capsys):
    cfg = _config(tmp_path, "fixed, adaptive_rls", seeds=2)
    out = tmp_path / "lb"
    args = _args(cfg, out)
    assert main(args) == 0
    reference = (out / "summary.json").read_bytes()
    path = out / "episodes.csv"
    lines = path.read_bytes().split(b"\n")
    header = lines[0].decode().split(",")
    cells = lines[1].decode().split(",")
    cells[header.index("rmse_n")] = "abc"  # a matching digest but a broken number
    lines[1] = ",".join(cells).encode()
    lines[2] = lines[2][:3] + b"\xff\xfe" + lines[2][3:]  # not UTF-8
    lines[4] = lines[4][:25]  # a torn last line, as a kill in mid-write would leave
    path.write_bytes(b"\n".join(lines[:5]))
    capsys.readouterr()
    assert main(args + ["--resume"]) == 0
    got = capsys.readouterr().out
    assert "line 2: rmse_n='abc' is not a number: dropped" in got
    assert "line 3: not UTF-8: dropped" in got
    assert "line 5: " in got and "cells, expected" in got
    assert "(1 reused)" in got  # 4 episodes: 2 bad, 1 torn, 1 good
    data = path.read_bytes()
    assert b"abc" not in data and b"\xff" not in data
    rows, notes = _rows(out)
    assert len(rows) == 4 and not notes
    assert (out / "summary.json").read_bytes() == reference
    # and the next resume reuses everything
    assert main(args + ["--resume"]) == 0
    assert "(4 reused)" in capsys.readouterr().out


# -- 2: a failing episode is a result --------------------------------------------------------
def test_failing_user_policies_are_recorded_and_the_run_exits_non_zero(
    tmp_path, user_policies, capsys
):
    cfg = _config(tmp_path, "'userpol:NanAfter', 'userpol:Raises', fixed", seeds=2)
    out = tmp_path / "lb"
    assert main(_args(cfg, out)) == 1
    err = capsys.readouterr().err.strip().splitlines()
    rows, _ = _rows(out)
    by = {}
    for r in rows:
        by.setdefault(r["policy"], []).append(r)
    assert len(rows) == 6  # the run completed
    for r in by["NanAfter"]:
        assert "non-finite action" in r["failed"] and r["unsafe"] and r["steps"] == 10
        assert r["unsafe_cause"] == "failed" and np.isnan(r["rmse_n"])
    for r in by["Raises"]:
        assert r["failed"] == "RuntimeError: boom in act" and r["kind"] == "user"
    assert all(r["failed"] == "" and np.isfinite(r["rmse_n"]) for r in by["fixed"])
    assert len(err) == 4 and all(
        line.startswith("softcontact-bench: episode failed") for line in err
    )
    summary = json.loads((out / "summary.json").read_text())["summary"]
    nan_after = next(g for g in summary if g["policy"] == "NanAfter")
    assert nan_after["unsafe"] == 2  # counted unsafe: ranked after every safe entry
    # failed episodes are run again by --resume; the others are reused
    assert main(_args(cfg, out, "--resume")) == 1
    assert "(2 reused)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("policy", "match"),
    [
        ("userpol:NoReset", "has no reset() method"),
        ("os:getcwd", "must take the env as its one argument"),
        ("userpol:factory_without_reset", "no reset() method"),
        ("userpol:BadMode", "action_mode"),
    ],
)
def test_unbuildable_policies_are_refused_before_any_episode(
    tmp_path, user_policies, capsys, policy, match
):
    cfg = _config(tmp_path, "fixed")
    out = tmp_path / "lb"
    assert main(_args(cfg, out, "--policy", policy)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-bench:") and match in err[0]
    assert not (out / "episodes.csv").exists()


def test_unwritable_output_is_found_before_any_episode(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cfg = _config(tmp_path, "fixed")
    t0 = time.perf_counter()
    assert main(_args(cfg, blocker / "lb")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-bench: --out") and "writable" in err[0]
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("settle_s: abc\n", "settle_s='abc'"),
        ("settle_s: true\n", "settle_s=True"),
        ("scenarios: static_cubes\n", "scenarios='static_cubes': must be a list"),
        ("policies: fixed\n", "policies='fixed': must be a list"),
        ("backends: {reduced: {seeds: true}}\n", "backends.reduced"),
        ("settle_s: 1.0\nsettle_s: 2.0\n", "duplicate key 'settle_s'"),
        ("agents: {algos: ppo}\n", "agents.algos"),
    ],
)
def test_bad_benchmark_yaml_is_a_one_line_error(tmp_path, capsys, text, match):
    cfg = tmp_path / "bad.yaml"
    base = "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 1}}\npolicies: [fixed]\n"
    keys = {line.split(":")[0] for line in text.splitlines()}
    kept = [ln + "\n" for ln in base.splitlines() if ln.split(":")[0] not in keys]
    cfg.write_text("".join(kept) + text)
    assert main(_args(cfg, tmp_path / "lb")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-bench:") and match in err[0], err


@pytest.mark.parametrize(
    ("content", "match"),
    [(b"5\n", "must hold a mapping"), (b"\xff\xfe\x00\x01", "binary"), (b"a: \xe9\n", "UTF-8")],
)
def test_benchmark_file_that_is_not_a_yaml_mapping_is_one_line(tmp_path, capsys, content, match):
    cfg = tmp_path / "bad.yaml"
    cfg.write_bytes(content)
    assert main(_args(cfg, tmp_path / "lb")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]


# -- 5: untrusted run folders ----------------------------------------------------------------
SETS = ["total_timesteps=64", "n_envs=4", "n_steps=16", "batch_size=64", "n_eval_episodes=1"]


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """A tiny PPO run folder (a few seconds of training)."""
    from agents.train import main as train_main

    out = tmp_path_factory.mktemp("agents") / "ppo-seed0"
    sets = [x for s in SETS for x in ("--set", s)]
    assert train_main(["--algo", "ppo", "--seed", "0", "--out", str(out), *sets]) == 0
    return out


@pytest.fixture
def run_copy(trained_run, tmp_path):
    dst = tmp_path / "ppo-seed0"
    shutil.copytree(trained_run, dst)
    return dst


def _env():
    from softcontact_env.envs import SoftContactEnv

    return SoftContactEnv("static_cubes", backend="reduced", duration_s=0.2)


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_crafted_pickle_in_a_run_folder_is_never_executed(run_copy, tmp_path):
    from agents.policy import LearnedPolicy

    marker = tmp_path / "pwned"
    evil = pickle.dumps(_Payload(marker))
    pickle.loads(evil)  # the payload works: unpickling it creates the marker
    assert marker.exists()
    marker.unlink()
    (run_copy / "vecnormalize.pkl").write_bytes(evil)
    # and in every pickled entry of model.zip, plus one of its own
    src = run_copy / "model.zip"
    with zipfile.ZipFile(src) as z:
        members = {n: z.read(n) for n in z.namelist()}
    data = json.loads(members["data"])
    blob = {":type:": "<class 'x'>", ":serialized:": base64.b64encode(evil).decode()}
    serialized = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    assert "observation_space" in serialized
    for k in serialized + ["extra_entry"]:
        data[k] = blob
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(src, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    policy = LearnedPolicy(_env(), run_copy)
    env = _env()
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(policy.act(obs, info)))
    assert not marker.exists()


def _corrupt(run, name, how):
    path = run / name
    if how == "truncate":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif how == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(how)


@pytest.mark.parametrize(
    ("name", "how", "match"),
    [
        ("model.zip", "truncate", "model.zip"),
        ("config.yaml", "empty", "config.yaml: has no 'hyperparams'"),
        ("config.yaml", b"hyperparams: {algo: ppo}\n", "hyperparams.seed"),
        ("config.yaml", b"\xff\xfe", "config.yaml: not a readable YAML"),
        ("vecnormalize.npz", "truncate", "vecnormalize.npz"),
        ("vecnormalize.npz", b"not an npz", "vecnormalize.npz"),
    ],
)
def test_malformed_run_folder_is_a_value_error_naming_the_file(run_copy, name, how, match):
    from agents.policy import LearnedPolicy

    _corrupt(run_copy, name, how)
    with pytest.raises(ValueError, match=match):
        LearnedPolicy(_env(), run_copy)


def test_a_swapped_algo_is_a_value_error_naming_model_zip(run_copy):
    from agents.policy import LearnedPolicy

    cfg = run_copy / "config.yaml"
    cfg.write_text(cfg.read_text().replace("algo: ppo", "algo: sac"))
    with pytest.raises(ValueError, match="model.zip: cannot be loaded as a sac model"):
        LearnedPolicy(_env(), run_copy)


def test_normalisation_statistics_are_arrays_loaded_into_vecnormalize(run_copy):
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.policy import LearnedPolicy

    assert not (run_copy / "vecnormalize.pkl").exists()
    policy = LearnedPolicy(_env(), run_copy)
    stats = np.load(run_copy / "vecnormalize.npz", allow_pickle=False)
    assert isinstance(policy._normalizer, VecNormalize)
    obs = np.linspace(-1.0, 1.0, stats["obs_mean"].size).astype(np.float32)
    expected = np.clip(
        (obs - stats["obs_mean"]) / np.sqrt(stats["obs_var"] + stats["epsilon"]),
        -stats["clip_obs"],
        stats["clip_obs"],
    )
    np.testing.assert_allclose(policy._normalizer.normalize_obs(obs[None])[0], expected, rtol=1e-6)


def test_truncated_agent_is_refused_before_any_episode(trained_run, tmp_path, capsys):
    agents = tmp_path / "agents"
    shutil.copytree(trained_run, agents / "ppo-seed0")
    overrides = ", ".join(s.replace("=", ": ") for s in SETS)
    cfg = _config(
        tmp_path,
        "fixed",
        extra=f"agents: {{algos: [ppo], seeds: [0], overrides: {{{overrides}}}}}\n",
    )
    out = tmp_path / "lb"
    _corrupt(agents / "ppo-seed0", "model.zip", "truncate")
    assert main(_args(cfg, out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1  # one line per entry and backend that cannot be built
    assert err[0].startswith("softcontact-bench: ppo-seed0 on reduced") and "model.zip" in err[0]
    assert not (out / "episodes.csv").exists()


def test_truncated_train_json_is_a_value_error_naming_it(tmp_path):
    from agents.policy import RUN_FILES
    from agents.train import TrainArgs
    from leaderboard.cli import agent_is_stale

    run = tmp_path / "ppo-seed0"
    run.mkdir()
    for name in RUN_FILES:
        (run / name).write_text("{")
    with pytest.raises(ValueError, match=r"train\.json: not valid JSON"):
        agent_is_stale(TrainArgs("ppo", 0, run))
    (run / "train.json").write_bytes(b"\xff")
    with pytest.raises(ValueError, match=r"train\.json"):
        agent_is_stale(TrainArgs("ppo", 0, run))


# -- 9: softcontact-train --set --------------------------------------------------------------
def test_set_values_take_the_type_of_the_hyperparameter():
    from agents.train import _parse_set, load_hyperparams

    hp = load_hyperparams("sac", overrides=_parse_set(["learning_rate=1e-3", "gamma=1"]))
    assert hp["learning_rate"] == 1e-3 and isinstance(hp["learning_rate"], float)
    assert hp["gamma"] == 1.0 and isinstance(hp["gamma"], float)


@pytest.mark.parametrize(
    ("item", "match"),
    [
        ("normalize=5", "normalize=5: must be a mapping"),
        ("policy_kwargs=...", r"--set 'policy_kwargs=\.\.\.'.*not a YAML value"),
        ("gamma=2.0", r"gamma=2.0: must lie in \(0.0, 1.0\]"),
        ("learning_rate=true", "learning_rate=True: must be a number"),
        ("normalize={norm_obs: 1}", "normalize.norm_obs=1: must be a bool"),
        ("normalize={clip: 1.0}", "unknown key 'normalize.clip'"),
        ("policy_kwargs={no_such_arg: 1}", "TypeError"),
        ("batch_size=[1", "not a YAML value"),
    ],
)
def test_bad_set_values_are_one_line_and_leave_no_run_folder(tmp_path, capsys, item, match):
    from agents.train import main as train_main

    out = tmp_path / "run"
    args = ["--algo", "sac", "--out", str(out), "--set", "n_envs=2", "--set", item]
    assert train_main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-train:"), err
    assert re.search(match, err[0]), err[0]
    assert not out.exists()


def test_nested_scenario_overrides_in_a_benchmark_run(tmp_path):
    cfg = tmp_path / "nested.yaml"
    cfg.write_text(
        "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 1}}\npolicies: [fixed]\n"
        "scenario_overrides: {task: {duration_s: 0.5}}\nsettle_s: 0.2\n"
    )
    out = tmp_path / "lb"
    assert main(_args(cfg, out)) == 0
    (row,), _ = _rows(out)
    assert row["steps"] == 25 and row["failed"] == ""  # 0.5 s at 50 Hz
