"""Domain randomisation of training: per-reset overrides from the env's rng, in range."""

import numpy as np
import pytest

from agents.randomization import DomainRandomizedEnv, check_ranges
from agents.train import load_hyperparams

RANGES = load_hyperparams("sac_dr")["domain_randomization"]


def _draws(seed, n):
    env = DomainRandomizedEnv("random_tissue", "gains", RANGES)
    out = []
    for k in range(n):
        obs, _ = env.reset(seed=seed if k == 0 else None)
        out.append((dict(env.overrides), obs))
        env.step(np.zeros(3, dtype=np.float32))
    return env, out


def test_every_reset_draws_new_overrides_in_range_reproducibly_from_the_seed():
    env, first = _draws(5, 4)
    _, again = _draws(5, 4)
    nominal = env.nominal
    for (o, obs), (o2, obs2) in zip(first, again, strict=True):
        assert o == o2 and np.array_equal(obs, obs2)
    assert len({tuple(sorted(o.items())) for o, _ in first}) == 4
    for o, _ in first:
        ratio = o["robot.total_delay_s"] / nominal.robot.total_delay_s
        assert 0.8 <= ratio <= 1.2
        assert -0.1 <= o["sensor.bias_n"] - nominal.sensor.bias_n <= 0.1
    # the rebuilt env runs the drawn scenario
    assert env.env.scenario.robot.total_delay_s == first[-1][0]["robot.total_delay_s"]
    assert _draws(6, 1)[1][0][0] != first[0][0]


def test_bad_ranges_are_rejected_naming_the_entry():
    with pytest.raises(ValueError, match="robot.nope"):
        check_ranges({"robot.nope": {"factor": [0.9, 1.1]}}, "random_tissue")
    with pytest.raises(ValueError, match="sensor.bias_n"):
        check_ranges({"sensor.bias_n": {"factor": [1.1, 0.9]}}, "random_tissue")
    with pytest.raises(ValueError, match="residual"):
        load_hyperparams("residual_sac_adaptive_rls", None, {"domain_randomization": RANGES})


def test_training_env_of_a_randomised_agent_randomises_and_its_eval_env_does_not():
    from agents.train import RUN_KEYS, _vec_env

    run = {k: v for k, v in load_hyperparams("sac_dr").items() if k in RUN_KEYS}
    venv = _vec_env(run, 2, (), randomize=True)
    venv.seed(0)
    venv.reset()
    kinds = venv.get_attr("overrides")
    assert all(set(o) == set(RANGES) for o in kinds) and kinds[0] != kinds[1]
    assert type(_vec_env(run, 2, ()).unwrapped).__name__ == "BatchedVecEnv"


# ---- the batched form: a draw per group of rows of the batched backend

DR_FFS = load_hyperparams("ppo_ffs_dr")["domain_randomization"]


def _rollout(venv, steps, seed=11, rows=None, total=6):
    """reset(seed) and ``steps`` steps of uniform random actions (drawn for all of
    ``venv.num_envs`` or, with ``rows``, cut to those rows from actions for ``total`` rows)."""
    venv.seed(seed)
    out = [venv.reset()]
    assert venv.unwrapped._seeds == [None] * venv.num_envs  # consumed by the reset
    rng = np.random.default_rng(0)
    n = venv.num_envs if rows is None else total
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, venv.action_space.shape[0])).astype(np.float32)
        out.append(venv.step(a if rows is None else a[rows]))
    return out


def _same_steps(whole, alone, rows):
    assert np.array_equal(alone[0], whole[0][rows])
    for (o, r, d, infos), (o1, r1, d1, infos1) in zip(whole[1:], alone[1:], strict=True):
        assert np.array_equal(o[rows], o1) and np.array_equal(r[rows], r1)
        assert np.array_equal(d[rows], d1)
        for info, info1 in zip(infos[rows], infos1, strict=True):
            assert info.keys() == info1.keys()
            for key in info:
                assert np.array_equal(info[key], info1[key]), key


def test_each_group_of_rows_runs_its_own_draw_as_a_batched_env_of_it():
    from agents.vec_env import BatchedVecEnv, RandomizedBatchedVecEnv

    venv = RandomizedBatchedVecEnv("random_tissue", 6, "gains_ff", DR_FFS, 3, draw_seed=4)
    nominal = venv.scenario
    assert nominal.robot.total_delay_s == 0.1  # get_attr("scenario"): the nominal scenario
    assert len({tuple(sorted(d.items())) for d in venv.draws}) == 3
    for g, draw in enumerate(venv.draws):
        delay = draw["robot.total_delay_s"] / nominal.robot.total_delay_s
        omega = draw["robot.natural_frequency_rad_s"] / nominal.robot.natural_frequency_rad_s
        assert 0.7 <= delay <= 1.3 and 0.5 <= omega <= 2.0
        assert venv.sims[g].scenario.robot.total_delay_s == draw["robot.total_delay_s"]
    # reproducible from draw_seed, another seed another draw; given draws are run as given
    given = RandomizedBatchedVecEnv("random_tissue", 6, "gains_ff", DR_FFS, 3, 9, draws=venv.draws)
    assert given.draws == venv.draws
    again = RandomizedBatchedVecEnv("random_tissue", 6, "gains_ff", DR_FFS, 3, draw_seed=4)
    assert again.draws == venv.draws
    other = RandomizedBatchedVecEnv("random_tissue", 6, "gains_ff", DR_FFS, 3, draw_seed=5)
    assert other.draws != venv.draws
    # rows 2g, 2g+1 step as a BatchedVecEnv of group g's draw seeded 11 + 2g, bit for bit
    # (infos and terminal observations included), across the resets of the 450-step episodes
    steps = 460
    whole = _rollout(venv, steps)
    for g, draw in enumerate(venv.draws):
        rows = slice(2 * g, 2 * g + 2)
        alone = BatchedVecEnv("random_tissue", 2, "gains_ff", draw)
        _same_steps(whole, _rollout(alone, steps, 11 + 2 * g, rows), rows)
    assert any(step[2].any() for step in whole[1:])  # the episodes did end and restart


@pytest.mark.slow  # two 455-step rollouts per group with their motion filters (about 5 s)
def test_motion_filters_over_randomised_groups_are_told_the_nominal_loop():
    from agents.features import VecMotionFeatures
    from agents.vec_env import RandomizedBatchedVecEnv

    venv = RandomizedBatchedVecEnv("random_tissue", 4, "gains_ff", DR_FFS, 2, draw_seed=0)
    feats = VecMotionFeatures(venv)
    nominal = venv.scenario
    lag = 2 * nominal.robot.damping_ratio / nominal.robot.natural_frequency_rad_s
    latency = nominal.control_latency_ticks * nominal.task.dt_s
    for m in feats.motion:
        assert m.policy.lag_s == pytest.approx(lag) and m.policy.latency_s == latency
    # ... while the plants run their draws
    drawn = [s.scenario.control_latency_ticks for s in venv.sims]
    assert drawn != [nominal.control_latency_ticks] * 2
    # each group's rows with their features: a VecMotionFeatures over a BatchedVecEnv of its
    # draw whose references are told the nominal scenario, bit for bit, across the resets
    whole = _rollout(VecMotionFeatures(venv), 455)
    for g, draw in enumerate(venv.draws):
        rows = slice(2 * g, 2 * g + 2)
        one = RandomizedBatchedVecEnv("random_tissue", 2, "gains_ff", DR_FFS, 1, 0, draws=[draw])
        _same_steps(whole, _rollout(VecMotionFeatures(one), 455, 11 + 2 * g, rows, 4), rows)
    with pytest.raises(ValueError, match="one per group"):
        RandomizedBatchedVecEnv("random_tissue", 4, "gains_ff", DR_FFS, 2, 0, draws=[draw])


def test_the_batched_form_trains_on_groups_and_evaluates_on_the_nominal_scenario():
    from agents.train import RUN_KEYS, _vec_env

    run = {k: v for k, v in load_hyperparams("ppo_ffs_dr").items() if k in RUN_KEYS}
    train_env = _vec_env(run, 32, (), randomize=True, draw_seed=3)
    plain = train_env.unwrapped
    assert type(plain).__name__ == "RandomizedBatchedVecEnv" and len(plain.sims) == 16
    assert len({s.scenario.robot.total_delay_s for s in plain.sims}) == 16
    assert type(_vec_env(run, 32, ()).unwrapped).__name__ == "BatchedVecEnv"


@pytest.mark.parametrize(
    "agent, sets, match",
    [
        ("ppo_ffs_dr", {"domain_randomization_groups": 3}, "must divide n_envs=256"),
        ("ppo_ffs_dr", {"domain_randomization_groups": 0}, "domain_randomization_groups=0"),
        ("ppo_ffs", {"domain_randomization_groups": 4}, "needs domain_randomization ranges"),
        ("ppo_ffs", {"domain_randomization": DR_FFS}, "needs domain_randomization_groups"),
        ("ppo_sched", {"domain_randomization": DR_FFS}, "observe_estimator='rls'"),
    ],
)
def test_bad_batched_randomisation_settings_are_value_errors_naming_the_key(agent, sets, match):
    with pytest.raises(ValueError, match=match):
        load_hyperparams(agent, None, sets)
