"""The Multi-Agent Particle Environments, bit-exact with mpe2 1.1.1, stepped in Rust.

Every mpe2 module is here under its name: ``makrl.mpe.simple_spread_v3.parallel_env(N=3)``,
``.env()`` (AEC), ``.raw_env()``. ``vector_env(name, num_envs, seed, **kwargs)`` gives a
batch of environments stepped together with numpy arrays in and out, and
``agent_vector_env`` the same batch as one row per (environment, agent), a Gymnasium vector
environment of agents for CleanRL-style trainers. ``guided_tag_v0`` is the
MAK-TD / MAK-SR paper's predator-prey, on the original openai core by default.
"""

from makrl.mpe import (
    collect_treasure_v1,
    guided_tag_v0,
    simple_adversary_v3,
    simple_crypto_v3,
    simple_formation_v1,
    simple_line_v1,
    simple_push_v3,
    simple_reference_v3,
    simple_speaker_listener_v4,
    simple_spread_v3,
    simple_tag_v3,
    simple_v3,
    simple_world_comm_v3,
)
from makrl.mpe._env import MpeParallelEnv
from makrl.mpe._vector import AgentVectorEnv, VectorEnv, agent_vector_env, vector_env

__all__ = [
    "AgentVectorEnv",
    "MpeParallelEnv",
    "VectorEnv",
    "collect_treasure_v1",
    "guided_tag_v0",
    "simple_adversary_v3",
    "simple_crypto_v3",
    "simple_formation_v1",
    "simple_line_v1",
    "simple_push_v3",
    "simple_reference_v3",
    "simple_speaker_listener_v4",
    "simple_spread_v3",
    "simple_tag_v3",
    "simple_v3",
    "simple_world_comm_v3",
    "agent_vector_env",
    "vector_env",
]
