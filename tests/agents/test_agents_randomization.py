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
