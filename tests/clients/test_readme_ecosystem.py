"""The README's ecosystem commands, verbatim, from a folder outside the checkout, on a fresh
non-editable install: the shell lines (rl-zoo3 train / enjoy / record_video with the shipped
config found through the installed package) and the Python block (TorchRL's GymEnv and
GymWrapper).

The fresh install is a wheel built from this tree (``pip wheel --no-deps``, through the
out-of-tree build backend: the tree stays clean) installed with ``--no-deps`` into a new venv
whose dependencies come from this interpreter's site-packages (a ``.pth`` line: the
editable install's path hooks there are not run, so nothing of the checkout is imported).
"""

import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SECTION = "### Other RL libraries"


def _leftovers() -> set[str]:
    """Build products in the source tree (``build/``, ``*.egg-info``), by name."""
    return {p.name for p in ROOT.iterdir() if p.name == "build" or p.name.endswith(".egg-info")}


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """(bin folder, environment) of a fresh non-editable install of this tree."""
    tmp = tmp_path_factory.mktemp("fresh")
    before = _leftovers()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DISPLAY")}
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
    wheel = subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp / "w"), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert wheel.returncode == 0, wheel.stderr[-2000:]
    assert _leftovers() == before  # the build left no build/ nor *.egg-info here
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", str(tmp / "venv")], check=True, timeout=120)
    venv_bin = tmp / "venv" / ("Scripts" if os.name == "nt" else "bin")
    purelib = subprocess.run(
        [
            str(venv_bin / "python"),
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'])",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(purelib, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    (whl,) = (tmp / "w").glob("softcontact-*.whl")
    install = subprocess.run(
        [str(venv_bin / "python"), "-m", "pip", "install", "-q", "--no-deps", str(whl)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert install.returncode == 0, install.stderr[-2000:]
    env["PATH"] = os.pathsep.join([str(venv_bin), env.get("PATH", "")])
    return venv_bin, env


def _blocks(lang: str) -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = re.split(r"\n#{2,3} ", text.split(SECTION, 1)[1], maxsplit=1)[0]
    return re.findall(rf"```{lang}\n(.*?)```", section, flags=re.S)


def _commands() -> list[str]:
    (block,) = _blocks("bash")
    lines = block.replace("\\\n", " ").splitlines()
    return [line for line in lines if line.strip() and not line.lstrip().startswith("#")]


def test_the_section_has_the_zoo_commands():
    commands = _commands()
    assert [c.split()[2] for c in commands] == [
        "rl_zoo3.train",
        "softcontact_env.tools.zoo",
        "softcontact_env.tools.zoo",
    ]
    assert all("configs/" not in c for c in commands)  # nothing relative to a checkout


@pytest.mark.slow  # ~20 s: builds a wheel, installs it into a new venv
def test_the_fresh_install_is_the_wheel_not_the_checkout(fresh, tmp_path):
    venv_bin, env = fresh
    code = "import softcontact_env, importlib.resources as r; print(softcontact_env.__file__)"
    code += "; print(r.files('softcontact_env.configs'))"
    out = subprocess.run(
        [str(venv_bin / "python"), "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert str(ROOT) not in out.stdout and str(venv_bin.parent) in out.stdout
    path = subprocess.run(
        [str(venv_bin / "softcontact-config-path"), "rl_zoo3_ppo"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert path.returncode == 0 and path.stdout.strip().startswith(str(venv_bin.parent))


@pytest.mark.slow  # ~90 s: rl-zoo3 trains one PPO rollout, plays and records the agent
def test_readme_ecosystem_commands_run_verbatim_outside_the_checkout(fresh, tmp_path):
    pytest.importorskip("rl_zoo3")
    pytest.importorskip("moviepy")
    venv_bin, env = fresh
    for command in _commands():
        out = subprocess.run(
            ["bash", "-c", command],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=400,
        )
        assert out.returncode == 0, command + "\n" + out.stdout[-2000:] + out.stderr[-2000:]
    run = tmp_path / "logs" / "ppo" / "SoftContact-StaticCubes-v0_1"
    assert (run / "SoftContact-StaticCubes-v0.zip").is_file()
    assert list(run.glob("videos/*.mp4")) or list(tmp_path.glob("logs/**/*.mp4"))


@pytest.mark.slow  # ~10 s: imports torchrl, builds a TorchRL env of each kind
def test_readme_python_block_runs_outside_the_checkout(fresh, tmp_path):
    pytest.importorskip("torchrl")
    venv_bin, env = fresh
    (block,) = _blocks("python")
    out = subprocess.run(
        [str(venv_bin / "python"), "-c", block + "\nprint(tenv.batch_size, env.batch_size)\n"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "torch.Size([64])" in out.stdout


#: the client tests run again on the fresh install (each a short real run of the client's code)
CLIENT_TESTS = ("test_torchrl_skrl.py", "test_cleanrl_style.py", "test_sb3_run_folder.py")


@pytest.mark.slow  # ~3 min: TorchRL, skrl, a CleanRL-style loop and plain SB3, fast and slow
def test_the_client_tests_pass_on_the_fresh_install(fresh, tmp_path):
    """tests/clients' TorchRL, skrl, CleanRL-style and plain-SB3 tests, every tier, run by the
    fresh venv's pytest from outside the checkout: ``--import-mode=importlib`` inserts no
    checkout folder into ``sys.path``, so the package they import is the installed wheel (a
    plugin line asserts it before any test)."""
    pytest.importorskip("torchrl")
    pytest.importorskip("skrl")
    venv_bin, env = fresh
    check = tmp_path / "installed_check.py"
    check.write_text(
        "import softcontact_env, agents\n"
        f"assert {str(ROOT)!r} not in softcontact_env.__file__, softcontact_env.__file__\n"
        f"assert {str(ROOT)!r} not in agents.__file__, agents.__file__\n"
    )
    env = {**env, "PYTHONPATH": str(tmp_path)}  # only the check plugin's folder
    tests = [str(ROOT / "tests" / "clients" / name) for name in CLIENT_TESTS]
    out = subprocess.run(
        [str(venv_bin / "python"), "-m", "pytest", "-q", "-p", "no:cacheprovider"]
        + ["-p", "installed_check", "--import-mode=importlib", "-o", "addopts=", *tests],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert " passed" in out.stdout and "skipped" not in out.stdout, out.stdout[-2000:]
