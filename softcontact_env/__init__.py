"""softcontact_env: Gymnasium environments for force control on soft, moving tissue.

Importing the package registers the environment IDs listed in :data:`ENV_IDS`::

    import gymnasium as gym
    import softcontact_env

    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced")
    venv = gym.make_vec("SoftContact/PulsatingMembrane-v0", num_envs=1024,
                        vectorization_mode="vector_entry_point", backend="reduced")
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
}
ENV_IDS = tuple(SCENARIO_IDS)


def _register() -> None:
    from gymnasium.envs.registration import registry

    for env_id, scenario in SCENARIO_IDS.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point="softcontact_env.envs:SoftContactEnv",
            vector_entry_point="softcontact_env.envs:SoftContactVectorEnv",
            # no TimeLimit: the env truncates itself after task.duration_s, so
            # gym.make(id, duration_s=...) and a scenario YAML's duration_s set the limit
            max_episode_steps=None,
            kwargs={"scenario": scenario},
        )


_register()

__all__ = ["ENV_IDS", "SCENARIO_IDS", "ScenarioConfig", "load_scenario", "scenario_names"]
