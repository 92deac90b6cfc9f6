"""What users notice first: the compile notice, full help texts, every shipped config in
--config's help, softcontact-eval's sample deviation and column precisions."""

import argparse
import io
import os
import subprocess
import sys

import numpy as np
import pytest

from leaderboard import evaluate
from leaderboard.suite import shipped_benchmarks
from softcontact_env import kernels
from softcontact_env.tools.helptext import help_text


def test_notice_prints_once_and_only_when_cold(monkeypatch):
    monkeypatch.setattr(kernels, "_noticed", False)
    monkeypatch.setattr(kernels, "cache_is_cold", lambda backend="reduced": False)
    out = io.StringIO()
    assert not kernels.notice_if_cold(stream=out) and out.getvalue() == ""
    monkeypatch.setattr(kernels, "cache_is_cold", lambda backend="reduced": True)
    assert kernels.notice_if_cold(stream=out)
    assert not kernels.notice_if_cold(stream=out)  # once a process
    assert out.getvalue() == kernels.COMPILE_NOTICE + "\n"
    assert "compiling kernels (first use, ~20 s)" in kernels.COMPILE_NOTICE


@pytest.mark.slow  # ~40 s: compiles every kernel into an empty numba cache
def test_cold_cache_notice_on_stderr_once_then_silence(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    cmd = [sys.executable, "-m", "softcontact_env.tools.warm"]
    cold = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert cold.returncode == 0, cold.stderr[-2000:]
    assert cold.stderr.count(kernels.COMPILE_NOTICE) == 1
    warm = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert warm.returncode == 0 and kernels.COMPILE_NOTICE not in warm.stderr


def test_help_text_keeps_every_sentence_and_drops_markup():
    doc = """``tool``: one line that goes on
    to a second line (see :class:`~agents.vec_env.BatchedVecEnv`, :mod:`baselines`).

    .. code-block:: console

        tool --x 1
    """
    text = help_text(doc)
    assert text.startswith(
        "`tool`: one line that goes on\nto a second line (see BatchedVecEnv, baselines)."
    )
    assert "code-block" not in text and "    tool --x 1" in text


@pytest.mark.parametrize(
    "module",
    [
        "leaderboard.cli",
        "leaderboard.evaluate",
        "agents.train",
        "baselines.dataset",
        "baselines.studies.repro",
    ],
)
def test_console_scripts_show_their_whole_description(module, capsys):
    import importlib

    mod = importlib.import_module(module)
    with pytest.raises(SystemExit):
        mod.main(["--help"])
    out = capsys.readouterr().out
    first_paragraph = help_text(mod.__doc__).split("\n\n")[0]
    assert first_paragraph in out  # the whole paragraph, line breaks kept
    assert first_paragraph.rstrip().endswith((".", ")", ":"))


def test_bench_config_help_lists_every_shipped_benchmark(capsys):
    from leaderboard.cli import main

    assert set(shipped_benchmarks()) >= {"default", "quick", "full", "stress"}
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert f"({', '.join(shipped_benchmarks())})" in out


def test_eval_std_is_the_sample_deviation_and_a_column_has_one_precision():
    rows = [
        {"seed": s, **{c: 0.0 for c in evaluate.EVAL_COLUMNS}, "unsafe": False, "unsafe_cause": ""}
        for s in range(3)
    ]
    col = evaluate.MEAN_COLUMNS[0]
    for r, v in zip(rows, (1.06, 1.064, 1.2), strict=True):
        r[col] = v
    mean, std = evaluate._stats(rows)
    assert std[col] == pytest.approx(np.std([1.06, 1.064, 1.2], ddof=1))
    assert np.isnan(evaluate._stats(rows[:1])[1][col])  # one seed: no deviation
    lines = evaluate.table(rows).splitlines()
    j = lines[0].split().index(col)
    cells = [line.split()[j] for line in lines[1:]]
    assert cells[:3] == ["1.060", "1.064", "1.200"]
    assert {len(c.split(".")[1]) for c in cells} == {3}


def test_parser_for_keeps_line_breaks():
    from softcontact_env.tools.helptext import parser_for

    parser = parser_for("x", "First line,\nsecond line.")
    assert parser.formatter_class is argparse.RawDescriptionHelpFormatter
    assert "First line,\nsecond line." in parser.format_help()


@pytest.mark.parametrize(
    ("extra", "added"),
    [
        ([], ["--env-kwargs", "backend:'pybullet'"]),  # rendering: the arm
        (["--no-render"], []),  # headless: the env the agent trained on
        (["--env-kwargs", "backend:'reduced'"], []),  # the user's choice
    ],
)
def test_zoo_shim_enjoy_renders_the_arm(extra, added, monkeypatch):
    pytest.importorskip("rl_zoo3")
    import runpy

    from softcontact_env.tools import zoo

    seen = {}
    monkeypatch.setattr(runpy, "run_module", lambda name, **kw: seen.update(argv=list(sys.argv)))
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    base = ["--algo", "ppo", "--env", "SoftContact/StaticCubes-v0", "-f", "logs"]
    assert zoo.main(["enjoy", *base, *extra]) == 0
    assert seen["argv"] == ["rl_zoo3.enjoy", *base, *extra, *added]


def test_config_path_finds_each_shipped_file_by_name(capsys):
    from softcontact_env.tools.zoo import config_path, main

    assert config_path("rl_zoo3_ppo").endswith("rl_zoo3_ppo.yml")
    assert config_path("training/rl_zoo3_ppo.yml") == config_path("rl_zoo3_ppo.yml")
    assert config_path("benchmark/quick").endswith("quick.yaml")
    with pytest.raises(ValueError, match="name='nope': no shipped config"):
        config_path("nope")
    assert main(["--config-path", "agents"]) == 0
    assert capsys.readouterr().out.strip().endswith("agents.yaml")
    assert main(["--config-path", "nope"]) == 2
