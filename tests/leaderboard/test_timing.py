"""leaderboard.timing: the split of a reduced episode's wall time is the leaderboard's episode."""

import json

import pytest

from leaderboard.episodes import run_episode
from leaderboard.suite import EpisodeTask
from leaderboard.timing import episode_split, main

SHORT = (("task.duration_s", 0.5),)


@pytest.mark.parametrize("policy", ["fixed", "adaptive_rls"])
def test_episode_split_times_the_leaderboard_episode(policy):
    task = EpisodeTask(policy, "static_cubes", "reduced", 0, scenario_overrides=SHORT)
    row = run_episode(task)
    split = episode_split(policy, "static_cubes", seed=0, scenario_overrides=SHORT)
    # the same episode: as many steps as the leaderboard's row of it
    assert split["steps"] == row["steps"] > 0
    # env.step and act() are timed inside the episode's wall time, each a positive part of it
    assert 0 < split["step_s"] and 0 < split["act_s"]
    assert split["step_s"] + split["act_s"] < split["wall_s"]


@pytest.mark.slow
def test_cli_prints_the_split_and_the_bound(capsys):
    assert (
        main(
            ["--policy", "fixed", "--scenario", "static_cubes", "--seeds", "2", "--duration", "0.5"]
        )
        == 0
    )
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    total = next(r for r in rows if r["name"] == "episode_split_total")
    assert 0 < total["step_share"] < 1
    assert total["bound_if_env_step_free"] == pytest.approx(1 / (1 - total["step_share"]), 1e-2)
    steps = [(r["N"], r.get("path")) for r in rows if r["name"] == "vector_env_step"]
    assert steps == [(1, None), (2, "compiled_rows"), (2, "batched_loop")]
    assert [r["N"] for r in rows if r["name"] == "rls_update"] == [1, 2]
    steps = [(r["N"], r["path"]) for r in rows if r["name"] == "rls_step"]
    assert steps == [(1, "compiled"), (2, "compiled"), (1, "numpy"), (2, "numpy")]
    assert not [r for r in rows if r["name"] == "tissue_force"]  # the path is gone


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--seeds", "0"], "--seeds=0"),
        (["--duration", "-1"], "--duration=-1.0"),
        (["--policy", "no_such_policy", "--scenario", "static_cubes"], "no_such_policy"),
    ],
)
def test_cli_user_error_is_one_line(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and match in err


@pytest.mark.slow
def test_cli_cells_times_both_paths_on_equal_rows(capsys):
    assert (
        main(
            [
                "--policy",
                "adaptive_rls",
                "--scenario",
                "static_cubes",
                "--seeds",
                "2",
                "--duration",
                "0.5",
                "--cells",
            ]
        )
        == 0
    )
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    cell = next(r for r in rows if r["name"] == "cell_wall")
    assert cell["policy"] == "adaptive_rls" and cell["rows_equal"] is True
    # the figures as printed: speedup and episodes_s to 3 decimals, value to 6 significant
    # digits; the recomputed ratio may differ from the printed one by their rounding alone
    ratio = cell["episodes_s"] / cell["value"]
    bound = 5e-4 + 5e-4 / cell["value"] + ratio * 1e-5
    assert abs(cell["speedup"] - ratio) <= bound
    assert next(r for r in rows if r["name"] == "cell_wall_total")["N"] == 2
