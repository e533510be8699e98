"""The numpy training loop of python/examples learns on makrl.mpe.vector_env (fixed seeds;
the margin is checked on seeds the example's settings were not chosen on)."""

import importlib.util
import pathlib

import numpy as np
import pytest

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "vector_env_reinforce.py"


def load():
    spec = importlib.util.spec_from_file_location("vector_env_reinforce", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_reinforce_on_vector_env_improves_the_return(seed):
    history = load().train(iterations=40, seed=seed, verbose=False)
    first, last = np.mean(history[:5]), np.mean(history[-5:])
    # the untrained (uniform) policy scores about -40; learning must halve that
    assert last > first / 2, (first, last)
