"""Writes olx-core/tests/data/dp_replay_buffer.zarr, a small replay buffer laid out the way
diffusion_policy's ReplayBuffer writes one, for olx-core/tests/dp_import.rs.

    pip install "zarr<3" numcodecs
    python scripts/make_dp_replay_fixture.py

With diffusion_policy importable it uses ReplayBuffer.create_from_path + add_episode itself.
Otherwise it makes the same zarr 2 calls that add_episode makes: a group with `data` and
`meta`, `meta/episode_ends` (int64, uncompressed, grown per episode), and per key an array
created at the first episode (chunks = that episode's shape, Blosc lz4 level 5 without
shuffle, diffusion_policy's default compressor) and resized for each later one.

Three episodes of 5, 7 and 4 steps. Every value follows a formula the Rust test checks:
float keys hold ep * 100 + t + 0.01 * j (j the index within the step), the int64 key holds
ep * 10 + t, the image holds (ep * 50 + t * 7 + j) % 256.
"""
import os
import shutil
import sys

import numcodecs
import numpy as np
import zarr

OUT = os.path.join(os.path.dirname(__file__), "..", "olx-core", "tests", "data",
                   "dp_replay_buffer.zarr")
LENGTHS = [5, 7, 4]


def episode(ep, n):
    def floats(shape, dtype):
        per = int(np.prod(shape))
        t = np.arange(n, dtype=np.float64)[:, None]
        j = np.arange(per, dtype=np.float64)[None, :]
        return (ep * 100 + t + 0.01 * j).reshape((n,) + shape).astype(dtype)

    img_j = np.arange(4 * 4 * 3)[None, :]
    img_t = np.arange(n)[:, None]
    return {
        "action": floats((2,), np.float32),
        "state": floats((5,), np.float32),
        "keypoint": floats((9, 2), np.float32),
        "velocity": floats((2,), np.float64),
        "n_contacts": (ep * 10 + np.arange(n)).astype(np.int64),
        "img": ((ep * 50 + img_t * 7 + img_j) % 256).astype(np.uint8).reshape(n, 4, 4, 3),
    }


def write_like_replay_buffer(path):
    root = zarr.group(store=zarr.DirectoryStore(path))
    data = root.require_group("data", overwrite=False)
    meta = root.require_group("meta", overwrite=False)
    ends = meta.zeros("episode_ends", shape=(0,), dtype=np.int64, compressor=None,
                      overwrite=False)
    compressor = numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.NOSHUFFLE)
    total = 0
    for ep, n in enumerate(LENGTHS):
        new_len = total + n
        for key, value in episode(ep, n).items():
            new_shape = (new_len,) + value.shape[1:]
            if key not in data:
                arr = data.zeros(name=key, shape=new_shape, chunks=value.shape,
                                 dtype=value.dtype, compressor=compressor)
            else:
                arr = data[key]
                arr.resize(new_shape)
            arr[-n:] = value
        ends.resize(ends.shape[0] + 1)
        ends[-1] = new_len
        total = new_len


def main():
    path = os.path.abspath(OUT)
    if os.path.exists(path):
        shutil.rmtree(path)
    try:
        from diffusion_policy.common.replay_buffer import ReplayBuffer
    except ImportError:
        write_like_replay_buffer(path)
        how = "zarr calls of ReplayBuffer.add_episode"
    else:
        buf = ReplayBuffer.create_from_path(path, mode="a")
        for ep, n in enumerate(LENGTHS):
            buf.add_episode(episode(ep, n), compressors="default")
        how = "diffusion_policy's ReplayBuffer"
    root = zarr.open(path, "r")
    print(f"wrote {path} with {how} (zarr {zarr.__version__}): "
          f"episode_ends {root['meta']['episode_ends'][:].tolist()}, "
          f"keys {sorted(root['data'].keys())}")


if __name__ == "__main__":
    sys.exit(main())
