"""PyTorch twin of olx-policy's Diffusion Policy U-Nets, for correctness references and speed.

The modules mirror olx-policy's Rust layers one to one, with the same parameter names and
layouts (Conv1d (out, in, k), ConvTranspose1d (in, out, k), Linear (out, in), packed MHA
in_proj_weight), so a state dict maps onto the Rust VarMap name by name. Tensors follow
PyTorch's (B, C, T) layout inside the U-Net; the public input/output is (B, T, D_a) as in Rust.

Usage (speed benchmark, same numbers as `cargo run --release -p olx-policy --example bench_policy`):
    PYTHON_WITH_TORCH bench/torch_reference.py [--threads 2] [--rounds 3] [--quick]
"""
import argparse
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


class Mish(nn.Module):
    def forward(self, x):
        return F.mish(x)


class Conv1dBlock(nn.Module):
    def __init__(self, cin, cout, k, groups):
        super().__init__()
        self.conv = nn.Conv1d(cin, cout, k, padding=k // 2)
        self.norm = nn.GroupNorm(groups, cout)

    def forward(self, x):
        return F.mish(self.norm(self.conv(x)))


class Downsample(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.conv = nn.Conv1d(c, c, 3, 2, 1)

    def forward(self, x):
        return self.conv(x)


class Upsample(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.conv = nn.ConvTranspose1d(c, c, 4, 2, 1)

    def forward(self, x):
        return self.conv(x)


def step_embedding(t, dim):
    half = dim // 2
    scale = math.log(10000) / (half - 1)
    freqs = torch.exp(torch.arange(half, dtype=torch.float64) * -scale).to(t.device)
    args = t.to(torch.float64)[:, None] * freqs[None, :]
    return torch.cat([args.sin(), args.cos()], dim=-1)


class StepEncoder(nn.Module):
    def __init__(self, dsed):
        super().__init__()
        self.dsed = dsed
        self.lin0 = nn.Linear(dsed, 4 * dsed)
        self.lin1 = nn.Linear(4 * dsed, dsed)

    def forward(self, t, dtype):
        e = step_embedding(t, self.dsed).to(dtype)
        return self.lin1(F.mish(self.lin0(e)))


class FilmResBlock(nn.Module):
    def __init__(self, cin, cout, cond_dim, k, groups, predict_scale=True):
        super().__init__()
        self.block0 = Conv1dBlock(cin, cout, k, groups)
        self.block1 = Conv1dBlock(cout, cout, k, groups)
        self.cond_proj = nn.Linear(cond_dim, 2 * cout if predict_scale else cout)
        self.residual = nn.Conv1d(cin, cout, 1) if cin != cout else None
        self.cout = cout
        self.predict_scale = predict_scale

    def forward(self, x, cond):
        h = self.block0(x)
        e = self.cond_proj(F.mish(cond)).unsqueeze(-1)
        if self.predict_scale:
            h = e[:, : self.cout] * h + e[:, self.cout :]
        else:
            h = h + e
        h = self.block1(h)
        return h + (self.residual(x) if self.residual is not None else x)


def position_table(n, c):
    pe = torch.zeros(n, c, dtype=torch.float64)
    pos = torch.arange(n, dtype=torch.float64)[:, None]
    w = torch.exp(torch.arange(0, c, 2, dtype=torch.float64) * (-math.log(10000.0) / c))
    pe[:, 0::2] = torch.sin(pos * w)
    pe[:, 1::2] = torch.cos(pos * w)
    return pe


class CrossAttention(nn.Module):
    def __init__(self, c, u, heads, dropout):
        super().__init__()
        self.cond_proj = nn.Linear(u, c)
        self.modality_emb = nn.Embedding(2, c)
        self.range_emb = nn.Embedding(3, c)
        self.register_buffer("pos_table", position_table(1000, c).float(), persistent=False)
        self.norm_cond = nn.LayerNorm(c)
        self.norm_query = nn.LayerNorm(c)
        self.attn = nn.MultiheadAttention(c, heads, dropout=dropout, batch_first=True)
        self.norm_ffn = nn.LayerNorm(c)
        self.ffn_in = nn.Linear(c, 4 * c)
        self.ffn_out = nn.Linear(4 * c, c)
        self.drop = nn.Dropout(dropout)

    def forward(self, h, tokens, layout):
        pos, mod, rng, mask = layout
        cond = self.cond_proj(tokens)
        add = self.modality_emb(mod) + self.range_emb(rng) + self.pos_table.to(h.dtype)[pos] * mask[:, None]
        cond = cond + add
        kv = self.norm_cond(cond)
        q = self.norm_query(h)
        h = h + self.attn(q, kv, kv, need_weights=False)[0]
        f = self.drop(F.gelu(self.ffn_in(self.norm_ffn(h))))
        return h + self.drop(self.ffn_out(f))


class AttnResBlock(nn.Module):
    def __init__(self, cin, cout, u, k, groups, heads, dropout):
        super().__init__()
        self.block0 = Conv1dBlock(cin, cout, k, groups)
        self.attn = CrossAttention(cout, u, heads, dropout)
        self.block1 = Conv1dBlock(cout, cout, k, groups)
        self.residual = nn.Conv1d(cin, cout, 1) if cin != cout else None

    def forward(self, x, tokens, layout):
        h = self.block0(x)
        h = self.attn(h.transpose(1, 2), tokens, layout).transpose(1, 2)
        h = self.block1(h)
        return h + (self.residual(x) if self.residual is not None else x)


def token_layout(n_obs, n_short, device):
    pos = [0] + list(range(n_obs)) + list(range(n_obs - n_short, n_obs))
    mod = [0] + [1] * (n_obs + n_short)
    rng = [0] + [1] * n_obs + [2] * n_short
    mask = [0.0] + [1.0] * (n_obs + n_short)
    t = lambda v: torch.tensor(v, device=device)
    return t(pos), t(mod), t(rng), t(mask)


class Stage(nn.Module):
    pass


class Unet(nn.Module):
    """kind = "film" (cond_dim = global dim) or "attn" (cond_dim = token dim)."""

    def __init__(self, da, dims, k, groups, dsed, kind, cond_dim, heads=8, dropout=0.1, n_obs=2, n_short=0):
        super().__init__()
        self.kind = kind
        self.step_encoder = StepEncoder(dsed)
        if kind == "attn":
            self.timestep_to_token = nn.Linear(dsed, dims[0])
            self.global_to_token = nn.Linear(cond_dim, dims[0])
            self.n_obs, self.n_short = n_obs, n_short

        def block(cin, cout):
            if kind == "film":
                return FilmResBlock(cin, cout, dsed + cond_dim, k, groups)
            return AttnResBlock(cin, cout, dims[0], k, groups, heads, dropout)

        all_dims = [da] + list(dims)
        self.down = nn.ModuleList()
        for i in range(len(dims)):
            s = Stage()
            s.res0 = block(all_dims[i], all_dims[i + 1])
            s.res1 = block(all_dims[i + 1], all_dims[i + 1])
            s.downsample = Downsample(all_dims[i + 1]) if i + 1 < len(dims) else None
            self.down.append(s)
        self.mid = nn.ModuleList([block(dims[-1], dims[-1]), block(dims[-1], dims[-1])])
        self.up = nn.ModuleList()
        for i in reversed(range(1, len(dims))):
            s = Stage()
            s.res0 = block(2 * dims[i], dims[i - 1])
            s.res1 = block(dims[i - 1], dims[i - 1])
            s.upsample = Upsample(dims[i - 1])
            self.up.append(s)
        self.final_block = Conv1dBlock(dims[0], dims[0], k, groups)
        self.final_conv = nn.Conv1d(dims[0], da, 1)

    def forward(self, sample, t, cond):
        x = sample.transpose(1, 2)
        T = x.shape[-1]
        step = self.step_encoder(t, sample.dtype)
        if self.kind == "film":
            c = torch.cat([step, cond], dim=-1)
            run = lambda b, x: b(x, c)
        else:
            tokens = torch.cat([self.timestep_to_token(step)[:, None], self.global_to_token(cond)], dim=1)
            layout = token_layout(self.n_obs, self.n_short, sample.device)
            run = lambda b, x: b(x, tokens, layout)
        skips = []
        for s in self.down:
            x = run(s.res1, run(s.res0, x))
            skips.append(x)
            if s.downsample is not None:
                x = s.downsample(x)
        for m in self.mid:
            x = run(m, x)
        for s in self.up:
            skip = skips.pop()
            x = x[..., : skip.shape[-1]]
            x = torch.cat([x, skip], dim=1)
            x = s.upsample(run(s.res1, run(s.res0, x)))
        x = x[..., :T]
        return self.final_conv(self.final_block(x)).transpose(1, 2)


def n_params(m):
    return sum(p.numel() for p in m.parameters())


# ---------------------------------------------------------------------------------------------
# Speed benchmark: the same measurements as olx-policy/examples/bench_policy.rs.

def ddim_alphas():
    # squaredcos_cap_v2 betas (100 steps), as in diffusers.
    f = lambda t: math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2
    betas = [min(1 - f((i + 1) / 100) / f(i / 100), 0.999) for i in range(100)]
    acp, a = [], 1.0
    for b in betas:
        a *= 1 - b
        acp.append(a)
    return acp


def ddim_sample(net, batch, horizon, da, cond, acp):
    x = torch.randn(batch, horizon, da, device=cond.device)
    steps = list(range(90, -1, -10))
    for i, t in enumerate(steps):
        tt = torch.full((batch,), t, dtype=torch.long, device=cond.device)
        eps = net(x, tt, cond)
        a_t = acp[t]
        a_prev = acp[steps[i + 1]] if i + 1 < len(steps) else 1.0
        x0 = ((x - math.sqrt(1 - a_t) * eps) / math.sqrt(a_t)).clamp(-1, 1)
        eps = (x - math.sqrt(a_t) * x0) / math.sqrt(1 - a_t)
        x = math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
    return x


def bench_one(name, dims, da, cond_dim, horizon, rounds, train_batch, device="cpu", bf16=False):
    torch.manual_seed(0)
    dev = torch.device(device)
    net = Unet(da, dims, 5, 8, 128 if dims[0] >= 256 else 64, "film", cond_dim).to(dev)
    # The paper trains with bf16 autocast (olx: train.precision = "bf16"); off, all runs in f32.
    autocast = lambda: torch.autocast(device_type=dev.type, dtype=torch.bfloat16, enabled=bf16)
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    acp = ddim_alphas()
    res = {}

    def train_step():
        x0 = torch.randn(train_batch, horizon, da, device=dev)
        cond = torch.randn(train_batch, cond_dim, device=dev)
        noise = torch.randn_like(x0)
        t = torch.randint(0, 100, (train_batch,))
        a = torch.tensor([acp[i] for i in t], device=dev)[:, None, None]
        noisy = a.sqrt() * x0 + (1 - a).sqrt() * noise
        with autocast():
            loss = F.mse_loss(net(noisy, t.to(dev), cond).float(), noise)
        opt.zero_grad()
        loss.backward()
        opt.step()

    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)

    def timed(fn, n):
        fn()  # warm-up
        sync()
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            sync()
            ts.append(time.perf_counter() - t0)
        return sorted(ts)[len(ts) // 2]

    net.train()
    res["train"] = timed(train_step, rounds)
    net.eval()
    with torch.no_grad(), autocast():
        for b in (1, 50):
            cond = torch.randn(b, cond_dim, device=dev)
            res[f"ddim{b}"] = timed(lambda: ddim_sample(net, b, horizon, da, cond, acp), rounds)
    print(
        f"{name}: params {n_params(net)}  train step (batch {train_batch}) {res['train']*1e3:.1f} ms  "
        f"DDIM-10 batch 1 {res['ddim1']*1e3:.1f} ms  batch 50 {res['ddim50']*1e3:.1f} ms",
        flush=True,
    )
    print(f"RESULT {name.split()[0]} {res['train']*1e3:.3f} {res['ddim1']*1e3:.3f} {res['ddim50']*1e3:.3f}", flush=True)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="laptop U-Net only")
    p.add_argument("--device", default="cpu", help='"cpu" or "cuda:<N>"')
    p.add_argument("--bf16", action="store_true", help="bf16 autocast, as the paper trains")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {a.device}, "
          f"{'bf16 autocast' if a.bf16 else 'f32'}")
    bench_one("laptop [64,128,256]", [64, 128, 256], 2, 20, 16, a.rounds, 64, a.device, a.bf16)
    if not a.quick:
        bench_one("paper [256,512,1024]", [256, 512, 1024], 10, 132, 16, a.rounds, 64, a.device, a.bf16)


if __name__ == "__main__":
    main()
