"""Writes olx-core/tests/data/lerobot_v3/, a tiny LeRobotDataset v3.0 made by LeRobot itself
(`LeRobotDataset.create`, `add_frame`, `save_episode`, images embedded in the Parquet files),
and expected.json with every value written, for olx's import test.

    pip install lerobot   # 0.4.x writes codebase v3.0
    python scripts/make_lerobot_fixture.py [OUT_DIR]
"""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import CODEBASE_VERSION, LeRobotDataset

out = Path(sys.argv[1] if len(sys.argv) > 1 else "olx-core/tests/data/lerobot_v3")
if out.exists():
    shutil.rmtree(out)
features = {
    "observation.state": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "theta"]},
    "observation.environment_state": {"dtype": "float32", "shape": (2,), "names": None},
    "observation.images.top": {"dtype": "image", "shape": (6, 8, 3), "names": ["height", "width", "channels"]},
    "action": {"dtype": "float32", "shape": (2,), "names": ["vx", "vy"]},
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
}
ds = LeRobotDataset.create("olx/fixture", fps=10, features=features, root=out, use_videos=False)
rng = np.random.default_rng(0)
expected = []
for ep, (length, task) in enumerate([(4, "push the block"), (3, "push the block"), (5, "wipe the table")]):
    frames = []
    for t in range(length):
        f = {
            "observation.state": rng.normal(size=3).astype(np.float32),
            "observation.environment_state": rng.normal(size=2).astype(np.float32),
            "observation.images.top": rng.integers(0, 256, size=(6, 8, 3), dtype=np.uint8),
            "action": rng.normal(size=2).astype(np.float32),
            "next.reward": np.array([t == length - 1], dtype=np.float32),
            "task": task,
        }
        ds.add_frame(f)
        frames.append({k: v.tolist() for k, v in f.items() if k != "task"})
    ds.save_episode()
    expected.append({"task": task, "frames": frames})
ds.finalize()
(out / "expected.json").write_text(json.dumps({"codebase_version": CODEBASE_VERSION, "episodes": expected}))
print(f"wrote {out} ({CODEBASE_VERSION})")
