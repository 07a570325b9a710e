"""Loads an olx U-Net export into diffusion_policy's ConditionalUnet1D and checks its output.

    olx export-dp --checkpoint runs/policy/checkpoints/latest --out export/dp
    python scripts/check_dp_export.py export/dp

Needs torch, safetensors and diffusion_policy importable (a checkout of
https://github.com/real-stanford/diffusion_policy on PYTHONPATH, or `--dp-root PATH`).
The export holds `unet.safetensors` (ConditionalUnet1D's state_dict names), `unet.json` (its
constructor arguments) and `unet_reference.safetensors` (a batch and olx's prediction on it).
The check builds the class from the arguments, loads the weights with strict=True (every name
and shape must match, none may be missing or left over) and compares the class's output on the
reference batch with olx's. Exit status 0 when they agree to 1e-4.
"""
import argparse
import importlib
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("export_dir")
    ap.add_argument("--dp-root", help="a diffusion_policy checkout to import from")
    ap.add_argument("--tol", type=float, default=1e-4)
    args = ap.parse_args()
    if args.dp_root:
        sys.path.insert(0, args.dp_root)

    import torch
    from safetensors.torch import load_file

    with open(os.path.join(args.export_dir, "unet.json")) as f:
        cfg = json.load(f)
    module, cls = cfg["target"].rsplit(".", 1)
    try:
        Unet = getattr(importlib.import_module(module), cls)
    except ImportError as e:
        sys.exit(f"check_dp_export: cannot import {cfg['target']} ({e}); "
                 "put a diffusion_policy checkout on PYTHONPATH or pass --dp-root")
    net = Unet(**cfg["kwargs"])
    state = load_file(os.path.join(args.export_dir, "unet.safetensors"))
    net.load_state_dict(state, strict=True)
    net.eval()

    ref = load_file(os.path.join(args.export_dir, "unet_reference.safetensors"))
    with torch.no_grad():
        y = net(ref["sample"], ref["timestep"], global_cond=ref["global_cond"])
    err = (y - ref["output"]).abs().max().item()
    n = sum(p.numel() for p in net.parameters())
    print(f"{cfg['target']}: {len(state)} tensors, {n} parameters loaded (strict); "
          f"max |diffusion_policy - olx| on the reference batch = {err:.3e}")
    if not err <= args.tol:
        sys.exit(f"check_dp_export: outputs differ by {err:.3e} > {args.tol}")


if __name__ == "__main__":
    main()
