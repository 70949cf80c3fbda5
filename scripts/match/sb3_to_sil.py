"""An SB3 SAC actor flies in SIL: its mean network becomes a flight `.policy`
(`ttfs.Policy.from_layers` from its NumPy weights, with the env's Eq. (13) bounds and Eq. (14)
ranges as the trainer writes them), `sil run --tether-policy FILE` flies it, and the reel
commands its learned terms gave are compared with the same actor's PyTorch forward on the
observations the controller formed.

    python scripts/match/sb3_to_sil.py MODEL.zip --out DIR      # an SB3 SAC model of ttfs/Tether-v0
    python scripts/match/sb3_to_sil.py --train 6000 --out DIR   # train one first (direct law)

The run log (DIR/sil/run.mcap) gives per control period the state the controller flew on
(`/measurement`; `/estimate` with the navigation filter on), the reference and the applied
command's learned part (`learned.nu1` .. `nu3`: the command less PD). `Policy.observe` forms
the controller's observation from them (the controller's own Eq. 13,
`controller::core::normalise`; the controller's forward on it is compared too), PyTorch runs
the SB3 actor on it (`actor(obs, deterministic=True)` in [-1, 1], taken to [0, 1] by SB3's
`unscale_action`) and the Eq. (14) map gives nu_l. The script prints the largest difference
over the periods where the tether policy flew (policy active, inside its envelope) and exits 1
above 1e-5 V.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import ttfs

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE))
from match import CONFIG, ENV_ID, env_kwargs, sb3_mean_layers  # noqa: E402

TOLERANCE = 1e-5
#: `msgs::command_flags::TETHER_FAULT_DETECTED`: the fault detector found a reel or length
#: sensor failing, and PD alone flies the reels from then on (no tether policy term).
TETHER_FAULT_DETECTED = 1 << 7


def read_log(path: Path) -> dict:
    from mcap.reader import make_reader

    topics = ("/measurement", "/estimate", "/reference", "/command")
    by = {t: {} for t in topics}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(topics)):
            m = json.loads(message.data)
            by[channel.topic][m["step"]] = m
    return by


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", nargs="?", help="an SB3 SAC model (.zip) trained on ttfs/Tether-v0 with tether.toml")
    ap.add_argument("--train", type=int, metavar="STEPS", help="train an SB3 SAC of STEPS env steps first")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--bin-dir", type=Path, default=ROOT / "target" / "release",
                    help="where sil, plant-sim and controller are (default: target/release)")
    ap.add_argument("--no-fault-detection", action="store_true",
                    help="fly scenarios/deployment.toml with [fault_detection] enabled = false "
                         "(written to DIR/scenario.toml): the policy's term in every period")
    args = ap.parse_args()
    if (args.model is None) == (args.train is None):
        ap.error("give an SB3 model file or --train STEPS, one of them")

    import torch
    from stable_baselines3 import SAC

    from ttfs.sb3 import VecEnv

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.train is not None:
        env = VecEnv(ENV_ID, num_envs=1, **env_kwargs())
        model = SAC("MlpPolicy", env, learning_starts=min(5000, args.train // 2),
                    policy_kwargs={"net_arch": [64, 64]}, seed=args.seed, device="cpu")
        model.learn(args.train)
        model.save(out / "model.zip")
        print(f"trained SB3 SAC for {model.num_timesteps} steps on {ENV_ID} ({CONFIG.name}): {out / 'model.zip'}")
    else:
        model = SAC.load(args.model, device="cpu")

    single = gym.make(ENV_ID, **env_kwargs()).unwrapped
    if single.law != "direct":
        sys.exit(f"{CONFIG} flies the {single.law} law; this check compares the direct law's nu_l")
    policy = ttfs.Policy.from_layers("tether", sb3_mean_layers(model), single.bounds(), law=single.law,
                                     seed=args.seed, steps=int(model.num_timesteps),
                                     trainer_version="stable-baselines3 SAC (scripts/match)")
    policy.verify(role="tether")
    pfile = out / "sb3-tether.policy"
    policy.write(pfile)
    print(f"wrote {pfile} (hash {policy.hash:08x}, {policy.sizes}, law {policy.law})")

    sil = args.bin_dir / "sil"
    if not sil.exists():
        sys.exit(f"{sil} is missing: cargo build --release -p sil -p campaign -p controller "
                 "(or give --bin-dir)")
    run = out / "sil"
    cmd = [str(sil), "run", "--tether-policy", str(pfile), "--out", str(run), "--force", "--quiet"]
    if args.no_fault_detection:
        scenario = out / "scenario.toml"
        base = (ROOT / "scenarios" / "deployment.toml").read_text()
        scenario.write_text(base + "\n[fault_detection]\nenabled = false\n")
        cmd += ["--scenario", str(scenario)]
    print("$ " + " ".join(cmd))
    rc = subprocess.run(cmd).returncode
    summary = json.loads((run / "summary.json").read_text())
    print(f"sil run exited {rc} (passed: {summary.get('passed')}), {summary.get('steps')} steps")

    log = read_log(run / "run.mcap")
    steps = sorted(log["/command"])
    cmd = log["/command"]
    flown = [k for k in steps if cmd[k]["policy_active"] and not cmd[k]["tether_outside_envelope"]
             and not cmd[k]["monitor_tripped"] and not cmd[k]["safe_mode"]
             and not cmd[k]["flags"] & TETHER_FAULT_DETECTED]
    fault = next((k for k in steps if cmd[k]["flags"] & TETHER_FAULT_DETECTED), None)
    if fault is not None:
        print(f"the fault detector flagged a reel at step {fault} (t = {cmd[fault]['t']:.2f} s): "
              "PD alone flew the reels from then on")
    if not flown:
        print("FAILED: the tether policy flew no control period")
        return 1
    seen = "/estimate" if all(log["/estimate"].get(k, {}).get("x1") is not None for k in flown) else "/measurement"
    states = np.array([[log[seen][k][f] for f in ttfs.policy.STATE_FIELDS] for k in flown])
    refs = np.array([[log["/reference"][k][f] for f in ttfs.policy.REFERENCE_FIELDS] for k in flown])
    nu_sil = np.array([[log["/command"][k]["learned"][f"nu{j}"] for j in (1, 2, 3)] for k in flown])

    obs = policy.observe(states, refs)
    with torch.no_grad():
        y = model.actor(torch.as_tensor(obs), deterministic=True).numpy().astype(np.float64)
    a = model.policy.unscale_action(y)  # SB3's [-1, 1] -> the env's [0, 1]
    _, _, act_min, act_max = single.bounds()
    nu_torch = act_min + a * (act_max - act_min)
    diff = np.abs(nu_torch - nu_sil)
    flight = policy.forward(obs).astype(np.float64)
    kernel = np.abs(flight - a).max()
    worst = int(np.argmax(diff.max(axis=1)))
    print(f"{len(flown)} of {len(steps)} control periods flew the tether policy (its term in the "
          f"command; the state from {seen})")
    print(f"max |nu_l(SIL) - nu_l(PyTorch)| = {diff.max():.3e} V (mean {diff.mean():.3e} V; "
          f"worst at step {flown[worst]}: SIL {nu_sil[worst].round(6).tolist()}, PyTorch {nu_torch[worst].round(6).tolist()})")
    print(f"max |a(controller forward) - a(PyTorch)| on the same observations = {kernel:.3e}")
    if diff.max() > TOLERANCE:
        print(f"FAILED: above {TOLERANCE} V")
        return 1
    print(f"within {TOLERANCE} V")
    return 0


if __name__ == "__main__":
    sys.exit(main())
