"""The README's ecosystem commands, verbatim, from a folder outside the checkout: the shell
lines (rl-zoo3 train / enjoy / record_video with the shipped config found through the
installed package) and the Python block (TorchRL's GymEnv and GymWrapper)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SECTION = "### Other RL libraries"


def _blocks(lang: str) -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = re.split(r"\n#{2,3} ", text.split(SECTION, 1)[1], maxsplit=1)[0]
    return re.findall(rf"```{lang}\n(.*?)```", section, flags=re.S)


def _commands() -> list[str]:
    (block,) = _blocks("bash")
    lines = block.replace("\\\n", " ").splitlines()
    return [line for line in lines if line.strip() and not line.lstrip().startswith("#")]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    # `python` is this interpreter (the venv the package is installed in)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def test_the_section_has_the_zoo_commands():
    commands = _commands()
    assert [c.split()[2] for c in commands] == [
        "rl_zoo3.train",
        "softcontact_env.tools.zoo",
        "softcontact_env.tools.zoo",
    ]
    assert all("configs/" not in c for c in commands)  # nothing relative to a checkout


@pytest.mark.slow  # ~60 s: rl-zoo3 trains one PPO rollout, plays and records the agent
def test_readme_ecosystem_commands_run_verbatim_outside_the_checkout(tmp_path):
    pytest.importorskip("rl_zoo3")
    pytest.importorskip("moviepy")
    for command in _commands():
        out = subprocess.run(
            ["bash", "-c", command],
            cwd=tmp_path,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=400,
        )
        assert out.returncode == 0, command + "\n" + out.stdout[-2000:] + out.stderr[-2000:]
    run = tmp_path / "logs" / "ppo" / "SoftContact-StaticCubes-v0_1"
    assert (run / "SoftContact-StaticCubes-v0.zip").is_file()
    assert list(run.glob("videos/*.mp4")) or list(tmp_path.glob("logs/**/*.mp4"))


@pytest.mark.slow  # ~10 s: imports torchrl, builds a TorchRL env of each kind
def test_readme_python_block_runs_outside_the_checkout(tmp_path):
    pytest.importorskip("torchrl")
    (block,) = _blocks("python")
    out = subprocess.run(
        [sys.executable, "-c", block + "\nprint(tenv.batch_size, env.batch_size)\n"],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "torch.Size([64])" in out.stdout
