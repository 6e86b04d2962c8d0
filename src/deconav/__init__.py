"""deconav: train and benchmark path planners for interior-decoration robots.

``import deconav`` registers the Gymnasium ids ``deconav/<scenario>-v0`` of every built-in
scenario, e.g. ``gymnasium.make("deconav/env1-static-v0")``; Gymnasium's module syntax,
``gymnasium.make("deconav:deconav/env1-static-v0")``, imports the package itself.
"""

from importlib import resources

__version__ = "0.1.0"


def register_envs() -> None:
    """Register ``deconav/<scenario>-v0`` for every built-in scenario (idempotent). The ids name
    their entry points as strings, so nothing heavier than Gymnasium is imported here; without
    Gymnasium (an interpreter that only runs a deployed model) there is nothing to register."""
    try:
        import gymnasium as gym
    except ImportError:
        return
    # The files envs.scenario.builtin_names lists (that module imports the simulator).
    files = (resources.files(__name__) / "scenarios").iterdir()
    for name in sorted(f.name.removesuffix(".yaml") for f in files if f.name.endswith(".yaml")):
        env_id = f"deconav/{name}-v0"
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="deconav.envs.nav_env:DecoNavEnv",
                vector_entry_point="deconav.envs.vector_env:DecoNavVectorEnv",
                kwargs={"scenario": name},
            )


register_envs()
