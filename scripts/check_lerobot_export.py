"""Loads a LeRobotDataset v3.0 folder written by `olx export-lerobot` with LeRobot's own
`LeRobotDataset` and checks it against the olx store it came from: the episode and frame
counts, every frame's state, action and images, and a history window through
`delta_timestamps` (what a policy's data loader asks for).

    pip install lerobot zarr   # lerobot 0.4.x reads codebase v3.0
    python scripts/check_lerobot_export.py EXPORT_DIR STORE.zarr
"""

import json
import sys
from pathlib import Path

import numpy as np
import zarr
from lerobot.datasets.lerobot_dataset import LeRobotDataset

export, store = Path(sys.argv[1]), Path(sys.argv[2])
ds = LeRobotDataset("olx/export", root=export)
root = zarr.open(str(store), mode="r")
schema = json.loads((store / ".zattrs").read_text())["olx"]["schema"]
ends = np.asarray(root["meta/episode_ends"])
assert ds.num_episodes == len(ends), (ds.num_episodes, len(ends))
assert ds.num_frames == ends[-1], (ds.num_frames, ends[-1])
low = [k["name"] for k in schema["keys"] if k["kind"] == "low_dim"]
images = [k["name"] for k in schema["keys"] if k["kind"] == "image"]
action = next(k["name"] for k in schema["keys"] if k["kind"] == "action")
state = np.concatenate([np.asarray(root[f"data/{k}"]).reshape(ends[-1], -1) for k in low], axis=1) if low else None
for i in range(ds.num_frames):
    item = ds[i]
    np.testing.assert_array_equal(item["action"].numpy(), np.asarray(root[f"data/{action}"][i]).reshape(-1))
    if state is not None:
        np.testing.assert_array_equal(item["observation.state"].numpy(), state[i])
    for k in images:
        # LeRobot gives images as (C, H, W) floats in [0, 1].
        got = (item[f"observation.images.{k}"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
        np.testing.assert_array_equal(got, np.asarray(root[f"data/{k}"][i]))
fps = ds.fps
windowed = LeRobotDataset(
    "olx/export",
    root=export,
    delta_timestamps={"action": [t / fps for t in range(-1, 7)], **({"observation.state": [-1 / fps, 0.0]} if low else {})},
)
item = windowed[int(ends[0]) - 1]  # the last frame of episode 0: the action window runs past its end
assert item["action"].shape[0] == 8, item["action"].shape
assert bool(item["action_is_pad"][-1]), item["action_is_pad"]
print(f"ok: {ds.num_episodes} episodes, {ds.num_frames} frames, features {sorted(ds.features)}")
