"""RLlib's SAC on ttfs/Tether-v0 with RLlib env runners on a Ray cluster.

    python scripts/rllib/train_sac.py --out DIR                      # a local Ray of its own
    python scripts/rllib/train_sac.py --address auto --out DIR       # the cluster `ray start` made
    sbatch scripts/rllib/ray.sbatch                                  # the same under Slurm

`ttfs.rllib.register()` makes the environment known to the workers; each of the
`--env-runners` env runners (Ray actors, one CPU each) steps its own ttfs env, and the learner
updates in this process. The settings are the match's (scripts/match/tether.toml, the trainer's
SAC defaults: 64-64 ReLU networks, learning rates 3e-4, gamma 0.99, tau 0.005, batch 256,
initial temperature 0.1, target entropy -dim(a)), but for the replay (RLlib's prioritised
episode buffer, its default) and the steps before learning starts (`--learning-starts`).
Training stops after the first iteration at or past `--env-steps` sampled env steps.

Each iteration prints one line (env steps sampled, learner updates, the mean return of the
episodes that ended, the losses), and DIR/result.json gets the last iteration's figures and the
cluster's nodes and CPUs as Ray saw them.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
ENV_ID = "ttfs/Tether-v0"


def figure(result: dict, *path, default=None):
    """The value at `path` in RLlib's nested result dict, or `default`."""
    for k in path:
        if not isinstance(result, dict) or k not in result:
            return default
        result = result[k]
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--address", help="the Ray cluster to join (`auto`: the one `ray start` made on "
                                      "this node); default: start a local Ray")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--env-runners", type=int, default=2)
    ap.add_argument("--env-steps", type=int, default=2000,
                    help="train until at least this many env steps are sampled (default 2000)")
    ap.add_argument("--learning-starts", type=int, default=1000)
    ap.add_argument("--episode-steps", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenario", type=Path, default=ROOT / "scripts" / "match" / "scenario.toml",
                    help="the scenario flown (default: the match's, the deployment with the "
                         "fault detector off)")
    args = ap.parse_args()
    if args.env_runners < 1:
        ap.error(f"--env-runners {args.env_runners}: give 1 or more (each is a Ray actor of one CPU)")
    if not args.scenario.is_file():
        ap.error(f"--scenario {args.scenario}: no such file")

    import ray
    from ray.rllib.algorithms.sac import SACConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    import ttfs.rllib

    args.out.mkdir(parents=True, exist_ok=True)
    # The workers run in other folders: they get absolute paths.
    env_config = {"episode_steps": args.episode_steps, "scenario": str(args.scenario.resolve())}
    # "local": a Ray of its own, not one a file in /tmp/ray names from an earlier cluster.
    ray.init(address=args.address or "local", include_dashboard=False, log_to_driver=True)
    ttfs.rllib.register()
    nodes = [n for n in ray.nodes() if n["Alive"]]
    cpus = ray.cluster_resources().get("CPU", 0)
    print(f"Ray {ray.__version__}: {len(nodes)} node(s) "
          f"({', '.join(sorted(n['NodeManagerAddress'] + ':' + str(n['NodeManagerPort']) for n in nodes))}), "
          f"{cpus:g} CPUs; the driver on {socket.gethostname()} (pid {os.getpid()})", flush=True)
    if cpus < args.env_runners:
        print(f"the cluster has {cpus:g} CPUs and {args.env_runners} env runners ask one each: "
              "give fewer --env-runners or more CPUs", file=sys.stderr)
        return 1

    config = (
        SACConfig()
        .environment(ENV_ID, env_config=env_config)
        .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=1,
                     num_cpus_per_env_runner=1)
        .learners(num_learners=0)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[64, 64], fcnet_activation="relu"))
        .training(
            gamma=0.99,
            tau=0.005,
            actor_lr=3e-4,
            critic_lr=3e-4,
            alpha_lr=3e-4,
            initial_alpha=0.1,
            target_entropy="auto",
            train_batch_size_per_learner=256,
            num_steps_sampled_before_learning_starts=args.learning_starts,
        )
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    # Which Ray node each env runner (a Ray actor) runs on, and the process stepping its env.
    where = algo.env_runner_group.foreach_env_runner(
        lambda r: (ray.get_runtime_context().get_node_id()[:8], os.getpid()), local_env_runner=False,
    )
    for i, (node, pid) in enumerate(where, 1):
        print(f"env runner {i}: Ray node {node}, pid {pid}", flush=True)
    started = time.monotonic()
    result, it = {}, 0
    try:
        while True:
            it += 1
            t0 = time.monotonic()
            result = algo.train()
            steps = figure(result, "env_runners", "num_env_steps_sampled_lifetime", default=0)
            updates = figure(result, "learners", "default_policy", "num_module_steps_trained_lifetime")
            ret = figure(result, "env_runners", "episode_return_mean")
            losses = {k: figure(result, "learners", "default_policy", k)
                      for k in ("qf_loss", "policy_loss", "alpha_value")}
            print(f"iteration {it}: {time.monotonic() - t0:.1f} s, env steps sampled {steps}, "
                  f"samples trained on {updates}, episode return mean {ret}, "
                  + ", ".join(f"{k} {v:.4g}" if isinstance(v, (int, float)) else f"{k} {v}"
                              for k, v in losses.items()), flush=True)
            if steps >= args.env_steps:
                break
        runners = algo.env_runner_group.num_healthy_remote_workers()
    finally:
        algo.stop()
    summary = {
        "ray": ray.__version__,
        "env": ENV_ID,
        "env_config": env_config,
        "env_runners": args.env_runners,
        "healthy_env_runners": runners,
        "nodes": len(nodes),
        "env_runner_nodes": sorted({node for node, _ in where}),
        "cpus": cpus,
        "iterations": it,
        "wall_s": round(time.monotonic() - started, 1),
        "env_steps_sampled": figure(result, "env_runners", "num_env_steps_sampled_lifetime"),
        "samples_trained": figure(result, "learners", "default_policy", "num_module_steps_trained_lifetime"),
        "episode_return_mean": figure(result, "env_runners", "episode_return_mean"),
        "episodes": figure(result, "env_runners", "num_episodes_lifetime"),
    }
    (args.out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
