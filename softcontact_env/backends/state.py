"""The backend's state, declared once for the type checker.

The step mixins (:class:`~softcontact_env.backends.float_step.FloatStep`,
:class:`~softcontact_env.backends.compiled.CompiledStep`) run inside a backend and read what
its ``__init__`` and ``reset`` set; these annotations say so (they hold no values).
"""

from __future__ import annotations

from typing import Any

__all__ = ["BackendState"]


class BackendState:
    """What a backend holds: its scenario and physics, the task's controller and action
    mapper, the step's size, the episode's clocks and counters, and the slide's path."""

    scenario: Any  # ScenarioConfig
    physics: Any  # ContactPhysics
    controller: Any  # AdmittanceController
    mapper: Any  # ActionMapper
    task: Any  # the scenario's TaskConfig
    n_envs: int
    #: ticks per step, the command latency (ticks), the tick (s)
    ticks: int
    latency: int
    dt: float
    PLAN_AHEAD: int
    #: per environment (N,): time (s), steps, the controller's integral (N s)
    time_s: Any
    step_count: Any
    error_integral: Any
    #: per environment (N,): contact bookkeeping (s) and the slide's lateral distance (m)
    first_contact_s: Any
    last_contact_s: Any
    had_contact: Any
    slide_start_s: Any
    lateral_distance: Any
    #: the slide's start (m, 2,) and direction (2,)
    _path_start: Any
    _path_dir: Any
    #: the delay line of commands and its tick offsets
    _delay: Any
    _slots: Any
    _tick_offsets: Any
    _tick_offsets_list: Any
    #: the step's pieces a backend supplies
    _plan_one: Any
    _float_ticks: Any
