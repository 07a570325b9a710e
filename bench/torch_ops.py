"""PyTorch twin of `cargo run --release -p olx-policy --example bench_ops`: the same ops at the same
shapes, forward + backward through sum(op(x) * w), median of --rounds after one warm-up.

Prints one `RESULT <op>|<shape>|<ms>` line per row for bench_ops to merge.
    PYTHON_WITH_TORCH bench/torch_ops.py [--threads 2] [--rounds 20] [--quick]
"""
import argparse
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

BATCH = 64


def timed(f, x, rounds):
    w = torch.randn_like(f(x))
    ts = []
    for r in range(rounds + 1):
        t0 = time.perf_counter()
        x.grad = None
        (f(x) * w).sum().backward()
        if r > 0:
            ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


def leaf(*shape):
    return (torch.randn(*shape) * 2.0).requires_grad_(True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    levels = [(64, 16), (128, 8), (256, 4)]
    if not a.quick:
        levels += [(256, 16), (512, 8), (1024, 4)]
    for c, t in levels:
        shape = f"C={c} T={t}"
        conv = nn.Conv1d(c, c, 5, padding=2)
        norm = nn.GroupNorm(8, c)
        x = leaf(BATCH, c, t)
        print(f"RESULT conv1d k5|{shape}|{timed(conv, x, a.rounds)}")
        print(f"RESULT group_norm 8|{shape}|{timed(norm, x, a.rounds)}")
        cols = leaf(BATCH * t, 5 * c)
        wm = (torch.randn(5 * c, c) * 0.05).requires_grad_(True)
        print(f"RESULT matmul (conv's)|{shape}|{timed(lambda v: v @ wm, cols, a.rounds)}")
        print(f"RESULT mish|{shape}|{timed(F.mish, x, a.rounds)}")
        wide = leaf(BATCH, 4 * c, t)
        print(f"RESULT gelu|C={4 * c} T={t}|{timed(F.gelu, wide, a.rounds)}")
    # One optimizer step and one EMA update (diffusion_policy's EMAModel: mul_, add_ per
    # parameter), over the U-Nets' parameter counts in 64 Ki- and 1 Mi-element tensors.
    sizes = [("laptop", 4_159_874, 64 * 1024)]
    if not a.quick:
        sizes.append(("paper", 64_887_690, 1024 * 1024))
    for name, n_params, chunk in sizes:
        params = []
        left = n_params
        while left > 0:
            n = min(left, chunk)
            params.append((torch.randn(n) * 0.1).requires_grad_(True))
            left -= n
        for p in params:
            p.grad = torch.randn_like(p)
        opt = torch.optim.AdamW(params, lr=1e-4, betas=(0.95, 0.999), eps=1e-8, weight_decay=1e-6)
        ema = [p.detach().clone() for p in params]
        decay = 0.9
        ts = []
        for r in range(a.rounds + 1):
            t0 = time.perf_counter()
            opt.step()
            with torch.no_grad():
                for e, p in zip(ema, params):
                    e.mul_(decay)
                    e.add_(p.data, alpha=1 - decay)
            if r > 0:
                ts.append((time.perf_counter() - t0) * 1e3)
        print(f"RESULT adamw + ema|{name} {n_params}|{statistics.median(ts)}")


if __name__ == "__main__":
    main()
