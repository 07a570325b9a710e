"""Reads an olx rollout recording with rerun's own reader and checks what it holds.

    olx expert --task pusht-m --seeds 0,1 --rerun logs/pusht.rrd   # olx built with --features rerun
    python scripts/check_rerun_log.py logs/pusht.rrd --episodes 2

Needs rerun-sdk (`pip install rerun-sdk==0.36.3`, the version of olx's rerun crate). The check
opens the file with `rerun.experimental.RrdReader`, counts the rows of every entity and, for
each episode (an entity with an `outcome`), checks that it logged its proprioception at every
observation, one action per step (one fewer), a camera image and end-effector position per
observation where it has them, a state when there is one, and one outcome. It prints a line
per episode and exits 0 when every episode passes (and, with --episodes, when there are that
many).
"""
import argparse
import collections
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd")
    ap.add_argument("--episodes", type=int, help="the number of episodes expected")
    args = ap.parse_args()

    import rerun as rr

    rows = collections.Counter()
    static = set()
    for chunk in rr.experimental.RrdReader(args.rrd).stream():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.is_static:
            static.add(chunk.entity_path)

    episodes = sorted(p[: -len("/outcome")] for p in rows if p.endswith("/outcome"))
    failures = []
    for ep in episodes:
        sub = {p[len(ep) + 1:]: n for p, n in rows.items() if p.startswith(ep + "/")}
        n_obs = sub.get("proprio", 0)
        problems = []
        if n_obs < 1:
            problems.append("no proprio rows")
        if sub.get("action", 0) != n_obs - 1:
            problems.append(f"{sub.get('action', 0)} actions for {n_obs} observations")
        if sub.get("outcome") != 1:
            problems.append(f"{sub.get('outcome')} outcome rows")
        for key, n in sub.items():
            if key.startswith(("camera/", "ee/")) and n != n_obs:
                problems.append(f"{key}: {n} rows for {n_obs} observations")
            if key.startswith("ee_trace/") and (n != 1 or f"{ep}/{key}" not in static):
                problems.append(f"{key} is not one static line")
        cameras = sorted(k for k in sub if k.startswith("camera/"))
        tools = sorted(k for k in sub if k.startswith("ee/"))
        print(
            f"{ep}: {n_obs} observations, {sub.get('action', 0)} actions, "
            f"{len(cameras)} cameras, {len(tools)} end effectors, "
            f"{sub.get('state', 0)} state changes: {'ok' if not problems else '; '.join(problems)}"
        )
        if problems:
            failures.append(ep)
    if args.episodes is not None and len(episodes) != args.episodes:
        sys.exit(f"check_rerun_log: {len(episodes)} episodes, expected {args.episodes}")
    if not episodes:
        sys.exit("check_rerun_log: no episodes (no <episode>/outcome entity)")
    if failures:
        sys.exit(f"check_rerun_log: {len(failures)} of {len(episodes)} episodes failed")
    print(f"ok: {len(episodes)} episodes")


if __name__ == "__main__":
    main()
