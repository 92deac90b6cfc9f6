"""Recorded command lines (issue 29, item 7): shell-quoted, on one line, and safe in Markdown."""

import subprocess

import pytest

from leaderboard.cli import _result_command
from leaderboard.training import _train_command
from softcontact_env.tools.io import code_span, shell_join

HOSTILE = ["plain", "", "two words", "x`touch pwned`", "a;rm -rf b", "n=1\n## heading", "t\tab"]


def _bash_argv(line: str) -> list[str]:
    # what bash reads back from the recorded line (printf only prints its arguments)
    out = subprocess.run(
        ["bash", "-c", f"printf '%s\\0' {line}"], capture_output=True, check=True
    ).stdout
    return [a.decode() for a in out.split(b"\0")[:-1]]


def test_a_recorded_command_reads_back_as_typed_and_on_one_line():
    line = shell_join(HOSTILE)
    assert "\n" not in line
    assert _bash_argv(line) == HOSTILE  # empty arguments included


def test_the_benchmarks_command_quotes_its_arguments_and_stays_plain_when_plain():
    assert _result_command(["--config", "default", "--jobs", "2"]) == (
        "softcontact-bench --config default"
    )
    line = _result_command(["--config", "x;y.yaml", "--set", "name=a\n## b"])
    assert "\n" not in line
    assert _bash_argv(line) == [
        "softcontact-bench",
        "--config",
        "x;y.yaml",
        "--set",
        "name=a\n## b",
    ]


def test_the_training_command_reads_back(tmp_path):
    class Args:
        algo, seed, out, budget = "ppo", 0, tmp_path / "ppo seed0", "default"
        overrides = {"policy_kwargs": {"net_arch": [64, 64]}}

    argv = _bash_argv(_train_command(Args))
    assert argv[-2:] == ["--set", "policy_kwargs={'net_arch': [64, 64]}"]
    assert argv[argv.index("--out") + 1] == str(tmp_path / "ppo seed0")


@pytest.mark.parametrize("text", ["plain", "a`b", "``x``", "`lead", "n=1\n## heading"])
def test_a_code_span_holds_any_text_on_one_line(text):
    span = code_span(text)
    assert "\n" not in span
    fence = len(span) - len(span.lstrip("`"))
    inner = span[fence:-fence]
    assert "`" * fence not in inner  # no run inside can close the span early
    assert inner.strip(" ") == " ".join(text.splitlines())
