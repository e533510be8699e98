"""makrl.agents: MAK-TD learns CartPole-v1 (python/examples/cartpole_mak_td.py; 150 training
episodes, chosen on seed 0, checked here on seeds 1-3), and every learner keeps the interface."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from conftest import load_example

from makrl.agents import Dqn, MakSr, MakTd


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_mak_td_beats_random_on_cartpole(seed):
    greedy, random = load_example("cartpole_mak_td").train_and_evaluate(episodes=150, seed=seed)
    # measured: 95 / 59 / 142 greedy steps against 22 / 23 / 26 for the random policy
    assert greedy >= 2.0 * random, (greedy, random)


@pytest.mark.parametrize("cls", [MakTd, MakSr, Dqn])
def test_interface_and_determinism(cls):
    env = gym.make("CartPole-v1")

    def episode_actions(seed):
        agent = cls.for_spaces(env.observation_space, env.action_space, seed=seed)
        obs, _ = env.reset(seed=0)
        chosen = []
        for _ in range(30):
            a = agent.act(obs)
            assert 0 <= a < 2
            nxt, r, term, trunc, _ = env.step(a)
            agent.learn(obs, a, r, nxt, term, trunc)
            chosen.append(a)
            obs = nxt
            if term or trunc:
                obs, _ = env.reset()
        assert agent.act(obs, explore=False) in (0, 1)
        return chosen

    assert episode_actions(4) == episode_actions(4)
    agent = cls(obs_dim=4, n_actions=2)
    with pytest.raises(ValueError):
        agent.act(np.zeros(3))
    with pytest.raises(ValueError):
        agent.learn(np.zeros(4), 2, 0.0, np.zeros(4), False, False)
    with pytest.raises(ValueError):
        cls(obs_dim=4, n_actions=2, preset="no-such-preset")
    # non-finite or f32-overflowing inputs are refused and leave the agent's state as it was
    before = pickle.dumps(agent)
    with pytest.raises(ValueError):
        agent.act(np.full(4, np.nan))
    with pytest.raises(ValueError):
        agent.learn(np.zeros(4), 1, np.nan, np.zeros(4), False, False)
    if cls is Dqn:
        with pytest.raises(ValueError):
            agent.learn(np.zeros(4), 1, 1e39, np.zeros(4), False, False)
    assert pickle.dumps(agent) == before


@pytest.mark.parametrize("cls", [MakTd, MakSr])
def test_faithful_preset_is_refused_with_the_reason(cls):
    # the paper's action rule simulates every action in the environment, which an agent in
    # the user's own loop cannot do
    with pytest.raises(ValueError, match="lookahead"):
        cls(obs_dim=4, n_actions=2, preset="faithful")


def _run(agent, env, steps, seed):
    """``steps`` steps of acting and learning from ``env.reset(seed=seed)``: the actions and
    the reported TD errors."""
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        a = agent.act(obs)
        nxt, r, term, trunc, _ = env.step(a)
        out.append((a, agent.learn(obs, a, r, nxt, term, trunc)))
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
    out.append(agent.act(obs, explore=False))
    return out


@pytest.mark.parametrize("cls,preset", [(MakTd, "principled"), (MakTd, "principled-lstd"), (MakSr, "principled"),
                                        (MakSr, "principled-kalman"), (MakTd, "principled-fourier"),
                                        (MakSr, "principled-fourier"), (MakTd, "principled-torso"),
                                        (MakSr, "principled-torso"), (Dqn, "paper-lineage")])
def test_save_load_acts_and_learns_identically(cls, preset, tmp_path):
    import copy
    import pickle

    from makrl import agents

    env = gym.make("CartPole-v1")
    agent = cls(obs_dim=4, n_actions=2, preset=preset, seed=7)
    # past DQN's paper-lineage warm-up of 1280 transitions, so that its networks, targets and
    # Adam moments have moved before the save
    _run(agent, env, 1400, seed=1)
    path = tmp_path / "agent.makrl"
    agent.save(path)
    assert path.read_bytes().startswith(b"makrl-snapshot 1\n{\"kind\":\"makrl-py/agent\"")
    loaded = agents.load(path)
    assert type(loaded) is cls and loaded.preset == preset and loaded.seed == 7
    assert cls.load(path).to_bytes() == agent.to_bytes()
    clone = pickle.loads(pickle.dumps(agent))
    deep = copy.deepcopy(agent)
    # the original and every copy continue alike: actions, TD errors, final state bytes
    runs = [_run(a, env, 200, seed=2) for a in (agent, loaded, clone, deep)]
    assert all(r == runs[0] for r in runs[1:])
    assert any(td is not None for _, td in runs[0][:-1])
    assert len({a.to_bytes() for a in (agent, loaded, clone, deep)}) == 1
    # a fresh agent of the same settings has not learned the same
    assert _run(cls(obs_dim=4, n_actions=2, preset=preset, seed=7), env, 200, seed=2) != runs[0]


def test_damaged_and_foreign_snapshots_raise_value_error(tmp_path):
    from makrl import agents

    agent = MakTd(obs_dim=4, n_actions=2)
    data = agent.to_bytes()
    path = tmp_path / "a.makrl"
    for bad, fragment in [(data[:-5], "truncated"), (data[:-1] + bytes([data[-1] ^ 1]), "checksum"),
                          (b"not a snapshot\n", "not a makrl snapshot"),
                          (data.replace(b"makrl-py/agent", b"makrl-py/other", 1), "checksum")]:
        path.write_bytes(bad)
        with pytest.raises(ValueError, match=fragment) as e:
            agents.load(path)
        assert str(path) in str(e.value)
    with pytest.raises(ValueError, match="holds a MakTd agent, not Dqn"):
        Dqn.from_bytes(data)


class Tagged(MakTd):
    """A user's subclass (at module level, as pickle needs)."""


def test_subclasses_save_load_and_pickle_with_their_own_fields(tmp_path):
    import pickle

    agent = Tagged(obs_dim=4, n_actions=2, seed=3)
    agent.note = "kept"
    agent.save(tmp_path / "t.makrl")
    loaded = Tagged.load(tmp_path / "t.makrl")
    assert type(loaded) is Tagged and loaded.to_bytes() == agent.to_bytes()
    clone = pickle.loads(pickle.dumps(agent))
    assert type(clone) is Tagged and clone.note == "kept" and clone.to_bytes() == agent.to_bytes()


def _resealed(data: bytes, body: bytes) -> bytes:
    """A snapshot with another body and a valid checksum (what a crafted file looks like)."""
    magic, header, _, _ = data.split(b"\n", 3)
    h = 0xCBF29CE484222325
    for byte in header + b"\n" + body:
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return b"\n".join([magic, header, b"fnv1a64 %016x" % h]) + b"\n" + body


@pytest.mark.parametrize("cls", [MakTd, MakSr, Dqn])
def test_crafted_snapshots_with_a_valid_checksum_are_validated(cls):
    """A NaN written over each of the body's first 40 float64 values, or a float list cut short,
    with the checksum recomputed: the agent is refused with a ValueError naming the field, or
    (for the few scratch values the format leaves unchecked) it loads and acts, learns and
    reloads without a NaN in its outputs. Never a panic."""
    agent = cls(obs_dim=4, n_actions=2, seed=3)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=4)
    for _ in range(30):
        a = agent.act(obs)
        nxt = rng.normal(size=4)
        agent.learn(obs, a, float(rng.normal()), nxt, False, False)
        obs = nxt
    data = agent.to_bytes()
    body = data.split(b"\n", 3)[3]
    floats = [i for i in range(len(body) - 9) if body[i] == 0xFB][:40]
    assert len(floats) >= 20
    refused = 0
    for i in floats:
        bad = body[:i + 1] + np.float64(np.nan).tobytes()[::-1] + body[i + 9:]
        try:
            loaded = cls.from_bytes(_resealed(data, bad))
        except ValueError as e:
            assert ": " in str(e) and "panicked" not in str(e)
            refused += 1
            continue
        a = loaded.act(obs)
        assert 0 <= a < 2
        err = loaded.learn(obs, a, 0.5, obs, False, False)
        assert err is None or np.isfinite(err)
        cls.from_bytes(loaded.to_bytes())
    assert refused >= len(floats) - 4, f"{refused} of {len(floats)} NaN edits refused"
