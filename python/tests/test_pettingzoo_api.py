"""PettingZoo's own API tests on every makrl.mpe scenario (parallel and AEC forms)."""

import importlib

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test

from makrl.mpe._scenarios import MODULES

NAMES = sorted(MODULES)


def module(name):
    return importlib.import_module(f"makrl.mpe.{name}")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("continuous", [False, True])
def test_parallel_api(name, continuous):
    parallel_api_test(module(name).parallel_env(continuous_actions=continuous), num_cycles=60)


@pytest.mark.parametrize("name", NAMES)
def test_parallel_seed(name):
    parallel_seed_test(module(name).parallel_env)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("continuous", [False, True])
def test_aec_api(name, continuous):
    api_test(module(name).env(continuous_actions=continuous), num_cycles=60)


@pytest.mark.parametrize("name", NAMES)
def test_max_cycles(name):
    max_cycles_test(module(name))


@pytest.mark.parametrize("name", ["simple_spread_v3", "simple_world_comm_v3", "collect_treasure_v1"])
def test_render(name):
    render_test(module(name).env)


def test_rgb_frame_shape_and_background():
    env = module("simple_tag_v3").parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    assert (frame[0, 0] == 255).all()  # white background
    assert (frame != 255).any()  # and something drawn


def test_bad_actions_and_options_are_refused():
    env = module("simple_speaker_listener_v4").parallel_env()
    env.reset(seed=0)
    with pytest.raises(AssertionError):
        env.step({"speaker_0": 3, "listener_0": 0})  # the speaker has 3 words
    with pytest.raises(AssertionError):
        module("simple_reference_v3").parallel_env(local_ratio=1.5)


@pytest.mark.parametrize("variant", ["1v1", "1v2", "2v1"])
@pytest.mark.parametrize("core", ["legacy", "modern"])
def test_guided_tag(variant, core):
    from makrl.mpe import guided_tag_v0

    parallel_api_test(guided_tag_v0.parallel_env(variant=variant, core=core, max_cycles=50), num_cycles=60)
    api_test(guided_tag_v0.env(variant=variant, core=core, max_cycles=50), num_cycles=60)
    env = guided_tag_v0.parallel_env(variant=variant, core=core)
    env.reset(seed=0)
    names = {"legacy": "agent 0", "modern": "adversary_0"}[core]
    assert env.possible_agents[0] == names
    # an agent driven out of the arena ends the episode with the paper's -50
    for _ in range(200):
        obs, rew, term, trunc, _ = env.step({a: 1 for a in env.agents})
        if any(term.values()):
            assert min(rew.values()) <= -50.0 + 1e-9 or any(r < -40 for r in rew.values())
            break
    else:
        raise AssertionError("nobody left the arena in 200 steps of constant pushing")
    assert not env.agents
