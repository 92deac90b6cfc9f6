"""The ecosystem's tools on the registered environments: gymnasium's and SB3's checkers with
their defaults, Minari, rl-zoo3, RecordVideo, time limits and vector-env info masks."""

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softcontact_env
from softcontact_env.envs import SoftContactEnv

IDS = softcontact_env.ENV_IDS
SHORT = {"duration_s": 0.5}


def _checked(env_id: str, backend: str) -> None:
    """Both checkers with their default arguments, no warning from either."""
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, backend=backend, **SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_pass_with_defaults_on_the_reduced_backend(env_id):
    _checked(env_id, "reduced")


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_pass_with_defaults_on_pybullet(env_id, monkeypatch):
    # without a display "human" is not advertised, so check_env never opens PyBullet's GUI
    monkeypatch.delenv("DISPLAY", raising=False)
    _checked(env_id, "pybullet")


def test_reduced_backend_advertises_and_accepts_no_render_mode():
    env = SoftContactEnv(backend="reduced")
    assert env.metadata["render_modes"] == []
    for mode in ("rgb_array", "human"):
        with pytest.raises(ValueError, match="render_mode"):
            SoftContactEnv(backend="reduced", render_mode=mode)


def test_pybullet_advertises_human_only_with_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    env = SoftContactEnv(backend="pybullet", **SHORT)
    assert env.metadata["render_modes"] == ["rgb_array"]
    env.close()
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("DISPLAY", ":99")
        env = SoftContactEnv(backend="pybullet", **SHORT)  # DIRECT: no window is opened
        assert env.metadata["render_modes"] == ["rgb_array", "human"]
        env.close()


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11 display rule")
def test_pybullet_human_without_display_raises_before_connecting():
    # in a child process: were PyBullet to try its GUI, it would end that process, not pytest
    code = (
        "from softcontact_env.envs import SoftContactEnv\n"
        "try:\n"
        "    SoftContactEnv(backend='pybullet', render_mode='human')\n"
        "except ValueError as exc:\n"
        "    print('ValueError:', exc)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "ValueError: render_mode='human'" in out.stdout
    assert "DISPLAY" in out.stdout


@pytest.mark.parametrize("env_id", IDS)
def test_reset_info_has_the_step_info_structure(env_id):
    env = gym.make(env_id, backend="reduced", **SHORT)
    _, reset_info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(env.action_space.sample())
    assert set(reset_info) == set(step_info)
    for key, value in step_info.items():
        assert type(reset_info[key]) is type(value), key
        assert np.shape(reset_info[key]) == np.shape(value), key
    assert reset_info["time"] == 0.0 and not reset_info["in_contact"]
    assert reset_info["force_desired"] == env.unwrapped.scenario.task.force_desired_n
    assert reset_info["tool_position"] > reset_info["surface_position"]


def test_tissue_and_motion_of_the_episode_are_env_properties():
    env = gym.make("SoftContact/RandomTissue-v0", backend="reduced", **SHORT)
    env.reset(seed=3)
    base = env.unwrapped
    assert base.tissue_config is base.sim.tissue_configs[0]
    assert base.motion_config is base.sim.motion_configs[0]
    first = base.tissue_config
    env.reset(seed=4)
    assert base.tissue_config != first


def test_reference_policy_reads_the_episode_tissue_from_the_env():
    from baselines.policies import make_policy

    env = gym.make("SoftContact/RandomTissue-v0", backend="reduced", **SHORT)
    pol = make_policy("fixed", env)
    safe = []
    for seed in (0, 1):
        _, info = env.reset(seed=seed)
        pol.reset(info)
        assert pol._tissue is env.unwrapped.tissue_config
        safe.append(pol.k_safe)
    # each procedural tissue has its own stiffest patch
    assert safe[0] != safe[1]


@pytest.mark.parametrize(
    ("make_kwargs", "steps"),
    [({"duration_s": 12.0}, 600), ({"duration_s": 0.4}, 20), ({}, 450)],
)
def test_make_duration_sets_the_time_limit(make_kwargs, steps):
    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced", **make_kwargs)
    env.reset(seed=0)
    # a stable action: soft gains on the stiffest probe stiffness never end the episode early
    action = env.unwrapped.mapper.from_params(5000.0, 0.5, 0.5)
    n, done = 0, False
    while not done:
        _, _, term, trunc, _ = env.step(action)
        n += 1
        done = term or trunc
    assert not term and trunc and n == steps


def test_scenario_yaml_duration_sets_the_time_limit(tmp_path):
    import yaml

    from softcontact_env.config import scenario_dir

    data = yaml.safe_load((scenario_dir() / "static_cubes.yaml").read_text())
    data.setdefault("task", {})["duration_s"] = 10.0  # longer than the shipped 9 s
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced", scenario=str(path))
    env.reset(seed=0)
    action = env.unwrapped.mapper.from_params(5000.0, 0.5, 0.5)
    n, trunc = 0, False
    while not trunc:
        *_, term, trunc, _ = env.step(action)
        assert not term
        n += 1
    assert n == 500


def _info_structure(info: dict) -> dict:
    return {k: (np.asarray(v).dtype, np.shape(v)) for k, v in info.items()}


def test_native_vector_env_info_has_the_sync_vector_env_structure():
    kwargs = {"backend": "reduced", "duration_s": 0.1}  # 5 steps: an autoreset happens
    native = gym.make_vec("SoftContact/PulsatingMembrane-v0", num_envs=2, **kwargs)
    sync = gym.make_vec(
        "SoftContact/PulsatingMembrane-v0", num_envs=2, vectorization_mode="sync", **kwargs
    )
    assert isinstance(native.unwrapped, softcontact_env.envs.SoftContactVectorEnv)
    _, n_info = native.reset(seed=0)
    _, s_info = sync.reset(seed=0)
    assert _info_structure(n_info) == _info_structure(s_info)
    assert all(n_info[f"_{k}"].all() for k in n_info if not k.startswith("_"))
    action = np.tile(native.unwrapped.mapper.from_params(2000.0), (2, 1))
    for step in range(6):
        _, _, n_term, n_trunc, n_info = native.step(action)
        _, _, s_term, s_trunc, s_info = sync.step(action)
        assert _info_structure(n_info) == _info_structure(s_info), step
        assert {k for k in n_info if k.startswith("_")} == {f"_{k}" for k in n_info if k[0] != "_"}
        # the step after the episode ended: both report the reset (time 0)
        np.testing.assert_array_equal(n_info["time"] == 0.0, s_info["time"] == 0.0)
    assert (n_info["time"] == 0.0).all()  # step 6 is the autoreset after 5 steps


@pytest.mark.slow
def test_minari_dataset_records_and_reloads(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    pytest.importorskip("jax")  # minari[create]
    from baselines.dataset import main as dataset_main

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    argv = ["--env", "SoftContact/StaticCubes-v0", "--policy", "adaptive_rls", "--episodes", "2"]
    argv += ["--author", "t", "--author-email", "t@example.invalid", "--code-permalink", "x"]
    assert dataset_main([*argv, "--duration-s", "0.3", "--seed", "5"]) == 0
    ds = minari.load_dataset("softcontact/StaticCubes/adaptive_rls-v0")
    assert ds.total_episodes == 2 and ds.total_steps == 30
    episode = next(ds.iterate_episodes())
    assert episode.observations.shape == (16, *ds.observation_space.shape)
    assert episode.truncations[-1] and not episode.terminations.any()
    # the ground truth travels with each step: reset info first, then one per step
    assert episode.infos["force_true"].shape == (16,) and episode.infos["time"][0] == 0.0
    env = ds.recover_environment()
    assert env.spec.id == "SoftContact/StaticCubes-v0"
    assert env.spec.kwargs["backend"] == "reduced" and env.spec.kwargs["duration_s"] == 0.3
    obs, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, episode.observations[0])
    # the recorded actions replay to the recorded observations (the env is deterministic)
    for k, action in enumerate(episode.actions[:5]):
        obs, *_ = env.step(action)
        np.testing.assert_allclose(obs, episode.observations[k + 1], rtol=1e-6)
    # a second recording under the same ID is refused, one line on stderr
    assert dataset_main([*argv, "--duration-s", "0.3"]) == 2


ZOO_ALGOS = ("ppo", "sac", "td3")


@pytest.mark.parametrize("algo", ZOO_ALGOS)
def test_rl_zoo3_files_carry_the_training_config_for_every_id(algo):
    import yaml

    from agents.train import RUN_KEYS, load_hyperparams
    from softcontact_env.tools.zoo import hyperparams_path

    zoo = yaml.safe_load(open(hyperparams_path(algo)))
    assert set(zoo) == set(IDS)
    ours = load_hyperparams(algo)
    for env_id in IDS:
        hp = zoo[env_id]
        assert hp["env_kwargs"] == {"backend": "reduced"}
        assert hp["n_timesteps"] == ours["total_timesteps"] and hp["n_envs"] == ours["n_envs"]
        norm = {k: v for k, v in ours["normalize"].items() if k != "gamma"}
        assert hp["normalize"] == norm  # the zoo passes the algorithm's gamma itself
        if "action_noise_std" in ours:  # the zoo's name for a Gaussian action noise
            assert hp["noise_type"] == "normal" and hp["noise_std"] == ours["action_noise_std"]
        zoo_only = {"env_kwargs", "n_timesteps", "n_envs", "normalize", "noise_type", "noise_std"}
        for key, value in hp.items():
            if key not in zoo_only:
                assert ours[key] == value, key
        assert set(ours) - set(RUN_KEYS) <= set(hp)  # every SB3 argument made it across


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """A 500-step rl_zoo3.train run of PPO with the shipped file (its first rollout: 4096)."""
    pytest.importorskip("rl_zoo3")
    from softcontact_env.tools.zoo import hyperparams_path

    folder = tmp_path_factory.mktemp("zoo")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo"]
    cmd += ["--env", "SoftContact/StaticCubes-v0", "--gym-packages", "softcontact_env"]
    cmd += ["-conf", hyperparams_path("ppo"), "-n", "500", "-f", str(folder), "--seed", "0"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=folder)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return folder


@pytest.mark.slow  # ~40 s: rl-zoo3 trains an agent (make test-all)
def test_rl_zoo3_train_runs_on_the_shipped_hyperparameters(zoo_run):
    run = zoo_run / "ppo" / "SoftContact-StaticCubes-v0_1"
    assert (run / "SoftContact-StaticCubes-v0.zip").is_file()
    saved = (run / "SoftContact-StaticCubes-v0" / "config.yml").read_text()
    assert "backend: reduced" in saved and "- 64" in saved  # n_steps / net_arch from the file


@pytest.mark.slow  # ~25 s: trains, then records a video (make test-all)
def test_zoo_shim_records_a_video_of_the_trained_agent(zoo_run):
    pytest.importorskip("moviepy")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    cmd = [sys.executable, "-m", "softcontact_env.tools.zoo", "record_video", "--algo", "ppo"]
    cmd += ["--env", "SoftContact/StaticCubes-v0", "-f", str(zoo_run), "-n", "10"]
    cmd += ["-o", str(zoo_run / "videos")]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, cwd=zoo_run)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    videos = list((zoo_run / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_zoo_shim_refuses_an_unknown_script(capsys):
    from softcontact_env.tools.zoo import main

    assert main(["plot"]) == 2
    assert "script='plot'" in capsys.readouterr().err


@pytest.mark.slow
def test_record_video_wrapper_writes_an_mp4(tmp_path, monkeypatch):
    pytest.importorskip("moviepy")
    monkeypatch.delenv("DISPLAY", raising=False)
    env = gym.make(
        "SoftContact/StaticCubes-v0", backend="pybullet", render_mode="rgb_array", duration_s=0.2
    )
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "v"), episode_trigger=lambda i: True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    videos = list((tmp_path / "v").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


@pytest.mark.slow  # ~7 s (make test-all)
def test_library_functions_leave_the_callers_process_settings_alone(tmp_path):
    import matplotlib
    import torch

    from agents.train import TrainArgs, train
    from baselines.stability import LoopModel, bode_figure, critically_damped_gains
    from baselines.studies.repro import _plot_forces

    backend, threads = matplotlib.get_backend(), torch.get_num_threads()
    matplotlib.use("svg")  # a caller's choice (say a notebook's), to be kept
    torch.set_num_threads(2)
    try:
        kp, ki = critically_damped_gains(LoopModel(), 0.1)
        bode_figure(kp, ki, path=tmp_path / "bode.png")
        trace = {"fixed": {"dt": 0.02, "force": np.linspace(0.0, 5.0, 50)}}
        _plot_forces(trace, tmp_path / "force.png", "static_cubes")
        sets = {"total_timesteps": 64, "n_envs": 2, "n_steps": 32, "batch_size": 32}
        sets |= {"n_eval_episodes": 1, "scenario": "static_cubes"}
        train(TrainArgs("ppo", 0, tmp_path / "run", None, sets))
        assert matplotlib.get_backend() == "svg"
        assert torch.get_num_threads() == 2
        assert (tmp_path / "bode.png").stat().st_size > 0
        assert (tmp_path / "force.png").stat().st_size > 0
    finally:
        matplotlib.use(backend)
        torch.set_num_threads(threads)


def _repo_text_files():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    skip = {".venv", ".git", "results", "build", "dist", "__pycache__", ".pytest_cache"}
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        if skip & set(rel.parts) or not path.is_file():
            continue
        if (
            path.suffix in {".py", ".md", ".yaml", ".yml", ".toml", ".txt"}
            or path.name == "Makefile"
        ):
            yield root, rel, path.read_text(errors="replace")


@pytest.mark.slow
def test_the_repository_is_self_contained():
    import re

    outside = ("DESIGN" + ".md", "paper" + ".tex", "shared" + "/reference")
    for root, rel, text in _repo_text_files():
        for name in outside:
            assert name not in text, f"{rel} points outside the repository ({name})"
        # every docs/ page the code and docs point to exists
        for page in re.findall(r"docs/[\w/.-]+\.md", text):
            assert (root / page).is_file(), f"{rel}: {page} is missing"


def test_the_wheel_builds_quietly_and_ships_the_data(tmp_path):
    import shutil
    import zipfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    src = tmp_path / "src"
    junk = (".venv", ".git", "results", "build", "dist", "*.egg-info", "__pycache__", ".*_cache")
    shutil.copytree(root, src, ignore=shutil.ignore_patterns(*junk, ".hypothesis"))
    code = "import sys; from setuptools import build_meta; build_meta.build_wheel(sys.argv[1])"
    out = subprocess.run(
        [sys.executable, "-W", "always", "-c", code, str(tmp_path / "dist")],
        cwd=src,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Warning" not in out.stderr, out.stderr[-3000:]  # e.g. package discovery
    names = zipfile.ZipFile(next((tmp_path / "dist").glob("*.whl"))).namelist()
    for data in (
        "softcontact_env/assets/iiwa_probe.urdf.template",
        "softcontact_env/configs/scenarios/static_cubes.yaml",
        "softcontact_env/configs/benchmark/default.yaml",
        "softcontact_env/configs/training/agents.yaml",
        "softcontact_env/configs/training/rl_zoo3_ppo.yml",
        "softcontact_env/configs/training/rl_zoo3_sac.yml",
    ):
        assert data in names, data
