"""Gymnasium task environments on springmesh's materials (docs/envs.md).

Importing this module registers the tasks under the ``springmesh/`` namespace::

    import gymnasium as gym
    import springmesh.envs  # noqa: F401  (registers)
    env = gym.make("springmesh/ClothCornerLift-v0", obs_mode="state")
    vec = gym.make_vec("springmesh/ClothCornerLift-v0", num_envs=16,
                       vectorization_mode="vector_entry_point")

or, with no import, ``gym.make("springmesh.envs:springmesh/ClothCornerLift-v0")``: Gymnasium
1.x imports the module named before the colon (it no longer reads plugin entry points).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from springmesh.envs.env import SpringmeshEnv
from springmesh.envs.tasks import TASKS
from springmesh.envs.vector import SpringmeshVectorEnv

NAMESPACE = "springmesh"
VERSION = 0
ENV_IDS: tuple[str, ...] = tuple(f"{NAMESPACE}/{name}-v{VERSION}" for name in TASKS)


def _task_name(env_id: str) -> str:
    return env_id.split("/")[-1].rsplit("-v", 1)[0]


def make_env(env_id: str, **kwargs: Any) -> SpringmeshEnv:
    """The env of ``env_id`` (one of ENV_IDS) with the given settings."""
    return SpringmeshEnv(TASKS[_task_name(env_id)], env_id, **kwargs)


def make_vector_env(env_id: str, num_envs: int = 1, **kwargs: Any) -> SpringmeshVectorEnv:
    return SpringmeshVectorEnv(env_id, num_envs, **kwargs)


def _entry(env_id: str):
    def make(**kwargs: Any) -> SpringmeshEnv:
        return make_env(env_id, **kwargs)

    return make


def _vector_entry(env_id: str):
    def make(num_envs: int = 1, **kwargs: Any) -> SpringmeshVectorEnv:
        return make_vector_env(env_id, num_envs, **kwargs)

    return make


def register() -> None:
    """Register every task with Gymnasium (done once, at import)."""
    for env_id in ENV_IDS:
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=_entry(env_id),
                         vector_entry_point=_vector_entry(env_id))  # fmt: skip


def resolve_id(name: str) -> str:
    """``ClothCornerLift-v0`` or ``springmesh/ClothCornerLift-v0`` (or without the version)
    as its registered id; an unknown one is refused with the ids."""
    from springmesh.errors import ParameterError

    full = name if name.startswith(f"{NAMESPACE}/") else f"{NAMESPACE}/{name}"
    if "-v" not in full.rsplit("/", 1)[-1]:
        full = f"{full}-v{VERSION}"
    if full not in ENV_IDS:
        raise ParameterError("env id", name, "must be one of " + ", ".join(ENV_IDS))
    return full


register()

__all__ = [
    "ENV_IDS",
    "SpringmeshEnv",
    "SpringmeshVectorEnv",
    "make_env",
    "make_vector_env",
    "register",
    "resolve_id",
]
