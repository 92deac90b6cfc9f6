"""agents.residual.ResidualVecEnv (the references' RLS estimators stepped as one RowBatch)
against the former DummyVecEnv of ResidualEnv: the same rollouts over episodes that end and
auto-reset, and the same trained residual agent, bit for bit."""

import json

import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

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
    with pytest.raises(ValueError, match="venv=ResidualVecEnv: a ResidualVecEnv goes under"):
        ResidualVecEnv(ResidualVecEnv(DummyVecEnv([mk]), "adaptive_rls"), "adaptive_rls")
    # a normalising wrapper would feed the reference normalised samples
    with pytest.raises(ValueError, match="venv=VecNormalize"):
        ResidualVecEnv(VecNormalize(DummyVecEnv([mk])), "adaptive_rls")
    with pytest.raises(
        ValueError, match="venv=_NotAVecEnv: must be a BatchedVecEnv or a DummyVecEnv"
    ):
        ResidualVecEnv(_NotAVecEnv(), "adaptive_rls")


class _NotAVecEnv:
    """Neither a wrapper nor one of the plain vector envs."""


def test_residual_vec_env_refuses_a_second_residual():
    from agents.features import VecMotionFeatures

    mk = lambda: SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff")  # noqa: E731
    twice = VecMotionFeatures(DummyVecEnv([mk]), "predictive_ff", residual_scale=0.5)
    with pytest.raises(ValueError, match=r"residual_scale=0\.5: this VecMotionFeatures already"):
        ResidualVecEnv(twice, "adaptive_rls")


def _short_scenario(tmp_path, duration_s: float) -> str:
    """random_tissue with episodes of ``duration_s`` seconds, as a scenario file."""
    data = yaml.safe_load((scenario_dir() / "random_tissue.yaml").read_text())
    data["task"]["duration_s"] = duration_s
    path = tmp_path / "short_random_tissue.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.slow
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
    assert main(["--algo", "residual_ppo_adaptive_rls"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "agents.residual_timing: --algo='residual_ppo_adaptive_rls': observes a motion filter "
        "(observe_motion='predictive_ff'), which only the batched path runs"
    ]


def test_a_predictive_reference_under_a_residual_follows_the_sum_that_ran():
    """The base's reference tracker rebuilds the admittance reference the env really ran
    (the sum), not its own proposals: with a constant feed-forward residual the two would part
    by the residual's integral (over 10 mm here)."""
    from agents.residual import ResidualEnv

    env = ResidualEnv(
        SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff"), "predictive_ff", 0.3
    )
    env.reset(seed=3)
    ctrl = env.unwrapped.sim.controller
    r0 = float(ctrl.reference_m[0])
    residual = np.array([0.0, 0.0, 0.0, 0.5], dtype=np.float32)
    # the residual's own share of the reference: s * 0.5 * v_ff_max * h per step
    mapper = env.unwrapped.mapper
    step_dt = env.unwrapped.scenario.task.step_dt_s
    refs, errors, steps = [], [], 200
    for k in range(steps):
        env.step(residual)
        # the base acted at the start of this step on the last step's result: its tracker
        # holds the reference after the last step
        if k >= 1:
            errors.append(abs(env.base.tracker.reference_m - refs[-1]))
        refs.append(float(ctrl.reference_m[0]) - r0)
    share = 0.3 * 0.5 * mapper.ff_limit * step_dt * steps
    assert share > 0.01
    # float32 observations and the rate limit's clipping: within 0.1 mm all along
    assert max(errors) < 1e-4, max(errors)


def _reset_singles(envs, shadows, policies, seed: int):
    """Reset each single env (seed + i, as the vector env's rows), its MotionFeatures shadow
    and its policy; returns the observations, the shadows' features and the infos."""
    singles, feats, infos = [], [], []
    for i, (e, m, p) in enumerate(zip(envs, shadows, policies, strict=True)):
        o, info = e.reset(seed=seed + i)
        m.reset(info)
        p.reset(info)
        singles.append(o)
        infos.append(info)
        feats.append(m(o, info, None))
    return singles, feats, infos


@pytest.mark.parametrize("zero", [True, False])
def test_a_residual_on_its_motion_reference_rolls_out_like_single_envs(zero):
    """VecMotionFeatures with residual_scale: rows of the batched backend run
    clip(a_ref + s a, -1, 1) with a_ref the row's own predictive_ff proposal, which follows
    that sum; equal to single envs, each with one MotionFeatures shadow, bit for bit across
    an auto-reset. With zero actions that is predictive_ff alone, bit for bit."""
    from agents.features import VecMotionFeatures
    from agents.residual import residual_sum
    from agents.vec_env import BatchedVecEnv
    from baselines.policies import make_policy
    from baselines.scheduling import MotionFeatures

    n, seed, scale = 2, 11, 0.3

    def make():
        return SoftContactEnv("random_tissue", backend="reduced", action_mode="gains_ff")

    plain = BatchedVecEnv("random_tissue", num_envs=n, action_mode="gains_ff")
    venv = VecMotionFeatures(plain, "predictive_ff", residual_scale=scale)
    venv.seed(seed)
    envs = [make() for _ in range(n)]
    shadows = [MotionFeatures(e) for e in envs]
    alone = [make_policy("predictive_ff", e) for e in envs]  # the base on its own
    obs = venv.reset()
    singles, feats, infos = _reset_singles(envs, shadows, alone, seed)
    rng = np.random.default_rng(2)
    steps = envs[0].unwrapped.scenario.task.max_episode_steps
    ended = 0
    for _ in range(steps + 5):
        a = np.zeros((n, 4), np.float32) if zero else rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        for i in range(n):
            expected = np.concatenate([singles[i], feats[i]]).astype(np.float32)
            assert obs[i].tobytes() == expected.tobytes()
        obs, _, dones, vinfos = venv.step(a)
        for i in range(n):
            total = residual_sum(shadows[i].proposed, a[i], scale)
            if zero:  # the reference alone proposes the same action
                own = alone[i].act(singles[i], infos[i])
                assert np.asarray(own, np.float64).tobytes() == total.tobytes()
            o, _, te, tr, info = envs[i].step(total.astype(np.float32))
            f = shadows[i](o, info, total)
            if te or tr:
                ended += 1
                term = vinfos[i]["terminal_observation"]
                assert term.tobytes() == np.concatenate([o, f]).astype(np.float32).tobytes()
                o, info = envs[i].reset()
                shadows[i].reset(info)
                alone[i].reset(info)
                f = shadows[i](o, info, None)
            singles[i], feats[i], infos[i] = o, f, info
            assert bool(dones[i]) == (te or tr)
    assert ended == n


@pytest.mark.parametrize("zero", [True, False])
def test_a_residual_on_the_papers_method_observing_a_motion_filter_rolls_out_like_single_envs(
    zero,
):
    """ResidualVecEnv(adaptive_rls) over VecMotionFeatures(predictive_ff): each row runs
    clip(a_rls + s a, -1, 1), and its predictive_ff filter follows that sum; equal to single
    envs with one adaptive_rls and one MotionFeatures shadow each, bit for bit across an
    auto-reset. With zero actions every row is adaptive_rls alone."""
    from agents.features import VecMotionFeatures
    from agents.residual import residual_sum
    from agents.vec_env import BatchedVecEnv
    from baselines.policies import make_policy
    from baselines.scheduling import MotionFeatures

    n, seed, scale = 2, 5, 0.7

    def make():
        return SoftContactEnv("random_tissue", backend="reduced", action_mode="gains_ff")

    plain = BatchedVecEnv("random_tissue", num_envs=n, action_mode="gains_ff")
    venv = ResidualVecEnv(VecMotionFeatures(plain, "predictive_ff"), "adaptive_rls", scale)
    venv.seed(seed)
    envs = [make() for _ in range(n)]
    shadows = [MotionFeatures(e) for e in envs]
    bases = [make_policy("adaptive_rls", e) for e in envs]
    obs = venv.reset()
    singles, feats, infos = _reset_singles(envs, shadows, bases, seed)
    rng = np.random.default_rng(4)
    steps = envs[0].unwrapped.scenario.task.max_episode_steps
    ended, moved = 0, 0.0
    for _ in range(steps + 5):
        a = np.zeros((n, 4), np.float32) if zero else rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        for i in range(n):
            expected = np.concatenate([singles[i], feats[i]]).astype(np.float32)
            assert obs[i].tobytes() == expected.tobytes()
        obs, rewards, dones, vinfos = venv.step(a)
        for i in range(n):
            ref = np.asarray(bases[i].act(singles[i], infos[i]), np.float64)
            total = residual_sum(ref, a[i], scale)
            if zero:  # the paper's method alone: no feed-forward
                assert total.tobytes() == ref.tobytes() and ref[3] == 0.0
            o, r, te, tr, info = envs[i].step(total.astype(np.float32))
            assert np.float32(r) == np.float32(rewards[i])
            if not (te or tr):  # what the wrapper sent (None again after an auto-reset)
                assert np.asarray(venv._sent[i]).tobytes() == total.tobytes()
                moved = max(moved, abs(float(venv._sent[i][3])))
            f = shadows[i](o, info, total.astype(np.float32).astype(np.float64))
            if te or tr:
                ended += 1
                term = vinfos[i]["terminal_observation"]
                assert term.tobytes() == np.concatenate([o, f]).astype(np.float32).tobytes()
                o, info = envs[i].reset()
                shadows[i].reset(info)
                bases[i].reset(info)
                f = shadows[i](o, info, None)
            singles[i], feats[i], infos[i] = o, f, info
            assert bool(dones[i]) == (te or tr)
    assert ended == n
    # what the wrapper sent reached the feed-forward coordinate (random actions only)
    assert (moved == 0.0) == zero
