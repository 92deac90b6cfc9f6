"""Command-line tools: the paper reproduction smoke test, perf, render, user errors."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from baselines.studies import repro

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_repro_quick_writes_every_table(tmp_path):
    assert repro.main(["--quick", "--trials", "1", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    cubes = summary["stiffness_validation"]["cubes"]
    assert [c["name"] for c in cubes] == ["C1", "C2", "C3", "C4"]
    for c in cubes:
        # the cyclic-indentation least squares recovers the model's linear stiffness
        assert c["ground_truth_ls_n_per_m"] == pytest.approx(c["model_exact_n_per_m"], rel=0.01)
        assert abs(c["error_pct"]) < 10.0
    assert set(summary["force_static"]["policies"]) == {"fixed", "adaptive_rls"}
    assert set(summary["force_pulsating"]["policies"]) == {
        "fixed",
        "adaptive_rls",
        "adaptive_rls_ff",
    }
    for name in (
        "stiffness.png",
        "force_static.png",
        "force_pulsating.png",
        "bode.png",
        "summary.md",
    ):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "summary.md").read_text()
    assert f"{cubes[2]['model_exact_n_per_m']:.0f}" in md


def test_update_docs_replaces_only_the_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("head\n<!-- repro:begin -->\nold\n<!-- repro:end -->\ntail\n")
    repro.update_docs(readme, "new table")
    assert readme.read_text() == "head\n<!-- repro:begin -->\nnew table\n<!-- repro:end -->\ntail\n"
    bad = tmp_path / "other.md"
    bad.write_text("no markers")
    with pytest.raises(ValueError, match="repro:begin"):
        repro.update_docs(bad, "x")


# four processes of 2-4 s each (their imports): the slow tier
@pytest.mark.slow
@pytest.mark.parametrize(
    "args",
    [
        [sys.executable, "-m", "baselines.studies.repro", "--trials", "0"],
        [sys.executable, "-m", "softcontact_env.tools.perf", "core", "--seconds", "-1"],
        [sys.executable, "-m", "softcontact_env.tools.render", "--out", "movie.avi"],
        [sys.executable, "-m", "baselines.stability", "--delay", "-0.1"],
    ],
)
def test_user_errors_print_one_line_and_exit_non_zero(args, tmp_path):
    proc = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.mark.slow
def test_perf_prints_json_lines():
    proc = subprocess.run(
        [sys.executable, "-m", "softcontact_env.tools.perf", "core", "--seconds", "0.05"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    names = {r["name"] for r in rows}
    assert {"core_tick", "core_env_ticks_per_s"} <= names
    assert all(set(r) >= {"name", "value", "unit", "N"} for r in rows)


@pytest.mark.slow
def test_wheel_ships_the_configs(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    (wheel,) = tmp_path.glob("softcontact-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for scenario in ("static_cubes", "pulsating_membrane", "cardiac", "random_tissue"):
        assert f"softcontact_env/configs/scenarios/{scenario}.yaml" in names
    assert "softcontact_env/assets/iiwa_probe.urdf.template" in names
    assert "softcontact_env/configs/training/agents.yaml" in names
    for bench in ("default", "quick"):
        assert f"softcontact_env/configs/benchmark/{bench}.yaml" in names
    for split in (
        "heart_rate_+30",
        "heart_rate_-30",
        "arrhythmic",
        "loop_delay",
        "sensor_noise_x3",
    ):
        assert f"softcontact_env/configs/benchmark/robustness/{split}.yaml" in names
    for package in ("baselines", "agents", "leaderboard"):
        assert f"{package}/__init__.py" in names


def test_record_episode_writes_a_gif(tmp_path):
    import imageio.v2 as imageio

    from softcontact_env.tools.render import main as render_main

    out = tmp_path / "episode.gif"
    assert (
        render_main(
            ["--scenario", "static_cubes", "--out", str(out), "--every", "2", "--max-steps", "4"]
        )
        == 0
    )
    frames = imageio.mimread(out)
    assert len(frames) == 3 and frames[0].shape == (360, 480, 3)
