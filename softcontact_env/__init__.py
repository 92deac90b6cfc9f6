"""softcontact_env: Gymnasium environments for force control on soft, moving tissue.

Importing the package registers the environment IDs listed in :data:`ENV_IDS`::

    import gymnasium as gym
    import softcontact_env

    env = gym.make("SoftContact/StaticCubes-v0")  # the PyBullet arm (the default backend)
    env = gym.make("SoftContact/StaticCubes-Reduced-v0")  # the reduced backend
    venv = gym.make_vec("SoftContact/PulsatingMembrane-Reduced-v0", num_envs=1024)

Every scenario has three IDs (:data:`BACKEND_IDS`): ``SoftContact/<Name>-v0`` on the default
backend (:data:`softcontact_env.envs.DEFAULT_BACKEND`, the PyBullet arm, for ``gym.make`` and
``gym.make_vec`` in every vectorization mode), ``SoftContact/<Name>-Arm-v0`` on the arm and
``SoftContact/<Name>-Reduced-v0`` on the reduced backend. The per-backend IDs are for clients
that take ``backend=`` for themselves (TorchRL's ``GymEnv``); ``backend=`` still overrides an
ID's backend where it reaches the env.
"""

from gymnasium.envs.registration import register

from softcontact_env.config import ScenarioConfig, load_scenario, scenario_names

__version__ = "0.1.0"

#: (ID, scenario name) of every registered environment.
SCENARIO_IDS = {
    "SoftContact/StaticCubes-v0": "static_cubes",
    "SoftContact/PulsatingMembrane-v0": "pulsating_membrane",
    "SoftContact/Cardiac-v0": "cardiac",
    "SoftContact/RandomTissue-v0": "random_tissue",
    "SoftContact/ArrhythmicHeart-v0": "arrhythmic_heart",
}
ENV_IDS = tuple(SCENARIO_IDS)

#: the ID suffix of each backend's own IDs
BACKEND_SUFFIXES = {"pybullet": "Arm", "reduced": "Reduced"}

#: (ID, (scenario name, backend)) of every per-backend ID, e.g.
#: ``"SoftContact/Cardiac-Reduced-v0": ("cardiac", "reduced")``
BACKEND_IDS = {
    env_id.replace("-v0", f"-{suffix}-v0"): (scenario, backend)
    for env_id, scenario in SCENARIO_IDS.items()
    for backend, suffix in BACKEND_SUFFIXES.items()
}


def _register() -> None:
    from gymnasium.envs.registration import registry

    specs = {env_id: {"scenario": scenario} for env_id, scenario in SCENARIO_IDS.items()}
    for env_id, (scenario, backend) in BACKEND_IDS.items():
        specs[env_id] = {"scenario": scenario, "backend": backend}
    for env_id, kwargs in specs.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point="softcontact_env.envs:SoftContactEnv",
            # the native batched env on the reduced backend, gymnasium's SyncVectorEnv on
            # the arm: the same default backend as gym.make (softcontact_env.envs.make_vector_env)
            vector_entry_point="softcontact_env.envs:make_vector_env",
            # no TimeLimit: the env truncates itself after task.duration_s, so
            # gym.make(id, duration_s=...) and a scenario YAML's duration_s set the limit
            max_episode_steps=None,
            kwargs=kwargs,
        )


_register()

__all__ = [
    "BACKEND_IDS",
    "BACKEND_SUFFIXES",
    "ENV_IDS",
    "SCENARIO_IDS",
    "ScenarioConfig",
    "load_scenario",
    "scenario_names",
]
