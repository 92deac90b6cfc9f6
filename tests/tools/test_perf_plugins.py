"""perf's plugins: figures of the packages above softcontact_env (``agents.perf``'s training
throughput), found through an entry-point group since softcontact_env may not import them."""

import json
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

from softcontact_env.tools import perf

ROOT = Path(__file__).resolve().parents[2]


def _ep(name: str, value: str) -> EntryPoint:
    return EntryPoint(name=name, value=value, group=perf.PLUGIN_GROUP)


def test_pyproject_declares_the_train_figure_and_it_loads():
    # the editable install of the venv may predate the entry point: read the declaration
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    group = data["project"]["entry-points"][perf.PLUGIN_GROUP]
    assert group == {"train": "agents.perf:bench_train"}
    from agents.perf import bench_train

    found = perf.plugins([_ep(name, value) for name, value in group.items()])
    assert list(found) == ["train"]
    assert found["train"].load() is bench_train


def test_a_plugin_runs_by_name_and_in_all_with_perfs_arguments(monkeypatch):
    calls = []
    monkeypatch.setattr(perf, "BENCHES", {"core": lambda *a, **k: calls.append(("core", a, k))})

    def fake(seconds, **kwargs):
        calls.append(("fake", (seconds,), kwargs))
        return []

    assert perf.main(["fake", "--quick"], plugin_benches={"fake": fake}) == 0
    assert calls == [("fake", (0.25,), {"repeats": 2, "quick": True})]
    calls.clear()
    assert perf.main(["all", "--scenario", "cardiac"], plugin_benches={"fake": fake}) == 0
    assert calls == [
        ("core", (1.0,), {"scenario": "cardiac"}),
        ("fake", (1.0,), {"repeats": 5, "quick": False, "scenario": "cardiac"}),
    ]


def test_a_plugin_is_loaded_only_to_run(monkeypatch):
    monkeypatch.setattr(perf, "BENCHES", {"core": lambda *a, **k: None})
    broken = _ep("broken", "no_such_module_xyz:bench")
    assert perf.main(["core"], plugin_benches=perf.plugins([broken])) == 0
    with pytest.raises(ModuleNotFoundError):
        perf.main(["broken"], plugin_benches=perf.plugins([broken]))


@pytest.mark.parametrize("name", ["core", "all"])
def test_a_plugin_may_not_take_a_built_in_name(name):
    with pytest.raises(ValueError, match=f"name='{name}'"):
        perf.plugins([_ep(name, "agents.perf:bench_train")])


def test_unknown_figure_is_refused(capsys):
    with pytest.raises(SystemExit):
        perf.main(["train"], plugin_benches={})
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.slow
def test_the_train_figure_quick_on_tiny_settings(tmp_path, capsys):
    # the figure's rows and their arithmetic, on a copy of the shipped file with small
    # rollouts (the shipped quick figure takes a few seconds)
    import torch
    import yaml

    from agents.perf import bench_train

    hp = yaml.safe_load((ROOT / "configs/training/agents.yaml").read_text())
    hp["ppo"].update(n_steps=8, batch_size=32, n_epochs=1)
    hp["sac"].update(learning_starts=32, batch_size=16, gradient_steps=1)
    path = tmp_path / "hp.yaml"
    path.write_text(yaml.safe_dump(hp))
    threads = torch.get_num_threads()
    rows = bench_train(quick=True, hyperparams=str(path), n_envs=(4, 8))
    assert torch.get_num_threads() == threads  # restored
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert printed == rows
    names = [(r["name"], r["N"]) for r in rows]
    assert names == [
        ("train_ppo_env_steps_per_s", 4),
        ("train_bare_env_steps_per_s", 4),
        ("train_ppo_over_bare", 4),
        ("train_sac_env_steps_per_s", 16),
        ("train_bare_env_steps_per_s", 16),
        ("train_sac_over_bare", 16),
        ("train_motion_features_env_steps_per_s", 16),
        ("train_motion_features_per_env_env_steps_per_s", 16),
        ("train_motion_features_speedup", 16),
        ("train_dr_groups_env_steps_per_s", 256),
        ("train_dr_plain_env_steps_per_s", 256),
        ("train_dr_groups_over_plain", 256),
    ]
    rows_f, single_f, speedup = rows[6:9]
    assert speedup["value"] == pytest.approx(rows_f["value"] / single_f["value"], rel=1e-4)
    groups, plain, cost = rows[9:12]
    assert cost["value"] == pytest.approx(groups["value"] / plain["value"], rel=1e-4)
    for k in (0, 3):
        train, bare, ratio = rows[k : k + 3]
        assert train["unit"] == bare["unit"] == "env-steps/s" and ratio["unit"] == "x"
        assert train["steps"] == bare["steps"] and not train["episode_end"]
        assert 0.0 < train["update_share"] < 1.0
        assert ratio["value"] == pytest.approx(train["value"] / bare["value"], rel=1e-4)
    assert rows[0]["steps"] == 4 * 8 and rows[3]["steps"] == 16 * 8
    assert rows[2]["target"] == ">= 0.25" and "target" not in rows[5]
    with pytest.raises(ValueError, match="n_envs"):
        bench_train(quick=True, hyperparams=str(path), n_envs=(0,))


@pytest.mark.slow
def test_perf_module_imports_no_agents():
    # the layers: perf finds the plugin by name; importing it must not bring agents in
    code = "import sys, softcontact_env.perf; print('agents' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "False", proc.stderr
