"""Record reference frames of mpe2 1.1.1's pygame renderer (render_mode="rgb_array").

Each case resets the parallel env with a seed, takes `steps` steps in which agent i plays
discrete action (t + i) % n_i at step t (t from 0), and saves the frame as
tests/golden/frames/<case>.png (700 x 700 RGB). The Rust test replays the same actions and
compares its raster frame with the PNG. Run with a venv holding only mpe2 (which brings
pygame-ce, the renderer mpe2 1.1.1 depends on):

    python3 -m venv target/venv-frames && target/venv-frames/bin/pip install mpe2==1.1.1
    target/venv-frames/bin/python tools/golden/record_frames.py
"""

import argparse
import importlib
import json
import os
import zlib
import struct

import numpy as np

CASES = [
    # (case name, module, kwargs, seed, steps)
    ("simple_spread_N3", "simple_spread_v3", {"N": 3}, 0, 10),
    ("simple_tag_default", "simple_tag_v3", {}, 1, 12),
    ("simple_world_comm_default", "simple_world_comm_v3", {}, 0, 8),
    ("collect_treasure_default", "collect_treasure_v1", {}, 2, 6),
    ("simple_tag_fixed_size", "simple_tag_v3", {"dynamic_rescaling": False}, 1, 12),
]


def write_png(path, rgb):
    """A minimal RGB PNG writer (no extra dependency): filter 0 on every row."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="tests/golden/frames")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    index = {}
    for name, module, kwargs, seed, steps in CASES:
        mod = importlib.import_module(f"mpe2.{module}")
        env = mod.parallel_env(render_mode="rgb_array", **kwargs)
        env.reset(seed=seed)
        agents = list(env.agents)
        for t in range(steps):
            actions = {a: (t + i) % env.action_space(a).n for i, a in enumerate(agents)}
            env.step(actions)
        frame = env.render()
        assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
        write_png(os.path.join(args.out, f"{name}.png"), np.ascontiguousarray(frame))
        index[name] = {"env": module, "env_kwargs": kwargs, "seed": seed, "steps": steps}
        env.close()
    with open(os.path.join(args.out, "frames.json"), "w") as f:
        json.dump(index, f, indent=1, sort_keys=True)
        f.write("\n")


if __name__ == "__main__":
    main()
