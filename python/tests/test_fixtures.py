"""The Python agent recorded in crates/runner/tests/fixtures/ (by the `fixtures` test of
makrl-runner, from the learner types this package wraps): the extension module reads it and
writes it back byte for byte, so a change to a learner's stored encoding, or to the agent
snapshot around it, fails here as it fails `cargo test -p makrl-runner --test fixtures`.

The header's ``makrl_version`` is written anew by ``to_bytes``: a version bump means recording
the fixtures again (see that test's file)."""

import pathlib

from makrl import agents

FIXTURE = (pathlib.Path(__file__).resolve().parents[2]
           / "crates/runner/tests/fixtures/py_agent_mak_td_principled.makrl")


def test_the_recorded_agent_encodes_again_to_its_bytes():
    data = FIXTURE.read_bytes()
    agent = agents.MakTd.from_bytes(data)
    assert (agent.obs_dim, agent.n_actions, agent.preset, agent.seed) == (4, 5, "principled", 7)
    assert agent.to_bytes() == data
    # a usable agent, not only bytes
    assert agent.act([0.1, -0.2, 0.5, -0.5], explore=False) in range(5)
