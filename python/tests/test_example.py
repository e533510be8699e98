"""The numpy training loop of python/examples learns on makrl.mpe.vector_env (fixed seeds;
the margin is checked on seeds the example's settings were not chosen on)."""

import numpy as np
import pytest
from conftest import load_example


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_reinforce_on_vector_env_improves_the_return(seed):
    history = load_example("vector_env_reinforce").train(iterations=40, seed=seed, verbose=False)
    first, last = np.mean(history[:5]), np.mean(history[-5:])
    # the untrained (uniform) policy scores about -40; learning must halve that
    assert last > first / 2, (first, last)
