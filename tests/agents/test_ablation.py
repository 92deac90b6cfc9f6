"""python -m agents.ablation: a tiny table end to end (two variants x two seeds), the README
section it writes, reuse of finished runs, and its errors."""

import pytest
import yaml

from agents.ablation import BEGIN, END, load_ablations, main

TINY = {
    "total_timesteps": 256,
    "n_envs": 4,
    "n_steps": 16,
    "batch_size": 64,
    "n_epochs": 1,
    "n_eval_episodes": 2,
    "eval_freq": 16,
}


def _config(tmp_path, variants):
    path = tmp_path / "ablations.yaml"
    path.write_text(yaml.safe_dump({"agent": "ppo", "seeds": [0, 1], "variants": variants}))
    return path


@pytest.mark.slow  # four tiny trainings, twice read back
def test_a_tiny_ablation_table_end_to_end(tmp_path, capsys):
    cfg = _config(
        tmp_path,
        [
            {"name": "tiny", "set": TINY},
            {"name": "tiny, K_hat observed", "set": {**TINY, "observe_estimator": "rls"}},
        ],
    )
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{BEGIN}\nold\n{END}\n\nrest\n")
    argv = ["--config", str(cfg), "--out", str(tmp_path / "runs"), "--update-readme"]
    assert main([*argv, "--readme", str(readme)]) == 0
    printed = capsys.readouterr().out
    rows = [line for line in printed.splitlines() if line.startswith("| tiny")]
    assert len(rows) == 2
    assert "observe_estimator=rls" in rows[1] and "observe_estimator" not in rows[0]
    # every row has the seeds' mean and interval of real curves: 4 evaluations of 64 steps
    assert "| 256 |" in rows[0]
    text = readme.read_text()
    assert text.startswith("# x\n\n" + BEGIN) and text.endswith(END + "\n\nrest\n")
    assert "old" not in text and rows[0] in text
    runs = sorted((tmp_path / "runs").glob("*/ppo-seed*/train.json"))
    assert len(runs) == 4
    # a second call reuses the finished runs (nothing retrains: the same files)
    stamps = [p.stat().st_mtime_ns for p in runs]
    assert main([*argv, "--readme", str(readme)]) == 0
    assert [p.stat().st_mtime_ns for p in runs] == stamps


def test_bad_ablation_files_are_value_errors_naming_the_field(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"variants\[0\] \(x\).*learning_rate"):
        load_ablations(_config(tmp_path, [{"name": "x", "set": {"learning_rate": -1.0}}]))
    with pytest.raises(ValueError, match="ablations.variants: none"):
        load_ablations(_config(tmp_path, []))
    assert main(["--config", str(tmp_path / "missing.yaml")]) == 2
    assert capsys.readouterr().err.startswith("agents.ablation: ")


def test_the_shipped_ablation_file_loads():
    cfg = load_ablations()
    assert cfg.agent == "ppo" and len(cfg.seeds) >= 5
    assert any(v.overrides == {} for v in cfg.variants)  # the shipped settings are a row
