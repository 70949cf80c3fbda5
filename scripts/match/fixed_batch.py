"""Our SAC's losses and gradients against PyTorch's on one fixed batch and the same weights.

    python scripts/match/fixed_batch.py [--out FILE]                      # the small fixture
    python scripts/match/fixed_batch.py --checkpoint RUN_DIR --out FILE   # a run's own weights and replay

PyTorch computes the losses with CleanRL's formulas (`cleanrl_sac.py`, `sac_continuous_action.py`)
on the trainer's parametrisation: one actor head [mean, log_std] with log_std clamped to
[-20, 2] (SB3's bounds; CleanRL squashes it into [-5, 2] with a tanh), the action
(tanh(mean + std eps) + 1) / 2 on [0, 1] and its log-density
`Normal(mean, std).log_prob(x) - log(0.5 (1 - tanh(x)^2))`, summed (CleanRL's 1e-6
inside that log left out: `LOG_EPS`). The target
`y = r + (1 - done) gamma (min Q_targ(s', a') - alpha log pi(a'|s'))`, the actor's loss
`mean(alpha log pi(a~|s) - min Q(s, a~))` (gradient to the actor only), the critics' loss in
SB3's scale `0.5 (mse(Q1, y) + mse(Q2, y))` (CleanRL's sum of the two is twice it) and the
temperature's loss in SB3's form `-mean(log_alpha (log pi + H0))` (CleanRL's has alpha in
place of log_alpha: its gradient is alpha times this one). Adam sees neither factor.

The noise is fixed (eps_next for a', eps_now for a~) and written with the weights, so the
trainer's `Sac::losses` gets the same numbers: the unit test
`sac::tests::losses_and_gradients_match_pytorch_on_a_fixed_batch` reads the small fixture
(trainer/src/sac/fixed_batch.json, made by the first command), and with `TTFS_FIXED_BATCH=FILE`
the ignored test `sac::tests::losses_and_gradients_match_the_fixture_in_ttfs_fixed_batch` reads
any file this script wrote (a run's checkpoint: the real sizes, observations and rewards).
"""
from __future__ import annotations

import argparse
import json
import struct
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
FIXTURE = HERE.parent.parent / "trainer" / "src" / "sac" / "fixed_batch.json"
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
#: What CleanRL adds inside the log of the squashing correction (1e-6). It moves log pi by
#: about 1e-6 / (0.5 (1 - tanh^2)): 2e-4 of the largest |log pi| on the small fixture, where
#: every other value agrees to 5e-6; so the fixture leaves it out and the test can be tight.
LOG_EPS = 0.0


def read_safetensors(path: Path) -> dict:
    """A safetensors file's f32 tensors as NumPy arrays (no dependency beyond NumPy); the
    others (the checkpoint's U8 meta) are left out."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        head = json.loads(f.read(n))
        data = f.read()
    out = {}
    for k, d in head.items():
        if k == "__metadata__":
            continue
        if d["dtype"] != "F32":
            continue
        a, b = d["data_offsets"]
        out[k] = np.frombuffer(data[a:b], dtype=np.float32).reshape(d["shape"])
    return out


def layers_of(flat: np.ndarray, sizes: list[int]) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The trainer's flat parameters (layer by layer: W [out, in] row-major, then b [out]) as
    leaf tensors that take gradients."""
    out, o = [], 0
    for i, j in zip(sizes[:-1], sizes[1:]):
        w = torch.tensor(flat[o:o + i * j].reshape(j, i), requires_grad=True)
        o += i * j
        b = torch.tensor(flat[o:o + j], requires_grad=True)
        o += j
        out.append((w, b))
    if o != len(flat):
        raise ValueError(f"{len(flat)} parameters for a {sizes} network of {o}")
    return out


def flat_of(layers) -> list[float]:
    return [float(v) for w, b in layers for v in np.concatenate([w.ravel(), b.ravel()])]


def mlp(layers, x: torch.Tensor) -> torch.Tensor:
    for k, (w, b) in enumerate(layers):
        x = torch.nn.functional.linear(x, w, b)
        if k < len(layers) - 1:
            x = torch.relu(x)
    return x


def get_action(actor, obs: torch.Tensor, eps: torch.Tensor, act_dim: int):
    """CleanRL's `Actor.get_action` with the noise given and the trainer's [mean, log_std]
    head, its log-std clamped: (action on [0, 1], log pi [N, 1])."""
    out = mlp(actor, obs)
    mean, log_std = out[:, :act_dim], out[:, act_dim:].clamp(LOG_STD_MIN, LOG_STD_MAX)
    std = log_std.exp()
    normal = torch.distributions.Normal(mean, std)
    x_t = mean + std * eps  # normal.rsample() with this eps
    y_t = torch.tanh(x_t)
    action_scale, action_bias = 0.5, 0.5
    action = y_t * action_scale + action_bias
    log_prob = normal.log_prob(x_t)
    log_prob = log_prob - torch.log(action_scale * (1 - y_t.pow(2)) + LOG_EPS)
    return action, log_prob.sum(1, keepdim=True)


def pytorch(p: dict) -> dict:
    """The losses and their gradients of fixture `p` (the trainer's layout)."""
    od, ad, hidden = p["obs_dim"], p["act_dim"], p["hidden"]
    a_sizes = [od, *hidden, 2 * ad]
    q_sizes = [od + ad, *hidden, 1]
    actor = layers_of(np.array(p["actor"], np.float32), a_sizes)
    q1, q2, q1t, q2t = (layers_of(np.array(p[k], np.float32), q_sizes)
                        for k in ("q1", "q2", "q1_target", "q2_target"))
    log_alpha = torch.tensor([p["log_alpha"]], dtype=torch.float32, requires_grad=True)
    b = p["batch"]
    n = len(b["rew"])
    t = lambda k, c: torch.tensor(np.array(b[k], np.float32).reshape(n, c))  # noqa: E731
    obs, act, rew, next_obs, done = t("obs", od), t("act", ad), t("rew", 1), t("next_obs", od), t("done", 1)
    eps_next = torch.tensor(np.array(p["eps_next"], np.float32).reshape(n, ad))
    eps_now = torch.tensor(np.array(p["eps_now"], np.float32).reshape(n, ad))
    gamma, h0 = p["gamma"], p["target_entropy"]
    alpha = log_alpha.exp().item()
    params = lambda net: [x for wb in net for x in wb]  # noqa: E731

    with torch.no_grad():
        next_a, next_lp = get_action(actor, next_obs, eps_next, ad)
        xn = torch.cat([next_obs, next_a], 1)
        min_next = torch.min(mlp(q1t, xn), mlp(q2t, xn)) - alpha * next_lp
        y = rew.flatten() + (1 - done.flatten()) * gamma * min_next.view(-1)
    x = torch.cat([obs, act], 1)
    q1_v, q2_v = mlp(q1, x).view(-1), mlp(q2, x).view(-1)
    qf_loss = 0.5 * (torch.nn.functional.mse_loss(q1_v, y) + torch.nn.functional.mse_loss(q2_v, y))
    g_q = torch.autograd.grad(qf_loss, params(q1) + params(q2))

    pi, log_pi = get_action(actor, obs, eps_now, ad)
    xp = torch.cat([obs, pi], 1)
    actor_loss = (alpha * log_pi - torch.min(mlp(q1, xp), mlp(q2, xp))).mean()
    g_actor = torch.autograd.grad(actor_loss, params(actor))

    alpha_loss = -(log_alpha * (log_pi.detach() + h0)).mean()
    (g_alpha,) = torch.autograd.grad(alpha_loss, [log_alpha])

    k = 2 * len(q_sizes[1:])
    flat = lambda gs: [float(v) for g in gs for v in g.detach().numpy().ravel()]  # noqa: E731
    return {
        "y": y.numpy().tolist(),
        "log_prob": log_pi.detach().view(-1).numpy().tolist(),
        "critic_loss": qf_loss.item(),
        "actor_loss": actor_loss.item(),
        "alpha_loss": alpha_loss.item(),
        "grad_q1": flat(g_q[:k]),
        "grad_q2": flat(g_q[k:]),
        "grad_actor": flat(g_actor),
        "grad_log_alpha": float(g_alpha.item()),
    }


def after_updates(p: dict, updates: int, lr: float, tau: float) -> dict:
    """The weights after `updates` of the trainer's updates on the fixture's batch and noise,
    each step as `Sac::update` takes it: the three losses of the current weights (the actor's
    through the critics as they are before the step), their gradients, one PyTorch Adam step
    each (one Adam over both critics), then the Polyak step of the targets."""
    od, ad, hidden = p["obs_dim"], p["act_dim"], p["hidden"]
    a_sizes, q_sizes = [od, *hidden, 2 * ad], [od + ad, *hidden, 1]
    actor = layers_of(np.array(p["actor"], np.float32), a_sizes)
    q1, q2, q1t, q2t = (layers_of(np.array(p[k], np.float32), q_sizes)
                        for k in ("q1", "q2", "q1_target", "q2_target"))
    log_alpha = torch.tensor([p["log_alpha"]], dtype=torch.float32, requires_grad=True)
    params = lambda net: [x for wb in net for x in wb]  # noqa: E731
    opt_q = torch.optim.Adam(params(q1) + params(q2), lr=lr)
    opt_pi = torch.optim.Adam(params(actor), lr=lr)
    opt_alpha = torch.optim.Adam([log_alpha], lr=lr)
    b = p["batch"]
    n = len(b["rew"])
    t = lambda k, c: torch.tensor(np.array(b[k], np.float32).reshape(n, c))  # noqa: E731
    obs, act, rew, next_obs, done = t("obs", od), t("act", ad), t("rew", 1), t("next_obs", od), t("done", 1)
    eps_next = torch.tensor(np.array(p["eps_next"], np.float32).reshape(n, ad))
    eps_now = torch.tensor(np.array(p["eps_now"], np.float32).reshape(n, ad))
    for _ in range(updates):
        alpha = log_alpha.exp().item()
        with torch.no_grad():
            next_a, next_lp = get_action(actor, next_obs, eps_next, ad)
            xn = torch.cat([next_obs, next_a], 1)
            y = rew + (1 - done) * p["gamma"] * (torch.min(mlp(q1t, xn), mlp(q2t, xn)) - alpha * next_lp)
        x = torch.cat([obs, act], 1)
        qf_loss = 0.5 * (((mlp(q1, x) - y) ** 2).mean() + ((mlp(q2, x) - y) ** 2).mean())
        pi, log_pi = get_action(actor, obs, eps_now, ad)
        xp = torch.cat([obs, pi], 1)
        frozen = [[(w.detach(), c.detach()) for w, c in net] for net in (q1, q2)]
        actor_loss = (alpha * log_pi - torch.min(mlp(frozen[0], xp), mlp(frozen[1], xp))).mean()
        alpha_loss = -(log_alpha * (log_pi.detach() + p["target_entropy"])).mean()
        for o in (opt_q, opt_pi, opt_alpha):
            o.zero_grad()
        (qf_loss + actor_loss + alpha_loss).backward()
        for o in (opt_q, opt_pi, opt_alpha):
            o.step()
        with torch.no_grad():
            for src, dst in ((q1, q1t), (q2, q2t)):
                for a, b_ in zip(params(src), params(dst)):
                    b_.copy_(tau * a + (1 - tau) * b_)
    flat = lambda net: [float(v) for x in params(net) for v in x.detach().numpy().ravel()]  # noqa: E731
    return {"updates": updates, "lr": lr, "tau": tau, "actor": flat(actor), "q1": flat(q1), "q2": flat(q2),
            "q1_target": flat(q1t), "q2_target": flat(q2t), "log_alpha": float(log_alpha.item())}


def small_fixture(seed: int) -> dict:
    """A small problem: 5 observations, 3 actions, 8-8 networks in PyTorch's initialisation,
    16 transitions with rewards of the tether agent's scale, two of them terminal."""
    g = np.random.default_rng(seed)
    od, ad, hidden, n = 5, 3, [8, 8], 16

    def net(sizes):
        flat = []
        for i, j in zip(sizes[:-1], sizes[1:]):
            k = 1 / np.sqrt(i)
            flat += list(g.uniform(-k, k, i * j + j))
        return [float(np.float32(v)) for v in flat]

    f32 = lambda a: [float(np.float32(v)) for v in np.ravel(a)]  # noqa: E731
    done = np.zeros(n)
    done[[3, 11]] = 1
    return {
        "obs_dim": od, "act_dim": ad, "hidden": hidden, "gamma": 0.99, "target_entropy": -float(ad),
        "log_alpha": float(np.float32(np.log(0.1))),
        "actor": net([od, *hidden, 2 * ad]),
        "q1": net([od + ad, *hidden, 1]), "q2": net([od + ad, *hidden, 1]),
        "q1_target": net([od + ad, *hidden, 1]), "q2_target": net([od + ad, *hidden, 1]),
        "batch": {
            "obs": f32(g.normal(size=n * od)), "act": f32(g.uniform(size=n * ad)),
            "rew": f32(-g.uniform(0.2, 1.5, n)), "next_obs": f32(g.normal(size=n * od)),
            "done": f32(done),
        },
        "eps_next": f32(g.normal(size=n * ad)), "eps_now": f32(g.normal(size=n * ad)),
    }


def checkpoint_fixture(run: Path, seed: int, batch: int) -> dict:
    """A run's networks and temperature, and `batch` transitions of its replay buffer."""
    import tomllib

    cfg = tomllib.loads((run / "config.toml").read_text())
    meta = json.loads((run / "checkpoint.json").read_text())
    m = read_safetensors(run / "checkpoint.safetensors")
    hidden = cfg["sac"]["hidden"]

    def net(prefix):
        out, i = [], 0
        while f"{prefix}.l{i}.weight" in m:
            out += [m[f"{prefix}.l{i}.weight"].ravel(), m[f"{prefix}.l{i}.bias"].ravel()]
            i += 1
        return [float(v) for v in np.concatenate(out)]

    od = m["actor.l0.weight"].shape[1]
    ad = m["actor.l%d.weight" % len(hidden)].shape[0] // 2
    n_held = meta["replay_len"]
    g = np.random.default_rng(seed)
    idx = g.integers(0, n_held, batch)
    rows = lambda k, c: m[f"replay.{k}"].reshape(-1, c)[:n_held][idx].ravel().tolist()  # noqa: E731
    te = cfg["sac"].get("target_entropy", -float(ad))
    return {
        "obs_dim": od, "act_dim": ad, "hidden": hidden, "gamma": cfg["sac"]["gamma"],
        "target_entropy": te, "log_alpha": float(m["log_alpha"].ravel()[0]),
        "actor": net("actor"), "q1": net("q1"), "q2": net("q2"),
        "q1_target": net("q1_target"), "q2_target": net("q2_target"),
        "batch": {"obs": rows("obs", od), "act": rows("act", ad), "rew": rows("rew", 1),
                  "next_obs": rows("next_obs", od), "done": rows("done", 1)},
        "eps_next": g.normal(size=batch * ad).astype(np.float32).tolist(),
        "eps_now": g.normal(size=batch * ad).astype(np.float32).tolist(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, help="a trainer run folder (checkpoint.*, config.toml)")
    ap.add_argument("--batch", type=int, default=256, help="transitions drawn from its replay")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--updates", type=int, default=20, help="updates on the batch for `after`")
    ap.add_argument("--out", type=Path, default=FIXTURE)
    args = ap.parse_args()
    torch.set_num_threads(1)
    p = checkpoint_fixture(args.checkpoint, args.seed, args.batch) if args.checkpoint else small_fixture(args.seed)
    cmd = "python scripts/match/fixed_batch.py" + (
        f" --checkpoint {args.checkpoint} --batch {args.batch}" if args.checkpoint else "")
    p = {"command": f"{cmd} --seed {args.seed} (torch {torch.__version__})", **p, "expected": pytorch(p),
         "after": after_updates(p, args.updates, 3e-4, 0.005)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(p, separators=(",", ":")) + "\n")
    e = p["expected"]
    print(f"wrote {args.out}: critic loss {e['critic_loss']:.6g}, actor loss {e['actor_loss']:.6g}, "
          f"alpha loss {e['alpha_loss']:.6g}, |grad actor| {np.linalg.norm(e['grad_actor']):.6g}")


if __name__ == "__main__":
    main()
