"""The MAK-TD / MAK-SR paper's guided tag scenarios (predator-prey 1v1, 1v2, 2v1).

``parallel_env(variant="2v1", core="legacy", done_penalty=-50.0, max_cycles=None)``: by
default the paper's code lineage, the original openai core (legacy integrator, MT19937 resets,
one-hot actions in the order no-op, +x, −x, +y, −y, adversary one-hots scaled by 0.9), an
agent leaving the arena ends the episode with −50. ``core="modern"`` gives mpe2's conventions
instead. Not part of mpe2.
"""

from makrl.mpe._env import guided_tag_functions

parallel_env, env, raw_env = guided_tag_functions()

__all__ = ["env", "parallel_env", "raw_env"]
