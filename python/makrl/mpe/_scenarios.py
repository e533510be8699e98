"""mpe2 1.1.1's scenario keyword arguments → makrl-mpe scenario dicts."""

from __future__ import annotations

from typing import Any


#: makrl-mpe's most agents or landmarks of a scenario (``MAX_ENTITIES``): a larger neighbour count
#: could only add zero padding, and is refused.
MAX_NEIGHBOURS = 256


def _neighbours(num_agent_neighbors: Any, num_landmark_neighbors: Any) -> dict:
    """mpe2's partial-observability keywords (its own checks and messages)."""
    assert num_agent_neighbors is None or (
        isinstance(num_agent_neighbors, int) and num_agent_neighbors > 0
    ), "num_agent_neighbors must be a positive integer or None."
    assert num_landmark_neighbors is None or (
        isinstance(num_landmark_neighbors, int) and num_landmark_neighbors > 0
    ), "num_landmark_neighbors must be a positive integer or None."
    for key, value in (("num_agent_neighbors", num_agent_neighbors), ("num_landmark_neighbors", num_landmark_neighbors)):
        if value is not None and value > MAX_NEIGHBOURS:
            raise ValueError(f"{key} = {value}: at most {MAX_NEIGHBOURS} (no scenario has more entities; "
                             "the rest would only be zero padding)")
    out = {}
    if num_agent_neighbors is not None:
        out["num_agent_neighbors"] = int(num_agent_neighbors)
    if num_landmark_neighbors is not None:
        out["num_landmark_neighbors"] = int(num_landmark_neighbors)
    return out


def _ratio(name: str, local_ratio: float) -> float:
    if not 0.0 <= local_ratio <= 1.0:
        raise AssertionError("local_ratio is a proportion. Must be between 0 and 1.")
    return float(local_ratio)


def simple() -> dict:
    return {"name": "simple"}


def simple_spread(N=3, local_ratio=0.5, curriculum=False, terminate_on_success=False,
                  num_agent_neighbors=None, num_landmark_neighbors=None) -> dict:
    return {"name": "simple_spread", "n": int(N), "local_ratio": _ratio("simple_spread_v3", local_ratio),
            "terminate_on_success": bool(terminate_on_success), "curriculum": bool(curriculum),
            **_neighbours(num_agent_neighbors, num_landmark_neighbors)}


def simple_adversary(N=2, num_agent_neighbors=None, num_landmark_neighbors=None) -> dict:
    return {"name": "simple_adversary", "n": int(N), **_neighbours(num_agent_neighbors, num_landmark_neighbors)}


def simple_push() -> dict:
    return {"name": "simple_push"}


def simple_tag(num_good=1, num_adversaries=3, num_obstacles=2, curriculum=False, terminate_on_success=False,
               num_agent_neighbors=None, num_landmark_neighbors=None) -> dict:
    return {"name": "simple_tag", "num_good": int(num_good), "num_adversaries": int(num_adversaries),
            "num_obstacles": int(num_obstacles), "terminate_on_success": bool(terminate_on_success),
            "curriculum": bool(curriculum), **_neighbours(num_agent_neighbors, num_landmark_neighbors)}


def simple_reference(local_ratio=0.5) -> dict:
    return {"name": "simple_reference", "local_ratio": _ratio("simple_reference_v3", local_ratio)}


def simple_speaker_listener() -> dict:
    return {"name": "simple_speaker_listener"}


def simple_crypto() -> dict:
    return {"name": "simple_crypto"}


def simple_world_comm(num_good=2, num_adversaries=4, num_obstacles=1, num_food=2, num_forests=2) -> dict:
    return {"name": "simple_world_comm", "num_good": int(num_good), "num_adversaries": int(num_adversaries),
            "num_obstacles": int(num_obstacles), "num_food": int(num_food), "num_forests": int(num_forests)}


def collect_treasure(num_collectors=6, num_deposits=2, num_treasures=6) -> dict:
    return {"name": "collect_treasure", "num_collectors": int(num_collectors), "num_deposits": int(num_deposits),
            "num_treasures": int(num_treasures)}


def simple_formation(N=4, terminate_on_success=False) -> dict:
    return {"name": "simple_formation", "n": int(N), "terminate_on_success": bool(terminate_on_success)}


def simple_line(N=4, terminate_on_success=False) -> dict:
    return {"name": "simple_line", "n": int(N), "terminate_on_success": bool(terminate_on_success)}


#: mpe2 module name → scenario function.
MODULES = {
    "simple_v3": simple,
    "simple_spread_v3": simple_spread,
    "simple_adversary_v3": simple_adversary,
    "simple_push_v3": simple_push,
    "simple_tag_v3": simple_tag,
    "simple_reference_v3": simple_reference,
    "simple_speaker_listener_v4": simple_speaker_listener,
    "simple_crypto_v3": simple_crypto,
    "simple_world_comm_v3": simple_world_comm,
    "collect_treasure_v1": collect_treasure,
    "simple_formation_v1": simple_formation,
    "simple_line_v1": simple_line,
}
