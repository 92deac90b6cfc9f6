import numpy as np
import pytest

from softcontact_env.config import load_scenario


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def cubes():
    return load_scenario("static_cubes")


def expected_reward_terms(task, info, action, prev_action, first_contact_s=np.inf):
    """The reward terms as the env's docstring documents them, recomputed from a step's
    ``info`` traces, the clipped action, the previous clipped action (zero after reset) and
    the time of the episode's first contact before this step (s, inf if none):
    ``-mean s min(((F_d - F) / F_d)^2, 1)`` with ``s`` = 0 on ticks in ``[t_c, t_c + 1 s)``
    after the first contact ``t_c`` (the first tick with ``F > 0``), else 1;
    ``-w_o mean max(0, F - F_d - tol) / F_d``; ``-w_a mean (a - a_prev)^2``;
    ``-(w_u + steps not played)`` if the step ends unsafely; ``F`` the per-tick true force
    (N), a non-finite one counted as 10 F_max. Returns the terms and the first contact
    time after this step."""
    f = np.asarray(info["force_true_ticks"], dtype=float)
    T = f.size
    # tick k of the step ends at time - (T - 1 - k) dt
    ticks_s = info["time"] - (T - 1 - np.arange(T)) * task.dt_s
    touched = np.flatnonzero(f > 0)
    if not np.isfinite(first_contact_s) and touched.size:
        first_contact_s = ticks_s[touched[0]]
    f = np.where(np.isfinite(f), f, 10.0 * task.force_max_n)
    fd = task.force_desired_n
    settling = (ticks_s >= first_contact_s - 1e-9) & (ticks_s < first_contact_s + 1.0 - 1e-9)
    err2 = np.where(settling, 0.0, np.minimum(((fd - f) / fd) ** 2, 1.0))
    over = np.maximum(f - fd - task.overshoot_tolerance_n, 0.0)
    step = round(info["time"] / (task.dt_s * T))
    return {
        "tracking": -np.mean(err2),
        "overshoot": -task.weight_overshoot * np.mean(over) / fd,
        "action_rate": -task.weight_action_rate * np.mean((action - prev_action) ** 2),
        "unsafe": -(task.weight_unsafe + task.max_episode_steps - step) * float(info["unsafe"]),
    }, first_contact_s


@pytest.fixture
def check_reward():
    """``check(env, action, prev, reward, info)``: asserts every ``info["reward_<term>"]`` and
    the reward against :func:`expected_reward_terms` (``action``/``prev`` as sent, clipped
    here); returns the expected terms. Call it on every step of an episode in order (it
    remembers the first contact; a step ending at the first step's time starts anew)."""
    state = {}

    def check(env, action, prev, reward, info):
        clip = lambda a: np.clip(np.asarray(a, dtype=float), -1.0, 1.0)  # noqa: E731
        task = env.unwrapped.scenario.task
        key = id(env.unwrapped)
        if abs(info["time"] - task.dt_s * task.decision_ticks) < 1e-12:
            state[key] = np.inf  # the first step of an episode
        want, state[key] = expected_reward_terms(
            task, info, clip(action), clip(prev), state.get(key, np.inf)
        )
        got = {k[len("reward_") :]: v for k, v in info.items() if k.startswith("reward_")}
        assert set(got) == set(want)
        for name, value in want.items():
            assert got[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
        assert reward == pytest.approx(sum(want.values()), rel=1e-12, abs=1e-15)
        return want

    return check
