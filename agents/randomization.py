"""Domain randomisation for training (an option of ``configs/training/agents.yaml``): what a
real setup varies, drawn anew at every reset as scenario overrides.

``ranges`` maps a dotted scenario key to ``{factor: [lo, hi]}`` (the scenario's value times a
uniform draw) or ``{offset: [lo, hi]}`` (plus a uniform draw, in the key's unit), e.g.::

    domain_randomization:
      sensor.noise_std_n: {factor: [0.5, 2.0]}
      sensor.bias_n: {offset: [-0.1, 0.1]}          # N
      robot.total_delay_s: {factor: [0.8, 1.2]}     # loop delay +/- 20 %
      robot.natural_frequency_rad_s: {factor: [0.7, 1.3]}  # robot bandwidth
      probe.amplitude_m: {factor: [0.8, 1.2]}

The draws come from the current env's ``np_random`` (seeded by ``reset(seed=...)``), so an
episode sequence is a function of the first seed. The observation space is the nominal
scenario's; a draw that widens the sensor's range is clipped into its own, slightly wider Box.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["DomainRandomizedEnv", "check_ranges", "draw_overrides"]


def check_ranges(ranges: dict, scenario: str) -> None:
    """``ValueError`` naming the entry unless every key is a numeric field of ``scenario`` and
    every range is ``{factor|offset: [lo, hi]}`` with ``lo <= hi``."""
    from softcontact_env.config import load_scenario

    if not isinstance(ranges, dict):
        raise ValueError(f"domain_randomization={ranges!r}: must be a mapping")
    cfg = load_scenario(scenario)
    for key, spec in ranges.items():
        obj = cfg
        for part in str(key).split("."):
            if not hasattr(obj, part):
                raise ValueError(f"domain_randomization.{key}: no such scenario field")
            obj = getattr(obj, part)
        if isinstance(obj, bool) or not isinstance(obj, (int, float)):
            raise ValueError(f"domain_randomization.{key}: not a numeric field ({obj!r})")
        ok = isinstance(spec, dict) and len(spec) == 1 and set(spec) <= {"factor", "offset"}
        lo_hi = next(iter(spec.values())) if ok else None
        if not (ok and isinstance(lo_hi, list) and len(lo_hi) == 2 and lo_hi[0] <= lo_hi[1]):
            raise ValueError(
                f"domain_randomization.{key}={spec!r}: must be {{factor|offset: [lo, hi]}}"
            )


def draw_overrides(ranges: dict, nominal, rng: np.random.Generator) -> dict[str, float]:
    """One draw of every range from ``rng``, as dotted overrides of scenario ``nominal``."""
    out = {}
    for key in sorted(ranges):
        (kind, (lo, hi)), value = next(iter(ranges[key].items())), nominal
        for part in key.split("."):
            value = getattr(value, part)
        u = float(rng.uniform(lo, hi))
        # factor: x = x_0 u; offset: x = x_0 + u
        out[key] = value * u if kind == "factor" else value + u
    return out


class DomainRandomizedEnv(gym.Env):
    """A reduced-backend ``SoftContactEnv`` rebuilt at every reset with overrides drawn by
    :func:`draw_overrides` from the previous env's ``np_random``."""

    metadata = {"render_modes": []}

    def __init__(self, scenario: str, action_mode: str, ranges: dict):
        from softcontact_env.envs import SoftContactEnv

        check_ranges(ranges, scenario)
        self._make = lambda o: SoftContactEnv(  # noqa: E731
            scenario, backend="reduced", action_mode=action_mode, overrides=o
        )
        self.ranges = dict(ranges)
        self.env = self._make(None)
        self.nominal = self.env.scenario
        self.observation_space = self.env.observation_space
        self.action_space = self.env.action_space
        self.overrides: dict[str, float] = {}

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.env.reset(seed=seed)  # seeds the rng the draws come from
        rng = self.env.np_random
        self.overrides = draw_overrides(self.ranges, self.nominal, rng)
        episode_seed = int(rng.integers(2**31 - 1))
        self.env = self._make(self.overrides)
        obs, info = self.env.reset(seed=episode_seed, options=options)
        return obs, info

    def step(self, action):
        return self.env.step(action)
