import numpy as np
import pytest

from softcontact_env.config import load_scenario


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def cubes():
    return load_scenario("static_cubes")


def expected_reward_terms(task, info, action, prev_action):
    """The reward terms as the env's docstring documents them, recomputed from a step's
    ``info`` traces, the clipped action and the previous clipped action (zero after reset):
    ``-mean |F_d - F| / F_d``, ``-w_o mean max(0, F - F_d - tol) / F_d``, ``-w_a mean (a -
    a_prev)^2``, ``-w_u`` if the step ends unsafely; ``F`` the per-tick true force (N), a
    non-finite one counted as 10 F_max."""
    f = np.asarray(info["force_true_ticks"], dtype=float)
    f = np.where(np.isfinite(f), f, 10.0 * task.force_max_n)
    fd = task.force_desired_n
    over = np.maximum(f - fd - task.overshoot_tolerance_n, 0.0)
    return {
        "tracking": -np.mean(np.abs(fd - f)) / fd,
        "overshoot": -task.weight_overshoot * np.mean(over) / fd,
        "action_rate": -task.weight_action_rate * np.mean((action - prev_action) ** 2),
        "unsafe": -task.weight_unsafe * float(info["unsafe"]),
    }


@pytest.fixture
def check_reward():
    """``check(env, action, prev, reward, info)``: asserts every ``info["reward_<term>"]`` and
    the reward against :func:`expected_reward_terms` (``action``/``prev`` as sent, clipped
    here); returns the expected terms."""

    def check(env, action, prev, reward, info):
        clip = lambda a: np.clip(np.asarray(a, dtype=float), -1.0, 1.0)  # noqa: E731
        want = expected_reward_terms(env.unwrapped.scenario.task, info, clip(action), clip(prev))
        got = {k[len("reward_") :]: v for k, v in info.items() if k.startswith("reward_")}
        assert set(got) == set(want)
        for name, value in want.items():
            assert got[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
        assert reward == pytest.approx(sum(want.values()), rel=1e-12, abs=1e-15)
        return want

    return check
