"""The policy of SPEC §5 in plain PyTorch: the baseline of the policy benchmark.

The same architecture as fovea-policy, layer for layer (the parameter counts printed by both
must match): a gaze UNet with a ResNet18 (BatchNorm) encoder, a GroupNorm ResNet18 image
encoder, the state projection and condition, and the AdaLN-Zero DiT denoiser trained by flow
matching. One training step = forward + backward + gradient clip 1.0 + AdamW, as fovea's.

    python bench/policy_torch.py --preset cpu --policy-variant crop+8obs --batch-size 16 --steps 5

prints one JSON line: parameters, median step time, peak RSS (or CUDA peak), inference latency.
"""

import argparse
import json
import math
import resource
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

PRESETS = {
    "paper": dict(image=(240, 320), crop=(228, 304), gaze_in=(48, 64), fovea=(48, 64), down=(53, 71),
                  unet_w=64, unet_dec=[256, 128, 64, 32, 16], enc_w=64, feat=512, d=512, layers=6,
                  heads=8, mlp=2048, temb=128, batch=64),
    "cpu": dict(image=(120, 160), crop=(114, 152), gaze_in=(24, 32), fovea=(24, 32), down=(26, 35),
                unet_w=16, unet_dec=[64, 32, 16, 8, 8], enc_w=32, feat=256, d=256, layers=4, heads=4,
                mlp=1024, temb=128, batch=16),
}
MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def norm(kind, c):
    return nn.BatchNorm2d(c) if kind == "bn" else nn.GroupNorm(max(1, c // 16), c)


class Block(nn.Module):
    def __init__(self, kind, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = norm(kind, cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = norm(kind, cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), norm(kind, cout))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (self.down(x) if self.down is not None else x))


class ResNet18(nn.Module):
    def __init__(self, kind, w):
        super().__init__()
        self.conv1 = nn.Conv2d(3, w, 7, 2, 3, bias=False)
        self.bn1 = norm(kind, w)
        layers, cin = [], w
        for i, m in enumerate([1, 2, 4, 8]):
            s = 1 if i == 0 else 2
            layers.append(nn.Sequential(Block(kind, cin, w * m, s), Block(kind, w * m, w * m, 1)))
            cin = w * m
        self.layers = nn.ModuleList(layers)
        self.out = 8 * w

    def features(self, x):
        stem = F.relu(self.bn1(self.conv1(x)))
        maps = [stem]
        h = F.max_pool2d(stem, 3, 2, 1)
        for l in self.layers:
            h = l(h)
            maps.append(h)
        return maps


def cbr(cin, cout):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU())


class Unet(nn.Module):
    def __init__(self, w, dec):
        super().__init__()
        self.encoder = ResNet18("bn", w)
        skips = [4 * w, 2 * w, w, w, 0]
        cin, blocks = 8 * w, []
        for cout, skip in zip(dec, skips):
            blocks.append(nn.Sequential(cbr(cin + skip, cout), cbr(cout, cout)))
            cin = cout
        self.blocks = nn.ModuleList(blocks)
        self.head = nn.Conv2d(cin, 1, 3, 1, 1)

    def forward(self, x):
        maps = self.encoder.features(x)
        y = maps.pop()
        for i, b in enumerate(self.blocks):
            skip = maps.pop() if i < 4 else None
            size = skip.shape[2:] if skip is not None else x.shape[2:]
            y = F.interpolate(y, size=tuple(size), mode="nearest")
            if skip is not None:
                y = torch.cat([y, skip], 1)
            y = b(y)
        return self.head(y)


def rms(x):
    return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + 1e-6)


def rope(x):  # (B, H, K, D)
    k, d = x.shape[-2], x.shape[-1]
    inv = 10000.0 ** (-torch.arange(0, d, 2, dtype=torch.float32, device=x.device) / d)
    ang = torch.arange(k, dtype=torch.float32, device=x.device)[:, None] * inv[None]  # (K, D/2)
    cos, sin = ang.cos(), ang.sin()
    x1, x2 = x[..., 0::2], x[..., 1::2]
    return torch.stack([x1 * cos - x2 * sin, x1 * sin + x2 * cos], -1).flatten(-2)


class DiT(nn.Module):
    def __init__(self, d, heads, mlp):
        super().__init__()
        self.heads = heads
        self.qkv, self.proj = nn.Linear(d, 3 * d), nn.Linear(d, d)
        self.fc1, self.fc2 = nn.Linear(d, mlp), nn.Linear(mlp, d)
        self.mod = nn.Linear(d, 6 * d)
        nn.init.zeros_(self.mod.weight)
        nn.init.zeros_(self.mod.bias)

    def forward(self, x, c):
        b, k, d = x.shape
        m = self.mod(F.silu(c)).chunk(6, -1)
        h = rms(x) * (1 + m[1][:, None]) + m[0][:, None]
        q, kk, v = self.qkv(h).view(b, k, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        a = F.scaled_dot_product_attention(rope(q), rope(kk), v)
        x = x + m[2][:, None] * self.proj(a.transpose(1, 2).reshape(b, k, d))
        h = rms(x) * (1 + m[4][:, None]) + m[3][:, None]
        return x + m[5][:, None] * self.fc2(F.gelu(self.fc1(h)))


def crop_at(img, centre, size):
    b, c, h, w = img.shape
    ch, cw = size
    theta = torch.zeros(b, 2, 3, device=img.device)
    theta[:, 0, 0], theta[:, 1, 1] = cw / w, ch / h
    theta[:, :, 2] = centre
    grid = F.affine_grid(theta, [b, c, ch, cw], align_corners=False)
    return F.grid_sample(img, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


def spatial_softmax(hm):
    b, _, h, w = hm.shape
    p = hm.view(b, h * w).softmax(-1).view(b, h, w)
    xs = (torch.arange(w, device=hm.device) * 2 + 1) / w - 1
    ys = (torch.arange(h, device=hm.device) * 2 + 1) / h - 1
    return torch.stack([(p.sum(1) * xs).sum(1), (p.sum(2) * ys).sum(1)], 1)


def time_embedding(t, dim, scale):
    half = dim // 2
    f = torch.exp(torch.arange(half, device=t.device) * (-math.log(10000.0) / (half - 1)))
    a = (t * scale)[:, None] * f[None]
    return torch.cat([a.sin(), a.cos()], 1)


class Policy(nn.Module):
    def __init__(self, p, image, history, head="linear", time_scale=1.0):
        super().__init__()
        self.p, self.image, self.history = p, image, history
        self.head, self.time_scale = head, time_scale
        self.unet = Unet(p["unet_w"], p["unet_dec"]) if image == "fovea" else None
        self.encoder = ResNet18("gn", p["enc_w"])
        g = 2 if image == "fovea" else 0
        d = p["d"]
        self.feature = nn.Linear(self.encoder.out, p["feat"])
        self.state_proj = nn.Linear(21, 21)
        self.cond = nn.Linear(history * (p["feat"] + g + 21), d)
        self.t1, self.t2 = nn.Linear(p["temb"], d), nn.Linear(d, d)
        self.action_in = nn.Linear(21, d)
        self.blocks = nn.ModuleList([DiT(d, p["heads"], p["mlp"]) for _ in range(p["layers"])])
        # The paper's head is one Linear (default initialisation); "final-adaln" is DiT's
        # final layer (zero-initialised modulation and output), fovea's first head.
        self.action_out = nn.Linear(d, 21)
        self.final_mod = nn.Linear(d, 2 * d) if head == "final-adaln" else None
        if self.final_mod is not None:
            for l in (self.final_mod, self.action_out):
                nn.init.zeros_(l.weight)
                nn.init.zeros_(l.bias)

    def encode(self, images, states, top, left):
        p = self.p
        b, t, h, w, _ = images.shape
        whole = images.reshape(b * t, h, w, 3).permute(0, 3, 1, 2).float() / 255.0
        whole = (whole - MEAN.to(whole.device)) / STD.to(whole.device)
        ch, cw = p["crop"]
        x = whole[:, :, top:top + ch, left:left + cw]
        gaze = None
        if self.image == "full":
            inp = x
        elif self.image == "fovea":
            logits = self.unet(F.interpolate(x, size=p["gaze_in"], mode="bilinear", align_corners=False))
            gaze = spatial_softmax(logits)
            inp = crop_at(x, gaze.detach(), p["fovea"])
        else:
            (dh, dw), (fh, fw) = p["down"], p["fovea"]
            small = F.interpolate(whole, size=p["down"], mode="bilinear", align_corners=False)
            inp = small[:, :, (dh - fh) // 2:(dh - fh) // 2 + fh, (dw - fw) // 2:(dw - fw) // 2 + fw]
        pooled = self.encoder.features(inp)[-1].mean((2, 3))
        feat = F.dropout(F.gelu(self.feature(pooled)), 0.1, self.training)
        if gaze is not None:
            feat = torch.cat([feat, gaze], 1)
        s = F.dropout(F.gelu(self.state_proj(states.reshape(b * t, 21))), 0.3, self.training)
        return self.cond(torch.cat([feat, s], 1).reshape(b, -1)), gaze

    def velocity(self, x, t, cond):
        c = self.t2(F.mish(self.t1(time_embedding(t, self.p["temb"], self.time_scale)))) + cond
        h = self.action_in(x)
        for blk in self.blocks:
            h = blk(h, c)
        if self.final_mod is not None:
            m = self.final_mod(F.silu(c)).chunk(2, -1)
            h = rms(h) * (1 + m[1][:, None]) + m[0][:, None]
        return self.action_out(h)

    def loss(self, images, states, gaze_label, actions, top, left):
        cond, gaze = self.encode(images, states, top, left)
        noise = torch.randn_like(actions)
        t = torch.rand(actions.shape[0], device=actions.device)
        xt = t[:, None, None] * actions + (1 - t[:, None, None]) * noise
        loss = F.mse_loss(self.velocity(xt, t, cond), actions - noise)
        if gaze is not None:
            loss = loss + F.mse_loss(gaze, gaze_label.reshape(-1, 2))
        return loss

    @torch.no_grad()
    def act(self, images, states, steps=6):
        p = self.p
        h, w = p["image"]
        ch, cw = p["crop"]
        cond, _ = self.encode(images, states, (h - ch) // 2, (w - cw) // 2)
        x = torch.randn(images.shape[0], 16, 21, device=images.device)
        for k in range(steps):
            t = torch.full((images.shape[0],), k / steps, device=images.device)
            x = x + self.velocity(x, t, cond) / steps
        return x


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu", choices=PRESETS)
    ap.add_argument("--policy-variant", "--variant", dest="variant", default="crop+8obs")
    ap.add_argument("--batch-size", type=int)
    ap.add_argument("--steps", type=int, default=5, help="measured steps (after 1 warm-up)")
    ap.add_argument("--inference", action="store_true", help="also time act() at batch 1 and 10")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--head", default="linear", choices=["linear", "final-adaln"])
    ap.add_argument("--time-scale", type=float, default=1.0)
    a = ap.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    dev = torch.device("cuda" if a.device == "auto" and torch.cuda.is_available() else
                       ("cpu" if a.device in ("auto", "cpu") else a.device))
    p = PRESETS[a.preset]
    name = a.variant
    image, hist = ("fovea", name[5:]) if name.startswith("crop+") else \
        (("down", name[11:]) if name.startswith("downscaled+") else ("full", name))
    history = int(hist.removesuffix("obs"))
    torch.manual_seed(0)
    model = Policy(p, image, history, a.head, a.time_scale).to(dev)
    params = sum(t.numel() for t in model.parameters())
    b = a.batch_size or p["batch"]
    h, w = p["image"]
    images = torch.randint(0, 256, (b, history, h, w, 3), dtype=torch.uint8, device=dev)
    states = torch.rand(b, history, 21, device=dev) * 2 - 1
    gaze = torch.rand(b, history, 2, device=dev) * 2 - 1
    actions = torch.rand(b, 16, 21, device=dev) * 2 - 1
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    ch, cw = p["crop"]
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    times = []
    for i in range(a.steps + 1):
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        opt.zero_grad()
        loss = model.loss(images, states, gaze, actions, (h - ch) // 2, (w - cw) // 2)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        loss.item()
        if dev.type == "cuda":
            torch.cuda.synchronize()
        if i > 0:
            times.append(time.perf_counter() - t0)
    out = {"impl": "pytorch", "preset": a.preset, "variant": name, "batch": b, "parameters": params,
           "device": str(dev), "threads": torch.get_num_threads(),
           "step_ms": 1000 * statistics.median(times),
           "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}
    if dev.type == "cuda":
        out["cuda_peak_allocated_bytes"] = torch.cuda.max_memory_allocated()
        out["cuda_process_bytes"] = cuda_process_bytes()
    if a.inference:
        model.eval()
        for nb in (1, 10):
            lat = []
            for i in range(6):
                if dev.type == "cuda":
                    torch.cuda.synchronize()
                t0 = time.perf_counter()
                model.act(images[:1].expand(nb, -1, -1, -1, -1).contiguous(), states[:1].expand(nb, -1, -1).contiguous())
                if dev.type == "cuda":
                    torch.cuda.synchronize()
                if i > 0:
                    lat.append(time.perf_counter() - t0)
            out[f"act_b{nb}_ms"] = 1000 * statistics.median(lat)
    print(json.dumps(out))


def cuda_process_bytes():
    """Device memory this process holds now, as nvidia-smi reports it (the CUDA context
    included): the figure fovea's bench prints and the paper's Table 1 gives."""
    import os
    import subprocess
    try:
        text = subprocess.run(["nvidia-smi", "--query-compute-apps=pid,used_memory",
                               "--format=csv,noheader,nounits"], capture_output=True, text=True).stdout
    except OSError:
        return 0
    me = str(os.getpid())
    return sum(int(used) for pid, used in (l.split(",") for l in text.strip().splitlines() if "," in l)
               if pid.strip() == me) * 2**20


if __name__ == "__main__":
    sys.exit(main())
