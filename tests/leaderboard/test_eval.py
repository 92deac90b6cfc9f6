"""softcontact-eval: the metrics table, its files, the trace figure, the video, the three policy
forms, and one-line user errors."""

import csv
import json
import math
import subprocess
import sys

import pytest

from agents.train import TrainArgs, train
from leaderboard.cli import run_episode
from leaderboard.evaluate import EVAL_COLUMNS, main
from leaderboard.suite import EpisodeTask

SHORT = ["--duration-s", "1.5"]


def _same(a, b):
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def test_eval_writes_table_files_and_figure_equal_to_the_leaderboard(tmp_path, capsys):
    import matplotlib.image as mpimg

    out = tmp_path / "ev"
    args = ["--policy", "adaptive_rls", "--scenario", "random_tissue", "--seeds", "2"]
    assert main([*args, *SHORT, "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "rmse_n" in printed and "mean" in printed and "std" in printed
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert [r["seed"] for r in rows] == [str(s) for s in summary["seeds"]]
    assert summary["scenario"] == "random_tissue" and summary["kind"] == "reference"
    # the same episode the leaderboard plays, the same numbers
    for ep in summary["episodes"]:
        task = EpisodeTask(
            "adaptive_rls", "random_tissue", "reduced", ep["seed"], None,
            (("task.duration_s", 1.5),), 1.0,
        )  # fmt: skip
        row = run_episode(task)
        for c in EVAL_COLUMNS:
            assert _same(ep[c], row[c]), c
        assert float(rows[summary["episodes"].index(ep)]["rmse_n"]) == row["rmse_n"]
    img = mpimg.imread(out / "trace.png")
    assert img.ndim == 3 and img.shape[0] > 200


def test_eval_a_user_class_from_a_yaml_scenario_with_a_seed_list(tmp_path, capsys):
    from softcontact_env.config import scenario_dir

    yaml_path = tmp_path / "my_tissue.yaml"
    yaml_path.write_text((scenario_dir() / "static_cubes.yaml").read_text())
    out = tmp_path / "ev"
    spec = "baselines.policies:FixedGains"
    argv = ["--policy", spec, "--scenario", str(yaml_path), "--seeds", "4,1", "--out", str(out)]
    assert main([*argv, *SHORT]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "my_tissue" and summary["seeds"] == [4, 1]
    assert summary["policy"] == "FixedGains" and summary["kind"] == "user"
    assert summary["mean"]["unsafe"] == sum(e["unsafe"] for e in summary["episodes"])


@pytest.mark.slow
def test_eval_a_training_run_folder_with_a_video(tmp_path):
    import imageio.v2 as imageio

    run = tmp_path / "ppo-seed0"
    tiny = {"total_timesteps": 128, "n_envs": 2, "n_steps": 32, "batch_size": 32}
    train(TrainArgs("ppo", 0, run, None, {**tiny, "n_eval_episodes": 1, "eval_freq": 32}))
    out, video = tmp_path / "ev", tmp_path / "ppo.gif"
    argv = ["--policy", str(run), "--scenario", "static_cubes", "--out", str(out)]
    assert main([*argv, "--duration-s", "0.2", "--video", str(video)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == "learned" and summary["policy"] == "ppo-seed0"
    frames = imageio.mimread(video)
    # a frame after the reset, then one every 5 steps of the 0.2 s (10-step) episode
    assert len(frames) == 3 and frames[0].shape[2] == 3


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--policy", "nope"], "not a reference policy"),
        (["--policy", "results/agents/nope-seed0"], "no such run folder"),
        (["--policy", "fixed", "--scenario", "nowhere.yaml"], "nowhere.yaml"),
        (["--policy", "fixed", "--seeds", "0"], "--seeds"),
        (["--policy", "fixed", "--seeds", "a,b"], "--seeds"),
        (["--policy", "fixed", "--video", "x.avi"], "--video"),
        (["--policy", "fixed", "--duration-s", "-1"], "--duration-s"),
        (["--policy", "fixed", "--set", "sensor.noise_std_n=-1"], "sensor.noise_std_n"),
    ],
)
def test_eval_user_errors_are_one_line_exit_2(extra, message, tmp_path, capsys):
    # in this process (main's return and stderr); the entry point as a process: below
    assert main([*extra, "--out", str(tmp_path), "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("softcontact-eval: ") and message in lines[0]
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.slow
def test_eval_user_error_as_a_process_is_one_line_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "leaderboard.evaluate", "--policy", "nope", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("softcontact-eval: ")
    assert "not a reference policy" in lines[0]


def test_eval_set_overrides_the_scenario(tmp_path):
    import json

    from leaderboard.evaluate import main

    argv = ["--policy", "fixed", "--scenario", "static_cubes", "--duration-s", "2.0"]
    rmse = []
    for i, extra in enumerate([[], ["--set", "task.force_desired_n=3.0"]]):
        assert main([*argv, *extra, "--out", str(tmp_path / f"ev{i}"), "--no-progress"]) == 0
        summary = json.loads((tmp_path / f"ev{i}" / "summary.json").read_text())
        rmse.append(summary["mean"]["rmse_n"])
    assert rmse[0] != rmse[1]


def test_a_sensing_reference_gets_the_channel_its_scenario_lacks():
    from leaderboard.entries import PolicyEntry

    assert PolicyEntry("imaging_ff").channel_overrides("cardiac") == {"sensor.imaging": {}}
    assert PolicyEntry("predictive_ff_ecg").channel_overrides("cardiac") == {"sensor.ecg": {}}
    # a channel the scenario has keeps its settings; other policies get nothing
    given = {"sensor.imaging": {"rate_hz": 30.0}}
    assert PolicyEntry("imaging_ff").channel_overrides("cardiac", given) == {}
    assert PolicyEntry("predictive_ff").channel_overrides("cardiac") == {}


def test_eval_into_a_folder_another_run_holds_exits_2_naming_it(tmp_path, capsys):
    import os

    from softcontact_env.tools.io import hold_folder

    out = tmp_path / "held"
    held = hold_folder(out, "softcontact-eval", "softcontact-eval --out held (the first run)")
    argv = ["--policy", "fixed", "--scenario", "static_cubes", "--backend", "reduced"]
    try:
        assert main([*argv, *SHORT, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "(the first run)" in err[0] and f"pid {os.getpid()}" in err[0]
        assert not (out / "episodes.csv").exists()
    finally:
        held.release()
    assert main([*argv, *SHORT, "--out", str(out), "--no-progress"]) == 0
    assert (out / "episodes.csv").is_file()
