"""makrl: Kalman-filter multi-agent reinforcement learning and a bit-exact, fast MPE.

``makrl.mpe`` holds PettingZoo environments with mpe2 1.1.1's names, keyword arguments and
numbers (``makrl.mpe.simple_spread_v3.parallel_env(N=3)``) and a batched
``makrl.mpe.vector_env``; ``makrl.agents`` the MAK-TD, MAK-SR and DQN learners for a loop of
your own (``MakTd(obs_dim, n_actions).act(obs)`` / ``.learn(...)``, ``.save(path)``);
``makrl.run`` runs a scenario file (``makrl run``) and ``makrl.evaluate`` saved agents.
"""

from makrl import agents, mpe
from makrl.runner import RunResults, evaluate, run

__all__ = ["RunResults", "agents", "evaluate", "mpe", "run"]
