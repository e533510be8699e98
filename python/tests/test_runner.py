"""makrl.run and makrl.evaluate: the runner from Python."""

import json
import pathlib

import pytest

import makrl

ROOT = pathlib.Path(__file__).resolve().parents[2]
SIMPLE = ROOT / "configs" / "mpe2_simple.toml"


def test_run_returns_the_results_it_writes_and_resumes(tmp_path):
    first = makrl.run(SIMPLE, out=tmp_path / "a", jobs=2, quick=True, save_agents=True)
    # the quick form: 2 repeats of every algorithm
    assert len(first.results) == 2 * len(first.algorithms) and first.computed == len(first.results)
    def key(r):
        return (r["algorithm"], r["repeat"])

    on_disk = [json.loads(p.read_text()) for p in (tmp_path / "a").glob("mpe2_simple/*/repeat_*.json")]
    assert sorted(first.results, key=key) == sorted(on_disk, key=key)
    assert "| dqn |" in first.summary
    # resumed: nothing computed, the same results; another thread count: the same results
    again = makrl.run(SIMPLE, out=tmp_path / "a", jobs=1, quick=True)
    assert again.computed == 0 and again.results == first.results
    # asking for agents of resumed repeats says that none were saved
    with pytest.warns(UserWarning, match=rf"{len(first.results)} repeats were resumed .*, so no agents were saved for them"):
        makrl.run(SIMPLE, out=tmp_path / "a", jobs=1, quick=True, save_agents=True)
    other = makrl.run(SIMPLE, out=tmp_path / "b", jobs=1, quick=True)
    assert other.results == first.results
    rewards = first.test_reward_per_step("dqn")
    assert len(rewards) == 2 and all(r < 0 for r in rewards)
    with pytest.raises(KeyError, match="no algorithm 'nope'"):
        first.of("nope")


def test_evaluate_reproduces_the_last_learning_curve_point(tmp_path):
    # mpe2_simple.toml with a learning curve
    curve = tmp_path / "curve.toml"
    curve.write_text(SIMPLE.read_text().replace("[protocol]", "[protocol]\neval_every = 2", 1))
    result = makrl.run(curve, out=tmp_path, jobs=2, quick=True, save_agents=True)
    for r in result.of("mak-td-principled") + result.of("dqn"):
        agents = tmp_path / "curve" / r["algorithm"] / f"repeat_{r['repeat']:03}.agents"
        header = json.loads(agents.read_bytes().split(b"\n")[1])
        meta = header["meta"]
        last = r["evaluations"][-1]
        episodes = 2  # the quick form's eval_episodes (Scenario::quick caps it at 2)
        ev = makrl.evaluate(curve, agents, episodes=episodes, seed=meta["evaluation_seed"], quick=True)
        assert ev["agents"]["train_episodes"] == last["train_episodes"]
        mean = [sum(e["returns"][i] / episodes for e in ev["episodes"]) for i in range(len(last["returns"]))]
        assert mean == last["returns"], (r["algorithm"], mean, last["returns"])
        assert len(ev["per_agent"]) == len(last["returns"])


def test_bad_input_raises_typed_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SIMPLE.read_text().replace("[protocol]", "[protocol]\nno_such_key = 1", 1))
    with pytest.raises(ValueError, match="bad.toml"):
        makrl.run(bad, out=tmp_path / "out", jobs=1)
    with pytest.raises(ValueError, match="jobs"):
        makrl.run(SIMPLE, out=tmp_path / "out", jobs=0)
    with pytest.raises(ValueError, match="jobs"):
        makrl.run(SIMPLE, out=tmp_path / "out", jobs=10**6)
    # checkpoints are of saved agents: asked for alone they would silently not be written
    with pytest.raises(ValueError, match="save_agents"):
        makrl.run(SIMPLE, out=tmp_path / "out", jobs=1, quick=True, save_every=2)
    assert not (tmp_path / "out").exists(), "refused before any work"
    with pytest.raises(OSError):
        makrl.evaluate(SIMPLE, tmp_path / "missing.agents")


def test_a_damaged_result_is_refused_not_resumed(tmp_path):
    makrl.run(SIMPLE, out=tmp_path, jobs=1, quick=True)
    path = next((tmp_path / "mpe2_simple").glob("*/repeat_000.json"))
    result = json.loads(path.read_text())
    result["test"] = result["test"][:1]  # episodes cut short: the protocol says otherwise
    path.write_text(json.dumps(result))
    with pytest.raises(ValueError, match=r"repeat_000\.json"):
        makrl.run(SIMPLE, out=tmp_path, jobs=1, quick=True)
