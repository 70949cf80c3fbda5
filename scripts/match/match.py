"""Our SAC (`trainer tether`, `trainer satellite`) against Stable-Baselines3's SAC and CleanRL's
SAC on ttfs/Tether-v0, or on ttfs/Satellite-v0 with the shipped tether policy frozen
(`--level satellite`), with the same hyperparameters where each library allows
(scripts/match/README.md).

    python scripts/match/match.py train --lib ours|sb3|cleanrl --seed S --steps N --out DIR [--level satellite]
    python scripts/match/match.py report --out DIR [--figure FILE]

`train` runs one library at one seed into DIR/LIB/seed-S/ (result.json: the actor every
`eval_every` steps evaluated on the fixed evaluation set, the wall clock) and `report` reads
every result under DIR (all of one level): IQM with 95 % stratified-bootstrap CIs and the
probability of improvement (rliable), learning curves, wall clock per env step (a decision at
the satellite level: 20 control periods). Every actor is scored the
same way: written as a flight `.policy` (SB3's and CleanRL's from their NumPy weights,
`ttfs.Policy.from_layers`; ours by `trainer export`) and flown with the controller's own
forward (`Policy.forward`, the mean action) over EVAL_SEEDS.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np

import ttfs

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
#: The tether policy the satellite level flies frozen on the reels, for all three libraries.
TETHER_POLICY = ROOT / "policies" / "tether.policy"
#: Each level's run (its config is our trainer's `--config` and the env's `config=`), the
#: error its evaluations report beside the return, and what the env takes besides the config.
LEVELS = {
    "tether": {"name": "tether", "config": HERE / "tether.toml", "env_id": "ttfs/Tether-v0",
               "error": "length_error", "error_name": "length error", "env": {}},
    "satellite": {"name": "satellite", "config": HERE / "satellite.toml", "env_id": "ttfs/Satellite-v0",
                  "error": "position_error", "error_name": "position error",
                  "env": {"tether_policy": str(TETHER_POLICY)}},
}
#: The level of this run (`--level`).
LEVEL = "tether"
#: The fixed evaluation set: one episode from each of these reset seeds, the mean action.
EVAL_SEEDS = list(range(1000, 1010))
LIBS = ("ours", "sb3", "cleanrl")


def label(lib: str, level: str) -> str:
    return {"ours": f"ours (trainer {level})", "sb3": "SB3 SAC", "cleanrl": "CleanRL SAC"}[lib]


def env_kwargs() -> dict:
    return {"config": str(LEVELS[LEVEL]["config"]), **LEVELS[LEVEL]["env"]}


def env_id() -> str:
    return LEVELS[LEVEL]["env_id"]


def run_config(seed_dir: Path) -> dict:
    with open(seed_dir / "config.toml", "rb") as f:
        return tomllib.load(f)


def evaluate(policy: ttfs.Policy) -> dict:
    """One episode per EVAL_SEEDS lane with the policy's mean action (the controller's
    forward): the return, the mean tether length error and satellite position error [m] (over
    the decisions) and whether it failed."""
    n = len(EVAL_SEEDS)
    env = gym.make_vec(env_id(), num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs())
    obs, _ = env.reset(seed=EVAL_SEEDS)
    ret = np.zeros(n)
    err = np.zeros(n)
    pos = np.zeros(n)
    steps = np.zeros(n, dtype=int)
    failed = np.zeros(n, dtype=bool)
    live = np.ones(n, dtype=bool)
    while live.any():
        obs, r, term, trunc, info = env.step(policy.forward(obs))
        ret[live] += r[live]
        err[live] += info["length_error"][live]
        pos[live] += info["position_error"][live]
        steps[live] += 1
        failed |= live & term
        live &= ~(term | trunc)
    env.close()
    return {
        "return": float(ret.mean()),
        "returns": ret.tolist(),
        "length_error": float((err / steps).mean()),
        "position_error": float((pos / steps).mean()),
        "failed": int(failed.sum()),
        "steps": steps.tolist(),
    }


def policy_of(layers, steps: int, seed: int) -> ttfs.Policy:
    env = gym.make(env_id(), **env_kwargs()).unwrapped
    return ttfs.Policy.from_layers(
        LEVEL, layers, env.bounds(), law=env.law, seed=seed, steps=steps,
        trainer_version=f"scripts/match ({env.spec.id if env.spec else env_id()})",
    )


#: Where the workspace's release binaries are (`--bin-dir`).
BIN_DIR = ROOT / "target" / "release"


def trainer_bin(name: str) -> Path:
    p = BIN_DIR / name
    if not p.exists():
        sys.exit(f"{p} is missing: build it with `cargo build --release -p {name}` (or give --bin-dir)")
    return p


def train_ours(seed: int, steps: int, out: Path) -> dict:
    cmd = [
        str(trainer_bin("trainer")), LEVEL, "--config", str(LEVELS[LEVEL]["config"]), "--out", str(out),
        "--seed", str(seed), "--steps", str(steps), "--quiet", "--force",
    ]
    if LEVEL == "satellite":
        cmd += ["--tether-policy", str(TETHER_POLICY)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, "RAYON_NUM_THREADS": "1"})
    seconds = time.perf_counter() - t0
    actors = sorted(
        ((int(p.stem.split(".")[0].split("-")[1]), p) for p in (out / "evals").glob("step-*.actor.json")),
    )
    timing = (out / "timing.txt").read_text().strip()
    env_steps = int(timing.split("env steps ")[1].split()[0])
    actors.append((env_steps, out / "final.actor.json"))
    curve = []
    for step, actor in actors:
        pol = out / f"{actor.name.split('.')[0]}.policy"
        subprocess.run(
            [str(trainer_bin("trainer")), "export", str(actor), "--out", str(pol)],
            check=True, stdout=subprocess.DEVNULL,
        )
        curve.append((step, evaluate(ttfs.Policy.read(pol))))
    return {"seconds": seconds, "env_steps": env_steps, "timing": timing, "curve": curve}


def sac_settings(cfg: dict) -> dict:
    """What SB3 and CleanRL take from the trainer's resolved config."""
    sac = cfg["sac"]
    if len(set(sac["hidden"])) != 1:
        raise ValueError(f"hidden {sac['hidden']}: CleanRL's networks have one width")
    lr = sac["lr"]
    if sac.get("actor_lr", lr) != lr:
        raise ValueError(f"actor_lr {sac['actor_lr']} != lr {lr}: SB3 has one learning rate")
    return {
        "hidden": sac["hidden"], "lr": lr, "gamma": sac["gamma"], "tau": sac["tau"],
        "batch": sac["batch"], "init_alpha": sac["init_alpha"],
        "warmup_steps": cfg["warmup_steps"], "buffer": cfg["replay_capacity"],
        "eval_every": cfg["eval_every"], "action_repeat": cfg["env"]["action_repeat"],
        "failure_value": cfg["failure_value"],
    }


def failure_bootstrap(hp: dict) -> float:
    """What a failed step adds to the reward SB3 and CleanRL learn, as our trainer does
    (`trainer/src/run.rs`): with `failure_value = true` the worst reward forever,
    `gamma * worst_reward / (1 - gamma)` (the env's `worst_reward`, the trainer's own bound),
    else 0 (SB3's and CleanRL's convention)."""
    if not hp["failure_value"]:
        return 0.0
    worst = gym.make(env_id(), **env_kwargs()).unwrapped.worst_reward
    return hp["gamma"] * worst / (1 - hp["gamma"])


def reference_config(out_root: Path) -> dict:
    """The settings as the trainer resolves them (the paper's defaults, the shipped tether
    settings, then tether.toml), from the config.toml of one of our runs under `out_root`
    (the same at every seed): SB3 and CleanRL take their hyperparameters from it, so all
    three come from one place."""
    runs = sorted((out_root / "ours").glob("seed-*/config.toml"))
    if not runs:
        sys.exit(f"no run of ours under {out_root / 'ours'}: train `--lib ours` first "
                 "(SB3 and CleanRL take its resolved hyperparameters)")
    with open(runs[0], "rb") as f:
        cfg = tomllib.load(f)
    if cfg["level"] != LEVEL:
        sys.exit(f"{runs[0]} is a run of the {cfg['level']} level, not of the {LEVEL} level: give "
                 f"`--level {cfg['level']}`, or another --out for the {LEVEL} level")
    return cfg


def train_sb3(seed: int, steps: int, out: Path, hp: dict) -> dict:
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from ttfs.sb3 import VecEnv

    torch.set_num_threads(1)
    env = VecEnv(env_id(), num_envs=1, **env_kwargs())
    fail = failure_bootstrap(hp)
    if hp["action_repeat"] != 1 or fail:
        env = MeanPerPeriod(env, hp["action_repeat"], fail)
    model = SAC(
        "MlpPolicy", env, learning_rate=hp["lr"], buffer_size=hp["buffer"],
        learning_starts=hp["warmup_steps"], batch_size=hp["batch"], tau=hp["tau"],
        gamma=hp["gamma"], train_freq=1, gradient_steps=1, ent_coef=f"auto_{hp['init_alpha']}",
        target_entropy="auto", policy_kwargs={"net_arch": hp["hidden"]}, seed=seed, device="cpu",
    )
    snaps = []

    class Snapshot(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % hp["eval_every"] == 0:
                snaps.append((self.num_timesteps, sb3_mean_layers(self.model)))
            return True

    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=Snapshot())
    seconds = time.perf_counter() - t0
    if not snaps or snaps[-1][0] != model.num_timesteps:
        snaps.append((model.num_timesteps, sb3_mean_layers(model)))
    model.save(out / "model.zip")
    curve = [(s, evaluate(policy_of(layers, s, seed))) for s, layers in snaps]
    policy_of(snaps[-1][1], snaps[-1][0], seed).write(out / "final.policy")
    return {"seconds": seconds, "env_steps": int(model.num_timesteps), "curve": curve}


def MeanPerPeriod(venv, repeat: int, fail: float = 0.0):
    """SB3's VecEnv `venv` learning the mean reward per control period of a decision, as our
    trainer does (`trainer/src/run.rs`: the env's reward sums the `repeat` periods a decision
    holds): the reward divided by `repeat`, plus `fail` on a step that failed (terminated, not
    cut by the episode's length). A decision an episode end cuts short held fewer periods,
    and its reward is divided by `repeat` all the same."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class Wrapper(VecEnvWrapper):
        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            rewards = rewards / repeat
            for i, done in enumerate(dones):
                if done and not infos[i].get("TimeLimit.truncated", False):
                    rewards[i] += fail
            return obs, rewards, dones, infos

    return Wrapper(venv)


def sb3_mean_layers(model) -> list:
    """An SB3 SAC actor's deterministic action as `(W, b)` pairs: its `latent_pi` layers, then
    its mean head `mu` (not `log_std`); with the [0, 1] action space SB3's mean action is
    `(tanh(mu(latent_pi(obs))) + 1) / 2`, a flight policy's form."""
    import torch.nn as nn

    actor = model.actor
    layers = [m for m in actor.latent_pi if isinstance(m, nn.Linear)] + [actor.mu]
    acts = [type(m).__name__ for m in actor.latent_pi if not isinstance(m, nn.Linear)]
    if any(a != "ReLU" for a in acts):
        raise ValueError(f"actor activations {acts}: a flight policy takes ReLU hidden layers")
    return [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) for m in layers]


def train_cleanrl(seed: int, steps: int, out: Path, hp: dict) -> dict:
    import torch

    sys.path.insert(0, str(HERE))
    from cleanrl_sac import sac

    torch.set_num_threads(1)
    actor, snaps, seconds = sac(
        env_id(), env_kwargs(), seed=seed, total_timesteps=steps, buffer_size=hp["buffer"],
        gamma=hp["gamma"], tau=hp["tau"], batch_size=hp["batch"], learning_starts=hp["warmup_steps"],
        policy_lr=hp["lr"], q_lr=hp["lr"], policy_frequency=1, hidden=hp["hidden"][0],
        snapshot_every=hp["eval_every"], reward_scale=1 / hp["action_repeat"],
        failure_reward=failure_bootstrap(hp),
    )
    torch.save(actor.state_dict(), out / "actor.pt")
    curve = [(s, evaluate(policy_of(layers, s, seed))) for s, layers in snaps]
    policy_of(snaps[-1][1], snaps[-1][0], seed).write(out / "final.policy")
    return {"seconds": seconds, "env_steps": steps, "curve": curve}


def train(args) -> None:
    out = Path(args.out) / args.lib / f"seed-{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    if args.lib == "ours":
        res = train_ours(args.seed, args.steps, out)
        res["hyperparameters"] = sac_settings(run_config(out))
    else:
        hp = sac_settings(reference_config(Path(args.out)))
        res = (train_sb3 if args.lib == "sb3" else train_cleanrl)(args.seed, args.steps, out, hp)
        res["hyperparameters"] = hp
    res.update(lib=args.lib, level=LEVEL, seed=args.seed, steps_asked=args.steps,
               us_per_step=1e6 * res["seconds"] / res["env_steps"], eval_seeds=EVAL_SEEDS)
    (out / "result.json").write_text(json.dumps(res, indent=1))
    last = res["curve"][-1][1]
    lv = LEVELS[LEVEL]
    print(f"{args.lib} seed {args.seed}: {res['env_steps']} steps in {res['seconds']:.1f} s "
          f"({res['us_per_step']:.0f} us/step); final return {last['return']:.2f}, "
          f"{lv['error_name']} {last[lv['error']]:.4f} m, failed {last['failed']}/{len(EVAL_SEEDS)}")


def report(args) -> None:
    from rliable import library as rly
    from rliable import metrics

    root = Path(args.out)
    res = {lib: [json.loads(p.read_text()) for p in sorted((root / lib).glob("seed-*/result.json"))]
           for lib in LIBS}
    res = {k: v for k, v in res.items() if v}
    if not res:
        sys.exit(f"no result.json under {root}: run `match.py train` first")
    # results written before `--level` are of the tether level
    levels = {r.get("level", "tether") for v in res.values() for r in v}
    if len(levels) != 1:
        sys.exit(f"{root} holds runs of the levels {sorted(levels)}: a report is of one level "
                 "(train each level into its own --out)")
    level = LEVELS[levels.pop()]
    err = level["error"]
    final = {k: np.array([[r["curve"][-1][1]["return"]] for r in v]) for k, v in res.items()}
    errs = {k: np.array([[r["curve"][-1][1][err]] for r in v]) for k, v in res.items()}
    iqm = lambda x: np.array([metrics.aggregate_iqm(x)])  # noqa: E731
    pt, ci = rly.get_interval_estimates(final, iqm, reps=args.reps)
    et, eci = rly.get_interval_estimates(errs, iqm, reps=args.reps)
    lines = [f"| library | seeds | env steps | IQM return [95 % CI] | IQM {level['error_name']} [m] [95 % CI] "
             "| failed episodes | wall clock per env step |", "|---|---|---|---|---|---|---|"]
    for k, v in res.items():
        steps = sorted({r["env_steps"] for r in v})
        us = np.array([r["us_per_step"] for r in v])
        fails = sum(r["curve"][-1][1]["failed"] for r in v)
        lines.append(
            f"| {label(k, level['name'])} | {len(v)} | {'/'.join(map(str, steps))} | {pt[k][0]:.2f} "
            f"[{ci[k][0][0]:.2f}, {ci[k][1][0]:.2f}] | {et[k][0]:.4f} [{eci[k][0][0]:.4f}, "
            f"{eci[k][1][0]:.4f}] | {fails} of {len(v) * len(EVAL_SEEDS)} | "
            f"{us.mean():.0f} us ({us.min():.0f}-{us.max():.0f}) |")
    pairs = {f"{a},{b}": (final[a], final[b]) for a in final for b in final if a != b and a == "ours"}
    if len(final) > 1 and "sb3" in final and "cleanrl" in final:
        pairs["sb3,cleanrl"] = (final["sb3"], final["cleanrl"])
    if pairs:
        poi, poi_ci = rly.get_interval_estimates(pairs, metrics.probability_of_improvement, reps=args.reps)
        lines.append("")
        lines.append("| P(X > Y) on the final return | estimate [95 % CI] |")
        lines.append("|---|---|")
        for k in pairs:
            a, b = k.split(",")
            lines.append(f"| {label(a, level['name'])} > {label(b, level['name'])} | {np.ravel(poi[k])[0]:.2f} "
                         f"[{np.ravel(poi_ci[k])[0]:.2f}, {np.ravel(poi_ci[k])[1]:.2f}] |")
    text = "\n".join(lines)
    print(text)
    (root / "report.md").write_text(text + "\n")
    if args.figure:
        figure(res, level, Path(args.figure), args.reps)


def figure(res: dict, level: dict, path: Path, reps: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import metrics
    from rliable import library as rly

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for k, v in res.items():
        every = v[0]["hyperparameters"]["eval_every"]
        # each run's evaluations on the grid of eval_every (ours evaluates at the first episode
        # end at or after each multiple: the grid point below it)
        grids = [{(s // every) * every: e for s, e in r["curve"]} for r in v]
        common = sorted(set.intersection(*(set(g) for g in grids)))
        for key, axis in (("return", ax), (level["error"], bx)):
            scores = np.array([[[g[s][key] for s in common]] for g in grids])  # [runs, 1, steps]
            fn = lambda x: np.array([metrics.aggregate_iqm(x[..., i]) for i in range(x.shape[-1])])  # noqa: E731
            pt, ci = rly.get_interval_estimates({k: scores}, fn, reps=reps)
            axis.plot(common, pt[k], label=label(k, level["name"]))
            axis.fill_between(common, ci[k][0], ci[k][1], alpha=0.2)
    ax.set(xlabel="env steps", ylabel="return on the evaluation set (IQM, 95 % CI)")
    bx.set(xlabel="env steps", ylabel=f"mean {level['error_name']} [m] (IQM, 95 % CI)", yscale="log")
    ax.legend()
    fig.suptitle(f"{level['env_id']} (scripts/match/{level['config'].name}), {len(EVAL_SEEDS)} "
                 "evaluation episodes, mean action")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    global BIN_DIR, LEVEL
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="one library at one seed")
    t.add_argument("--lib", choices=LIBS, required=True)
    t.add_argument("--seed", type=int, required=True)
    t.add_argument("--steps", type=int, required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--bin-dir", type=Path, help=f"the release binaries (default {BIN_DIR})")
    t.add_argument("--level", choices=LEVELS, default=LEVEL,
                   help="tether: ttfs/Tether-v0 (tether.toml); satellite: ttfs/Satellite-v0 with "
                        f"{TETHER_POLICY.relative_to(ROOT)} frozen (satellite.toml)")
    r = sub.add_parser("report", help="IQM, probability of improvement, learning curves")
    r.add_argument("--out", required=True)
    r.add_argument("--figure", help="PNG of the learning curves")
    r.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    args = ap.parse_args()
    BIN_DIR = (getattr(args, "bin_dir", None) or BIN_DIR).resolve()
    LEVEL = getattr(args, "level", LEVEL)
    args.out = str(Path(args.out).resolve())
    if getattr(args, "figure", None):
        args.figure = str(Path(args.figure).resolve())
    # tether.toml names its scenario relative to the checkout: the trainer and the env read it
    # from there.
    os.chdir(ROOT)
    train(args) if args.cmd == "train" else report(args)


if __name__ == "__main__":
    main()
