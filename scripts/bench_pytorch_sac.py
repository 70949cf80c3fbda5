#!/usr/bin/env python3
"""The PyTorch side of `scripts/bench-vs-pytorch.sh`: the same SAC update as `trainer bench`.

Same shapes and work per update as trainer/src/sac.rs: a tanh-Gaussian actor (obs -> hidden ->
2 * act, log-std clamped to [-20, 2], actions (tanh z + 1) / 2 with the log-prob correction),
twin critics on [obs, act] with Polyak targets (tau 0.005), learned temperature with target
entropy -dim(a), gamma 0.99, batch 256, Adam lr 3e-4 (foreach), one backward pass per loss,
foreach Polyak updates, minibatches
drawn uniformly from a filled replay buffer. One thread (`torch.set_num_threads(1)`), like
`trainer bench --threads 1`. Prints one line: "<updates/s>".

usage: bench_pytorch_sac.py --obs 18 --act 3 --hidden 64,64 --updates 1000
"""
import argparse
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F


def mlp(sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--obs", type=int, default=18)
    p.add_argument("--act", type=int, default=3)
    p.add_argument("--hidden", default="64,64")
    p.add_argument("--updates", type=int, default=1000)
    p.add_argument("--batch", type=int, default=256)
    a = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(1)
    hid = [int(h) for h in a.hidden.split(",")]
    od, ad, n = a.obs, a.act, a.batch
    actor = mlp([od] + hid + [2 * ad])
    q1, q2 = mlp([od + ad] + hid + [1]), mlp([od + ad] + hid + [1])
    q1t, q2t = mlp([od + ad] + hid + [1]), mlp([od + ad] + hid + [1])
    q1t.load_state_dict(q1.state_dict())
    q2t.load_state_dict(q2.state_dict())
    for p_ in list(q1t.parameters()) + list(q2t.parameters()):
        p_.requires_grad_(False)
    log_alpha = torch.tensor([math.log(0.1)], requires_grad=True)
    opt_a = torch.optim.Adam(actor.parameters(), lr=3e-4, foreach=True)
    opt_q = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=3e-4, foreach=True)
    opt_t = torch.optim.Adam([log_alpha], lr=3e-4, foreach=True)
    gamma, tau, h0 = 0.99, 0.005, -float(ad)
    size = 10000
    buf_o, buf_a = torch.rand(size, od), torch.rand(size, ad)
    buf_r, buf_o2 = -torch.rand(size, 1), torch.rand(size, od)
    buf_d = torch.zeros(size, 1)

    targets = list(q1t.parameters()) + list(q2t.parameters())
    sources = list(q1.parameters()) + list(q2.parameters())

    def sample(obs):
        out = actor(obs)
        mean, log_std = out[:, :ad], out[:, ad:].clamp(-20.0, 2.0)
        eps = torch.randn_like(mean)
        z = mean + log_std.exp() * eps
        act = torch.tanh(z) * 0.5 + 0.5
        log_1m_t2 = 2.0 * (math.log(2.0) - z - F.softplus(-2.0 * z))
        logp = (-0.5 * eps.pow(2) - 0.5 * math.log(2 * math.pi) - log_std - log_1m_t2
                + math.log(2.0)).sum(1, keepdim=True)
        return act, logp

    def update():
        idx = torch.randint(0, size, (n,))
        o, ac, r, o2, d = buf_o[idx], buf_a[idx], buf_r[idx], buf_o2[idx], buf_d[idx]
        alpha = log_alpha.exp().item()
        with torch.no_grad():
            a2, lp2 = sample(o2)
            x2 = torch.cat([o2, a2], 1)
            y = r + gamma * (1 - d) * (torch.min(q1t(x2), q2t(x2)) - alpha * lp2)
        x = torch.cat([o, ac], 1)
        lq = 0.5 * ((q1(x) - y).pow(2).mean() + (q2(x) - y).pow(2).mean())
        opt_q.zero_grad()
        lq.backward()
        opt_q.step()
        an, lpn = sample(o)
        xn = torch.cat([o, an], 1)
        for p_ in list(q1.parameters()) + list(q2.parameters()):
            p_.requires_grad_(False)
        la = (alpha * lpn - torch.min(q1(xn), q2(xn))).mean()
        opt_a.zero_grad()
        la.backward()
        opt_a.step()
        for p_ in list(q1.parameters()) + list(q2.parameters()):
            p_.requires_grad_(True)
        lt = -(log_alpha * (lpn.detach() + h0).mean()).sum()
        opt_t.zero_grad()
        lt.backward()
        opt_t.step()
        with torch.no_grad():
            torch._foreach_mul_(targets, 1 - tau)
            torch._foreach_add_(targets, sources, alpha=tau)

    for _ in range(20):
        update()
    t = time.perf_counter()
    for _ in range(a.updates):
        update()
    print(f"{a.updates / (time.perf_counter() - t):.1f}")


if __name__ == "__main__":
    main()
