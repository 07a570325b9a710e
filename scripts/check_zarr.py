#!/usr/bin/env python3
"""Open an olx episode store with Python zarr 2.x and print what a diffusion_policy user sees.

Usage: python scripts/check_zarr.py <store.zarr>

Needs `pip install "zarr<3" numcodecs`. Prints the olx schema, every array (shape, dtype, chunks,
compressor), the episode ends and the first episode record, and checks the store the way
diffusion_policy's ReplayBuffer does (every data array has episode_ends[-1] rows). Exits 1 if a
check fails. Not used by the Rust test suite.
"""

import json
import os
import sys

import numpy as np
import zarr


def main(path: str) -> int:
    root = zarr.open(path, mode="r")
    olx = root.attrs.get("olx")
    if olx is None:
        print("not an olx store: no 'olx' entry in .zattrs")
        return 1
    print(f"format {olx['format']} v{olx['version']}")
    for key in olx["schema"]["keys"]:
        print(f"  key {key['name']:<16} {key['kind']:<10} per-step shape {tuple(key['shape'])}")

    ends = root["meta"]["episode_ends"][:]
    n_steps = int(ends[-1]) if len(ends) else 0
    print(f"meta/episode_ends {ends.dtype} {ends.shape}: {ends.tolist()[:10]}"
          f"{' ...' if len(ends) > 10 else ''}")

    ok = True
    for name, arr in root["data"].arrays():
        comp = arr.compressor.get_config() if arr.compressor is not None else None
        print(f"data/{name:<12} shape {arr.shape} dtype {arr.dtype} chunks {arr.chunks} "
              f"compressor {comp}")
        if arr.shape[0] != n_steps:
            print(f"  ! {arr.shape[0]} rows, episode_ends[-1] = {n_steps} "
                  "(uncommitted rows after a crash? EpisodeStore::repair trims them)")
            ok = False
        rows = arr[:n_steps]
        if rows.dtype.kind == "f" and not np.all(np.isfinite(rows)):
            print("  ! non-finite values")
            ok = False
        if n_steps:
            flat = rows.reshape(n_steps, -1)
            print(f"  first row {flat[0][:6].tolist()}  last row {flat[-1][:6].tolist()}")

    records = []
    for i in range(len(ends)):
        with open(os.path.join(path, "meta", "episodes", f"{i:06d}.json")) as f:
            records.append(json.load(f))
    for i, rec in enumerate(records):
        start = 0 if i == 0 else int(ends[i - 1])
        if (rec["start"], rec["end"], rec["length"]) != (start, int(ends[i]), int(ends[i]) - start):
            print(f"  ! episode record {i} disagrees with episode_ends")
            ok = False
    if records:
        print("episode 0 record:", json.dumps(records[0], sort_keys=True))
        print(f"successes {sum(r['success'] for r in records)}/{len(records)}")
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
