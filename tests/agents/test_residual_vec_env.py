"""agents.residual.ResidualVecEnv (the references' RLS estimators stepped as one RowBatch)
against the former DummyVecEnv of ResidualEnv: the same rollouts over episodes that end and
auto-reset, and the same trained residual agent, bit for bit."""

import json

import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv

import agents.train
from agents.residual import ResidualEnv, ResidualVecEnv
from agents.train import TrainArgs, train
from softcontact_env.config import scenario_dir
from softcontact_env.envs import SoftContactEnv


def _equal_info(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=True) for k in a
    )


@pytest.mark.parametrize("kind", ["dummy", "batched"])
@pytest.mark.parametrize(
    "base,action_mode", [("predictive_ff", "gains_ff"), ("adaptive_rls", "gains")]
)
def test_residual_vec_env_rolls_out_like_a_dummy_vec_env_of_residual_envs(base, action_mode, kind):
    """Over a DummyVecEnv of plain envs or the rows of the batched backend (each reference on
    its RowEnv; its infos carry only the done entries), the same rollouts."""
    from agents.vec_env import BatchedVecEnv
    from baselines.estimators import RowBatch

    n, scale, steps = 3, 0.3, 260
    # random_tissue: a new tissue (and the reference's k_safe) at every reset; episodes of 80,
    # 100 and 120 steps (dt 0.02 s), longer than the references' warm-up (the estimate is used
    # after ~40 steps): they end at different steps and auto-reset
    durations = [1.6 + 0.4 * i for i in range(n)]
    if kind == "batched":  # one backend: one episode length for every row
        durations = [1.6] * n

    def plain(i):
        return lambda: SoftContactEnv(
            "random_tissue", backend="reduced", action_mode=action_mode, duration_s=durations[i]
        )

    def wrapped(i):
        return lambda: ResidualEnv(plain(i)(), base, scale)

    old = DummyVecEnv([wrapped(i) for i in range(n)])
    if kind == "dummy":
        new = ResidualVecEnv(DummyVecEnv([plain(i) for i in range(n)]), base, scale)
    else:
        rows = BatchedVecEnv(
            "random_tissue",
            num_envs=n,
            action_mode=action_mode,
            overrides={"task.duration_s": durations[0]},
        )
        new = ResidualVecEnv(rows, base, scale)

    def same_infos(a: dict, b: dict) -> bool:
        # the batched backend's infos carry only the entries of an episode's end
        return _equal_info(a, b) if kind == "dummy" else _equal_info({k: a[k] for k in b}, b)

    # the references' estimators share one batch, each a row of it
    assert len(new._batches) == 1 and isinstance(new._batches[0], RowBatch)
    old.seed(7)
    new.seed(7)
    o_old, o_new = old.reset(), new.reset()
    assert np.array_equal(o_old, o_new)
    assert all(same_infos(a, b) for a, b in zip(old.reset_infos, new.reset_infos, strict=True))
    rng = np.random.default_rng(0)
    dim = old.action_space.shape[0]
    k_hats, resets = [], 0
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, size=(n, dim)).astype(np.float32)
        o_old, r_old, d_old, i_old = old.step(actions)
        o_new, r_new, d_new, i_new = new.step(actions)
        assert np.array_equal(o_old, o_new)
        assert np.array_equal(r_old, r_new)
        assert np.array_equal(d_old, d_new)
        assert all(same_infos(a, b) for a, b in zip(i_old, i_new, strict=True))
        for i in np.flatnonzero(d_new):
            assert same_infos(old.reset_infos[i], new.reset_infos[i])
        resets += int(d_new.sum())
        k_hats.append([float(b.estimator.stiffness) for b in new.bases])
    # every sub-env ended at least twice, and the estimators did estimate (not a constant)
    assert resets >= 2 * n
    assert np.ptp(np.array(k_hats), axis=0).min() > 0


def test_residual_vec_env_refuses_bad_input():
    mk = lambda: SoftContactEnv("cardiac", backend="reduced")  # noqa: E731
    with pytest.raises(ValueError, match="residual_scale"):
        ResidualVecEnv(DummyVecEnv([mk]), "adaptive_rls", 0.0)
    with pytest.raises(ValueError, match="BatchedVecEnv or a DummyVecEnv"):
        ResidualVecEnv(ResidualVecEnv(DummyVecEnv([mk]), "adaptive_rls"), "adaptive_rls")


def _short_scenario(tmp_path, duration_s: float) -> str:
    """random_tissue with episodes of ``duration_s`` seconds, as a scenario file."""
    data = yaml.safe_load((scenario_dir() / "random_tissue.yaml").read_text())
    data["task"]["duration_s"] = duration_s
    path = tmp_path / "short_random_tissue.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_residual_training_on_the_vec_env_gives_the_former_model_bit_for_bit(tmp_path, monkeypatch):
    import torch
    from stable_baselines3 import SAC

    sets = {
        # 1.2 s episodes (60 steps, beyond the reference's warm-up): the 160 steps per sub-env
        # run through auto-resets
        "scenario": _short_scenario(tmp_path, 1.2),
        "total_timesteps": 320,
        "n_envs": 2,
        "n_eval_episodes": 2,
        "eval_freq": 80,
        "learning_starts": 50,
        "batch_size": 32,
        "buffer_size": 1000,
        "gradient_steps": 1,
    }
    runs = {}
    for per_env in (True, False):
        monkeypatch.setattr(agents.train, "_RESIDUAL_PER_ENV", per_env)
        out = tmp_path / f"per_env_{per_env}"
        train(TrainArgs("residual_sac_predictive_ff", 0, out, None, dict(sets)))
        runs[per_env] = out
    old, new = runs[True], runs[False]
    p_old = SAC.load(old / "model.zip", device="cpu").policy.state_dict()
    p_new = SAC.load(new / "model.zip", device="cpu").policy.state_dict()
    assert p_old.keys() == p_new.keys()
    assert all(torch.equal(p_old[k], p_new[k]) for k in p_old)
    # the actor learned (its zeroed output layer moved): the comparison is not of two inits
    assert torch.count_nonzero(p_new["actor.mu.weight"]) > 0
    for name in ("evaluations.npz", "vecnormalize.npz"):
        a, b = np.load(old / name), np.load(new / name)
        assert a.files == b.files
        assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a.files)
    ev = np.load(new / "evaluations.npz")
    assert len(ev["timesteps"]) >= 2
    j_old = json.loads((old / "train.json").read_text())
    j_new = json.loads((new / "train.json").read_text())
    assert j_old["final_eval_return"] == j_new["final_eval_return"]
    assert j_old["timesteps"] == j_new["timesteps"] == 320


def test_residual_timing_refuses_an_agent_without_a_reference(capsys):
    from agents.residual_timing import main

    assert main(["--algo", "sac"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["agents.residual_timing: --algo='sac': not a residual agent"]
