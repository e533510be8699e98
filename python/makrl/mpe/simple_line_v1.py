"""mpe2's `simple_line_v1` in makrl: `parallel_env(**kwargs)`, `env(**kwargs)`, `raw_env(**kwargs)`."""

from makrl.mpe._env import make_functions
from makrl.mpe._scenarios import MODULES

parallel_env, env, raw_env = make_functions("simple_line_v1", MODULES["simple_line_v1"])

__all__ = ["env", "parallel_env", "raw_env"]
