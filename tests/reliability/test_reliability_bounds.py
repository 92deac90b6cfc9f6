"""Issue 29 item 5: inputs without bounds. A settings file's size, its nesting depth, an
integer too large for a float, the seeds count and the frame stack are each bounded, and
beyond the bound a ``ValueError`` naming the field and the value (never ``MemoryError``,
``RecursionError`` nor ``OverflowError``)."""

import json
import os
from pathlib import Path

import pytest

from softcontact_env.config import load_scenario, load_yaml
from softcontact_env.tools.io import (
    MAX_INPUT_BYTES,
    MAX_NESTING,
    load_json_bounded,
    nesting_depth,
    read_bounded,
)

DEEP_FLOW = "a: " + "[" * 5000 + "]" * 5000 + "\n"
DEEP_BLOCK = "".join(f"{'  ' * i}k{i}:\n" for i in range(MAX_NESTING + 5)) + "  " * 70 + "v: 1\n"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_a_file_that_never_ends_is_refused_after_the_limit():
    with pytest.raises(ValueError, match=r"scenario='/dev/zero': larger than \d+ bytes"):
        load_scenario("/dev/zero")


def test_a_file_one_byte_over_the_limit_is_refused_at_the_limit_it_is_read(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"#" * MAX_INPUT_BYTES)
    assert len(read_bounded(path)) == MAX_INPUT_BYTES
    with open(path, "ab") as f:
        f.write(b"#")
    with pytest.raises(ValueError, match=f"larger than {MAX_INPUT_BYTES} bytes"):
        read_bounded(path, "scenario")


@pytest.mark.parametrize("text", [DEEP_FLOW, DEEP_BLOCK], ids=["flow", "block"])
def test_deep_yaml_is_a_value_error_naming_the_limit(tmp_path, text):
    with pytest.raises(ValueError, match=f"nested deeper than {MAX_NESTING} levels"):
        load_yaml(text, "x.yaml")
    path = tmp_path / "deep.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"scenario='{path}'.*nested deeper than {MAX_NESTING}"):
        load_scenario(str(path))


def test_nesting_at_the_limit_still_loads():
    text = "[" * MAX_NESTING + "]" * MAX_NESTING
    assert nesting_depth(load_yaml(text)) == MAX_NESTING
    assert nesting_depth(load_json_bounded(text, "x.json")) == MAX_NESTING


def test_deep_benchmark_yaml_is_one_line_exit_2(tmp_path, capsys):
    from leaderboard.cli import main

    cfg = tmp_path / "bench.yaml"
    cfg.write_text("scenarios: [static_cubes]\npolicies: [fixed]\n" + DEEP_FLOW)
    assert main(["--config", str(cfg), "--out", str(tmp_path / "lb"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nested deeper than" in err[0], err


def _run_folder(tmp_path, config_text: str, train: str):
    run = tmp_path / "ppo-seed0"
    run.mkdir()
    (run / "config.yaml").write_text(config_text)
    (run / "train.json").write_text(train)
    return run


def test_a_deep_run_folder_config_yaml_is_a_value_error_naming_it(tmp_path):
    from agents.policy import read_run_config

    run = _run_folder(tmp_path, "hyperparams:\n" + DEEP_FLOW.replace("a:", "  a:"), "{}")
    with pytest.raises(ValueError, match=r"config\.yaml: not a readable YAML.*nested deeper"):
        read_run_config(run)


def test_a_deep_or_huge_train_json_is_a_value_error_naming_it(tmp_path):
    from leaderboard.training import read_train_json

    run = _run_folder(tmp_path, "", "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=rf"train\.json: nested deeper than {MAX_NESTING}"):
        read_train_json(run)
    (run / "train.json").write_text(json.dumps({"a": " " * MAX_INPUT_BYTES}))
    with pytest.raises(ValueError, match=r"train\.json=.*larger than"):
        read_train_json(run)


HUGE = 10**400  # more than the largest float (about 1.8e308)


def test_an_integer_too_large_for_a_float_is_a_value_error_naming_the_field():
    with pytest.raises(ValueError, match=r"task\.duration_s=<an integer of 1329 bits>: is too"):
        load_scenario("static_cubes", **{"task.duration_s": HUGE})
    with pytest.raises(ValueError, match="too large for a float"):
        load_scenario("static_cubes", **{"task.duration_s": load_yaml("9" * 400)})


def test_a_huge_hyperparameter_is_a_value_error_naming_it():
    from agents.hyperparams import load_hyperparams

    with pytest.raises(ValueError, match="gamma=<an integer of 1329 bits>: is too large"):
        load_hyperparams("ppo", overrides={"gamma": HUGE})
    with pytest.raises(ValueError, match="n_envs=<an integer of 1329 bits>: must be a finite"):
        load_hyperparams("ppo", overrides={"n_envs": HUGE})


@pytest.mark.parametrize(
    ("item", "match"),
    [
        ("backends.reduced.seeds=100000000000", "backends.reduced.seeds=100000000000: must be"),
        ("agents.overrides.frame_stack=100000000", "frame_stack=100000000: must lie in"),
        ("agents.seeds=[" + ",".join(map(str, range(1001))) + "]", "agents.seeds: 1001"),
        ("agents.seeds=[4294967296]", r"agents.seeds\[0\]=4294967296"),
        ("settle_s=" + "9" * 400, "settle_s=<an integer of 1329 bits>: is too large"),
    ],
)
def test_bench_bounds_are_one_line_exit_2(tmp_path, capsys, item, match):
    import re

    from leaderboard.cli import main

    args = ["--config", "quick", "--out", str(tmp_path / "lb"), "--no-progress", "--set", item]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err
    assert not Path(tmp_path / "lb" / "episodes.partial.csv").exists()


@pytest.mark.parametrize(
    ("seeds", "match"),
    [
        ("100000000000", "the count must be <= 10000"),
        (",".join(["1"] * 10001), "10001 seeds, at most"),
    ],
)
def test_eval_seeds_are_bounded(tmp_path, capsys, seeds, match):
    import re

    from leaderboard.evaluate import main

    args = ["--policy", "fixed", "--scenario", "static_cubes", "--seeds", seeds]
    assert main([*args, "--out", str(tmp_path / "ev"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err


def test_a_run_folder_frame_stack_beyond_the_bound_is_refused():
    from agents.hyperparams import MAX_FRAME_STACK, load_hyperparams

    assert load_hyperparams("ppo", overrides={"frame_stack": MAX_FRAME_STACK})["frame_stack"]
    with pytest.raises(ValueError, match=f"frame_stack={MAX_FRAME_STACK + 1}: must lie in"):
        load_hyperparams("ppo", overrides={"frame_stack": MAX_FRAME_STACK + 1})
