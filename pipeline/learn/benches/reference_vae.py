#!/usr/bin/env python3
"""The augmented VAE of pipeline/learn/src/model.rs and its training step, in PyTorch,
for comparing unbolt's libtorch (tch) throughput with PyTorch's on the same machine and
the same libtorch. Mirrors model.rs layer for layer (conv blocks without bias + batch
norm + ReLU, CBAM, residual modules, FC residual module, μ/logσ² heads, mirrored decoder)
and loss.rs (summed squared error + β·KL + α·L_r on μ).

  usage: PYTHONPATH=~/.cache/unbolt/torch-2.11.0 python3 reference_vae.py [small|paper] [PAIRS] [STEPS] [OPTION…]

OPTION: threads=N (torch.set_num_threads), channels-last (memory format of model and
input), bf16 (CPU autocast to bfloat16, which uses AMX where the CPU has it).
Prints the images per second of the training step (two images per pair).
"""
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

PRESETS = {
    "small": dict(input_px=64, header=8, enc_modules=5, enc_down=4, pool=2, latent=64, red=8),
    "paper": dict(input_px=256, header=8, enc_modules=6, enc_down=5, pool=3, latent=64, red=8),
}


class ConvBlock(nn.Module):
    def __init__(self, cin, cout, k, stride):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x):
        return F.relu(self.bn(self.conv(x)))


class Cbam(nn.Module):
    def __init__(self, c, r):
        super().__init__()
        h = max(c // r, 1)
        self.fc1, self.fc2 = nn.Linear(c, h), nn.Linear(h, c)
        self.spatial = nn.Conv2d(2, 1, 7, padding=3)

    def forward(self, x):
        mlp = lambda v: self.fc2(F.relu(self.fc1(v)))
        ch = torch.sigmoid(mlp(x.mean((2, 3))) + mlp(x.amax((2, 3))))[:, :, None, None]
        x = x * ch
        sp = torch.sigmoid(self.spatial(torch.cat([x.mean(1, keepdim=True), x.amax(1, keepdim=True)], 1)))
        return x * sp


class Residual(nn.Module):
    def __init__(self, cin, cout, attention, resample):
        super().__init__()
        self.a, self.b, self.skip = ConvBlock(cin, cout, 3, 1), ConvBlock(cout, cout, 3, 1), ConvBlock(cin, cout, 1, 1)
        self.cbam = Cbam(cout, attention) if attention else None
        self.down = ConvBlock(cout, cout, 3, 2) if resample == "down" else None
        if resample == "up":
            self.up, self.up_bn = nn.ConvTranspose2d(cout, cout, 4, 2, 1, bias=False), nn.BatchNorm2d(cout)
        else:
            self.up = None

    def forward(self, x):
        r = self.b(self.a(x))
        if self.cbam is not None:
            r = self.cbam(r)
        y = r + self.skip(x)
        if self.down is not None:
            return self.down(y)
        if self.up is not None:
            return F.relu(self.up_bn(self.up(y)))
        return y


class FcResidual(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.a, self.b, self.skip = nn.Linear(d, d), nn.Linear(d, d), nn.Linear(d, d)
        self.bn_a, self.bn_b = nn.BatchNorm1d(d), nn.BatchNorm1d(d)

    def forward(self, x):
        r = F.relu(self.bn_b(self.b(F.relu(self.bn_a(self.a(x))))))
        return F.relu(r + self.skip(x))


class Vae(nn.Module):
    def __init__(self, p):
        super().__init__()
        self.p = p
        self.header = nn.Conv2d(3, p["header"], 3, padding=1)
        plain = p["enc_modules"] - p["enc_down"]
        mods, c = [], p["header"]
        for i in range(p["enc_modules"]):
            cout, rs = (c, "keep") if i < plain else (c * 2, "down")
            mods.append(Residual(c, cout, p["red"], rs))
            c = cout
        self.encoder = nn.Sequential(*mods)
        enc_px = p["input_px"] >> p["enc_down"]
        pooled = (enc_px - p["pool"]) // p["pool"] + 1
        flat = c * pooled * pooled
        self.frm = FcResidual(flat)
        self.mu, self.logvar = nn.Linear(flat, p["latent"]), nn.Linear(flat, p["latent"])
        n_dec = (p["input_px"] // 2).bit_length() - 1
        self.dec_c = p["header"] << n_dec
        self.dec_fc = nn.Linear(p["latent"], self.dec_c * 4)
        mods, c = [], self.dec_c
        for _ in range(n_dec):
            mods.append(Residual(c, c // 2, None, "up"))
            c //= 2
        self.decoder = nn.Sequential(*mods)
        self.out = nn.Conv2d(c, 3, 3, padding=1)

    def forward(self, x):
        h = self.encoder(self.header(x))
        h = F.avg_pool2d(h, self.p["pool"], self.p["pool"]).flatten(1)
        h = self.frm(h)
        mu, logvar = self.mu(h), self.logvar(h)
        z = mu + torch.randn_like(mu) * (0.5 * logvar).exp()
        d = F.relu(self.dec_fc(z)).view(-1, self.dec_c, 2, 2)
        return torch.sigmoid(self.out(self.decoder(d))), mu, logvar


def pair_loss(x1, o1, x2, o2, rel, alpha=1.0, beta=1.0, dm=8.0):
    def vae(x, o):
        recon, mu, lv = o
        n = x.shape[0]
        return ((recon - x) ** 2).sum() / n, -0.5 * (1 + lv - mu ** 2 - lv.exp()).sum() / n
    r1, k1 = vae(x1, o1)
    r2, k2 = vae(x2, o2)
    d = (o1[1] - o2[1]).abs().sum(1)
    lr = torch.where(rel == 0, d, torch.where(rel == 2, F.relu(dm - d), F.relu(2 * dm - d))).mean()
    return 0.5 * (r1 + r2) + beta * 0.5 * (k1 + k2) + alpha * lr


def main():
    preset = sys.argv[1] if len(sys.argv) > 1 else "small"
    pairs = int(sys.argv[2]) if len(sys.argv) > 2 else 24
    steps = int(sys.argv[3]) if len(sys.argv) > 3 else 10
    options = sys.argv[4:]
    for o in options:
        if o.startswith("threads="):
            torch.set_num_threads(int(o.split("=")[1]))
    channels_last = "channels-last" in options
    bf16 = "bf16" in options
    torch.manual_seed(0)
    p = PRESETS[preset]
    model = Vae(p)
    px = p["input_px"]
    x1, x2 = torch.rand(pairs, 3, px, px), torch.rand(pairs, 3, px, px)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
        x1, x2 = (x.contiguous(memory_format=torch.channels_last) for x in (x1, x2))
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    rel = torch.arange(pairs) % 3
    model.train()
    for i in range(steps + 3):
        if i == 3:
            start = time.perf_counter()
        opt.zero_grad()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            o1, o2 = model(x1), model(x2)
        o1 = tuple(t.float() for t in o1)
        o2 = tuple(t.float() for t in o2)
        loss = pair_loss(x1, o1, x2, o2, rel)
        loss.backward()
        opt.step()
        loss.item()
    elapsed = time.perf_counter() - start
    print(f"pytorch {torch.__version__} {preset} {pairs} pairs, {torch.get_num_threads()} threads"
          f"{' channels-last' if channels_last else ''}{' bf16' if bf16 else ''}: "
          f"{2 * pairs * steps / elapsed:.1f} images/s ({elapsed / steps * 1000:.0f} ms/step)")


if __name__ == "__main__":
    main()
