"""``mapped_ff``: the two-pass protocol's reference (``task.passes: 2``). It palpates on pass 1
and tracks on pass 2 with a stiffness map (:class:`baselines.mapping.StiffnessMap`) of the
path, anticipating every stiffness change as ``clairvoyant`` does with the true field.
Non-privileged: the map comes from its own estimator's samples, and the path law from the
task's settings and the pass's start, which the observation gives."""

from __future__ import annotations

import numpy as np

from baselines.mapping import SampleRecorder, StiffnessMap, restart_edges
from baselines.policies.feedforward import PredictiveLockIn
from baselines.policies.privileged import centred_rate_limit

__all__ = ["MappedFeedForward", "DEPTH_EXPONENTS", "LOCKIN_BIAS_SD"]

#: the spread of the lock-in's relative bias in the paper's loop, the map's ``bias_sd``: it
#: under-estimates by 2-3 % on the flats (docs/studies.md, "The stiffness map"), a bias no
#: fit can tell from the levels: without it the band misses the truth wherever that bias
#: is most of the map's error, as on random_tissue's flats
LOCKIN_BIAS_SD = 0.02

#: the exponent ``n`` of each contact law's force-depth relation ``F ~ d^n``: at a fixed
#: force the depth is ``d = n F / K`` (``K = dF/dd``): the flat punch is linear (Sneddon),
#: Hertz's sphere goes as ``d^(3/2)`` (Hunt-Crossley's elastic part too)
DEPTH_EXPONENTS = {"linear": 1.0, "hertz": 1.5, "hunt_crossley": 1.5}


class MappedFeedForward(PredictiveLockIn):
    """``predictive_ff_lockin`` plus a stiffness map: palpate on pass 1, anticipate on pass 2.

    **Pass 1** (unscored) is ``predictive_ff_lockin``; every step the lock-in estimate, its
    variance and window and the probe's distance along the path (``info["lateral_position"]``,
    the robot's own kinematics) are recorded (:class:`baselines.mapping.SampleRecorder`).

    **At pass 2's start** (the observation's ``pass`` turns 2) the map is fitted on them
    (:class:`baselines.mapping.StiffnessMap`: patches of constant stiffness on a smooth part
    where the BIC wants one, their edges with posteriors, a 95 % band). The path law of pass
    2 is known: still for ``slide_delay_s`` (rounded up to a step) from pass 2's start
    ``t_p``, then ``s(t) = min(v (t - t_2), L)``.
    So the operating depth along pass 2 is planned at every tick: at a fixed force the
    depth is ``d = n F_d / K_w`` (``n`` the contact law's exponent, :data:`DEPTH_EXPONENTS`;
    ``K_w = (c + 1) K_map``, the paper's scaling)::

        d(t) = n F_d / ((c + 1) K_map(s(t))) - n F_d / ((c + 1) K_map(0))

    made feasible under the robot's rate limit by centring each jump
    (:func:`baselines.policies.privileged.centred_rate_limit`, the clairvoyant's), so an
    edge is met by a ramp that starts before it.

    **Pass 2** is ``predictive_ff_lockin`` with that plan: the motion filter is fed the
    target sample with the planned depth added back (it sees the surface's motion alone)
    and the command is the predicted surface minus the planned depth at the command's
    arrival (:attr:`PredictiveFeedForward.depth_plan`). The target sample's wrist stiffness
    is the map's at the tool's position where the map is sure (the 95 % band narrower than
    ``band_limit`` of the mean, default 1: as wide as the mean), the online estimate where it
    is not. (A tighter limit, 0.3, switched to the online estimate at the edges of the
    membrane's patches on the PyBullet arm: pulsating_membrane seed 0, 1.32 N against 0.35 N.)

    The motion filter starts pass 2 primed with pass 1's last ``history_s`` of target samples,
    the map's depth added back. When that finds no heartbeat (the map's depth errors along
    the faster slide back can be as large as it), a filter fed pass 1's samples as they came
    takes over if it holds one (``fallback_motion``); else pass 2 acquires from its own.

    With one pass, or when the map cannot be fitted (fewer than 3 samples), it is
    ``predictive_ff_lockin`` throughout.

    The map's edges are placed with the lock-in's gate restarts of pass 1 where they pair
    up forward and back (``restart_hints``; :func:`baselines.mapping.restart_edges`): a
    sharp edge restarts the gate a detection lag after the probe crosses it, either way, so
    the two restarts give the edge whatever the lag is (static_cubes: the samples alone leave
    each edge somewhere in the 3 mm restart gap; the pass back at 10 mm/s has almost no full
    window near an edge).

    ``map_kwargs`` go to :class:`~baselines.mapping.StiffnessMap` (``bias_sd`` defaults to
    :data:`LOCKIN_BIAS_SD`, the lock-in's); ``true_map`` (a
    callable ``s -> K_probe``, N/m) replaces the fitted map, for tests that isolate the
    anticipation from the map's errors.
    """

    name = "mapped_ff"

    def __init__(
        self,
        env,
        band_limit: float = 1.0,
        depth_exponent: float | None = None,
        map_kwargs: dict | None = None,
        true_map=None,
        palpate_plain: bool = True,
        min_window_s: float | None = None,
        history_s: float = 6.0,
        thin: int = 1,
        fallback_motion: bool = True,
        restart_hints: bool = True,
        **kwargs,
    ):
        if not (np.isfinite(band_limit) and band_limit > 0):
            raise ValueError(f"band_limit={band_limit!r}: must be a finite number > 0")
        law = env.unwrapped.scenario.tissue.contact_law
        n = DEPTH_EXPONENTS[law] if depth_exponent is None else depth_exponent
        if not (np.isfinite(n) and n > 0):
            raise ValueError(f"depth_exponent={depth_exponent!r}: must be a finite number > 0")
        self.band_limit = float(band_limit)
        self.depth_exponent = float(n)
        self.map_kwargs = {"bias_sd": LOCKIN_BIAS_SD, **(map_kwargs or {})}
        self.true_map = true_map
        self.palpate_plain = bool(palpate_plain)
        if not (np.isfinite(history_s) and history_s >= 0):
            raise ValueError(f"history_s={history_s!r}: must be a finite number >= 0 (s)")
        #: the motion filter's first data at pass 2's start, s of pass 1 (0: none)
        self.history_s = float(history_s)
        if not (isinstance(thin, (int, np.integer)) and thin >= 1):
            raise ValueError(f"thin={thin!r}: must be an integer >= 1")
        #: the map is fitted on every thin-th estimate
        self.thin = int(thin)
        #: run a motion filter through pass 1 for when the primed one finds no heartbeat
        self.fallback_motion = bool(fallback_motion)
        #: place the map's edges with the lock-in's gate restarts of pass 1 (restart_edges)
        self.restart_hints = bool(restart_hints)
        super().__init__(env, **kwargs)
        sc = self.scenario
        #: the band-pass's group delay, s: (numtaps - 1) / 2 ticks
        self.delay_s = (sc.filters.probe_numtaps - 1) / 2 * sc.task.dt_s
        #: the shortest window a map sample may rest on, s (default the lock-in's full
        #: window: shorter ones, after a restart, carry the loop's transient)
        full = float(self.estimator.window * self.estimator.dt)
        self.min_window_s = full if min_window_s is None else float(min_window_s)
        if not (np.isfinite(self.min_window_s) and 0 < self.min_window_s <= full):
            raise ValueError(f"min_window_s={min_window_s!r}: must lie in (0, {full:g}] s")
        self._pass_slot = self.layout.get("pass")

    def reset(self, info=None):
        super().reset(info)
        self.recorder = SampleRecorder()
        #: the fitted map (None before pass 2, or when it could not be fitted)
        self.map: StiffnessMap | None = None
        self.pass_index = 1
        self._plan_t = np.zeros(0)
        self._plan_s = np.zeros(0)
        self._plan_k = np.zeros(0)
        self._plan_sure = np.zeros(0, dtype=bool)
        #: pass 1's contiguous target samples (t, z*_n): the motion filter's first data
        self._samples: list[tuple[float, float]] = []
        #: a motion filter fed pass 1's target samples as they come (no map: pass 1 does not
        #: act on it), the fallback when the primed one finds no heartbeat
        self._pass_one_motion = self.new_motion_filter()

    def _coming_pass(self, obs) -> int:
        if self._pass_slot is None:
            return 1
        return 2 if float(np.asarray(obs)[self._pass_slot][0]) > 1.5 else 1

    def act(self, obs, info=None):
        coming = self._coming_pass(obs)
        if coming == 2 and self.pass_index == 1:
            self.pass_index = 2
            self._start_pass_two(float(info["time"]) if info else float(self.time_s))
        # pass 1 palpates with the paper's adaptive loop: the predictive loop's deadbeat
        # corrections at the edges bias the lock-in (measured on static_cubes seed 0: a
        # spurious 3 mm patch at 3x the stiffness after the first edge)
        self.plain = self.palpate_plain and self.pass_index == 1 and self._pass_slot is not None
        a = super().act(obs, info)
        if self.pass_index == 1 and info:
            est = self.estimator
            self.recorder.add(
                info["time"],
                float(est.stiffness) + self.inertia_n_per_m,
                est.stiffness_variance,
                est.window_s,
                info["in_contact"],
            )
            self.recorder.add_path(info["time"], info["lateral_position"])
            if self.last_sample_m is not None:
                self._samples.append((float(self.time_s), float(self.last_sample_m)))
                if self.fallback_motion and self._pass_slot is not None:
                    self._pass_one_motion.update(float(self.time_s), float(self.last_sample_m))
            else:
                self._samples.clear()  # a gap: the motion filter needs a contiguous record
                self._pass_one_motion.reset()
        return a

    # -- pass 2 --------------------------------------------------------------------------
    def _fit_map(self):
        if self.true_map is not None:
            return None
        data = self.recorder.samples(self.delay_s, self.min_window_s)
        # every `thin`-th estimate: consecutive ones share nearly all their window's data,
        # and the fit's cost grows with the cube of their number
        data = {key: value[:: self.thin] for key, value in data.items()}
        if data["s_m"].size < 3:
            return None
        # (the way there and the way back as two passes of the map, each its own slow
        # error, changed no RMSE and made the calibration erratic: 80-100 % on seeds 0-2)
        kwargs = dict(self.map_kwargs)
        if self.restart_hints and "edge_hints_m" not in kwargs:
            kwargs["edge_hints_m"], kwargs["edge_hint_sd_m"] = self._restart_edges()
        try:
            return StiffnessMap(
                data["s_m"],
                data["k_n_per_m"],
                variance=data["variance"],
                window_m=data["window_m"],
                time_s=data["time_s"],
                **kwargs,
            )
        except ValueError:
            return None

    def _restart_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Edges from pass 1's gate restarts, paired forward and back
        (:func:`baselines.mapping.restart_edges`), and their standard deviations (m)."""
        t, s = self.recorder.restarts(0.5 * self.step_dt)
        if not t.size:
            return np.zeros(0), np.zeros(0)
        time_s, path_m = self.recorder.path
        # the probe's speed along the path over the step before each restart, m/s
        h = self.step_dt
        v = (s - np.interp(t - h, time_s, path_m)) / h
        fwd, back = v > 0, v < 0
        return restart_edges(s[fwd], s[back], v[fwd], -v[back], h)

    def _start_pass_two(self, start_s: float) -> None:
        """Fit the map and plan pass 2's depth from its start ``start_s`` (s, the policy's
        clock: the env's time at pass 2's start)."""
        self.map = self._fit_map()
        if self.map is None and self.true_map is None:
            return
        t = self.scenario.task
        h = self.step_dt
        # pass 2's path law (Backend.lateral_distance): still for slide_delay_s rounded up to
        # a step, then s = min(v (t - t_2), L)
        slide = start_s + t.second_pass_hold_s
        horizon = t.duration_s + self.latency_s + self.lag_s + 2 * h
        times = start_s + self.dt * np.arange(int(np.ceil(horizon / self.dt)) + 2)
        s = np.minimum(t.slide_speed_m_s * np.clip(times - slide, 0.0, None), t.path_length_m)
        # d = n F_d / K_w, K_w = (c + 1) K_map: the change from the path's start
        depth_per_k = self.depth_exponent * t.force_desired_n / (self.c + 1.0)
        if self.true_map is not None:
            k = np.asarray(self.true_map(s), dtype=float)
            sure = np.ones(s.size, dtype=bool)
            depth = depth_per_k / k
        else:
            # the map's mean (its posterior mean depth over the draws, E[n F_d / K_w], was
            # worse: 0.63 against 0.47 N on static_cubes seed 0, the edges' posteriors
            # spread over the stretches no sample's window covers)
            k = self.map.mean(s)
            lo, hi = self.map.band(s)
            sure = (hi - lo) <= self.band_limit * k
            depth = depth_per_k / k
        depth = depth - depth[0]
        # the reference's rate limit per tick, jumps centred (edges anticipated)
        max_step = self.scenario.robot.max_speed_m_s * self.dt
        self._plan_t = times
        self._plan_s = s
        self._plan_k = k
        self._plan_sure = sure
        plan_depth = centred_rate_limit(depth, max_step)
        # the plan's depth at time t (m); the policy's clock starts at 0 like the env's
        self.depth_plan = lambda t_s: float(np.interp(t_s, times, plan_depth))
        self._prime_motion(depth_per_k, k_start=float(k[0]))

    def _prime_motion(self, depth_per_k: float, k_start: float) -> None:
        """Feed the motion filter pass 1's last ``history_s`` of target samples with the
        map's depth along pass 1's path added back (``z*_n + d(s(t_n))``, the surface's
        motion alone), so that pass 2 starts with the heartbeat acquired rather than
        acquiring it in pass 2's first seconds (2 s of data, ``FourierMotionEKF.acquire_s``)."""
        if not self._samples or self.map is None:
            return
        data = np.array(self._samples[-int(round(self.history_s / self.step_dt)) :])
        time_s, path_m = self.recorder.path
        s = np.interp(data[:, 0], time_s, path_m)
        k = self.map.mean(s)
        surface = data[:, 1] + depth_per_k / k - depth_per_k / k_start
        self.motion.reset()
        for t_s, y in zip(data[:, 0].tolist(), surface.tolist(), strict=True):
            self.motion.update(t_s, y)
        if not self.motion.periodic:
            # no heartbeat in the primed samples: the map's errors along pass 1's faster
            # slide back can hide it (their depth errors are as large as the heartbeat; on
            # cardiac seed 0 the primed filter found none). The filter that ran through pass
            # 1 on the samples as they came holds it when there is one; else pass 2's own
            # samples start the filter, as in one pass
            fallback = self._pass_one_motion
            if not (self.fallback_motion and fallback.periodic):
                self.motion.reset()
                return
            self.motion = fallback
        # a new acquisition (when the residual grows) rests on pass 2's samples alone: pass
        # 1's carry the map's errors along a faster slide
        self.motion.buffer.clear()
        # the parent's act must not restart it
        self.predicting = True

    def _wrist_stiffness(self, k_w: float) -> float:
        if self.pass_index != 2 or self._plan_t.size == 0:
            return k_w
        i = int(np.clip(np.searchsorted(self._plan_t, self.time_s), 0, self._plan_t.size - 1))
        if not self._plan_sure[i]:
            return k_w
        return (self.c + 1.0) * float(self._plan_k[i])

    # -- the map's metrics ------------------------------------------------------------------
    def episode_metrics(self) -> dict[str, float]:
        """The map's metrics after an episode (:func:`softcontact_env.rollout.rollout` adds
        them to the episode's; none without a fitted map), against the probe stiffness of the
        episode's tissue along the path at the operating depth
        (:func:`softcontact_env.groundtruth.operating_stiffness`) within the samples' span
        and the edges of its patches (:func:`baselines.studies.map_study.true_edges_m`):
        ``map_median_error`` (median ``|K_map / K - 1|``), ``map_edge_error_mm``,
        ``map_calibration`` (the truth's share inside the 95 % band) and ``map_edges``
        (found)."""
        if self.map is None:
            return {}
        from baselines.mapping import calibration, edge_position_error_mm, median_relative_error
        from baselines.studies.map_study import true_edges_m
        from softcontact_env.groundtruth import operating_stiffness

        tissue = self.env.tissue_config
        t = self.scenario.task
        op = operating_stiffness(self.scenario, tissue)
        first, last = self.map.span_m
        inside = (op["distance_m"] >= first) & (op["distance_m"] <= last)
        s, k = op["distance_m"][inside], op["stiffness_probe_n_per_m"][inside]
        return {
            "map_median_error": median_relative_error(self.map, s, k),
            "map_edge_error_mm": edge_position_error_mm(
                self.map, true_edges_m(tissue, t.path_start_m, t.path_end_m)
            ),
            "map_calibration": calibration(self.map, s, k),
            "map_edges": float(len(self.map.edges())),
        }
