#!/usr/bin/env bash
# RLlib's SAC on ttfs under Slurm: one job holds a Ray cluster (a head and its workers) and the
# training driver (scripts/rllib/train_sac.py).
#
#   sbatch scripts/rllib/ray.sbatch                       # from the checkout's root
#   sbatch --nodes=4 --ntasks-per-node=1 --cpus-per-task=8 scripts/rllib/ray.sbatch --env-runners 30
#
# Slurm task 0 runs the Ray head (`ray start --head`), every other task a Ray worker node
# (`ray start --address HEAD`) with the task's CPUs; the batch script then runs the driver
# against that cluster (`--address auto`), which spreads the env runners over the nodes' CPUs,
# and stops the Ray nodes when it ends. Arguments after the script go to train_sac.py.
# The default below is a head and one worker node of one CPU each (both fit on one 2-CPU
# host): the two env runners run one on each. PYTHON is the interpreter of a venv with Ray's
# RLlib, torch and the ttfs wheel (default /work/venv-ray/bin/python); OUT the output folder.
#SBATCH --job-name=ttfs-rllib
#SBATCH --ntasks=2
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=ttfs-rllib-%j.log
set -euo pipefail
PYTHON=${PYTHON:-/work/venv-ray/bin/python}
OUT=${OUT:-out/rllib/$SLURM_JOB_ID}
: "${SLURM_JOB_ID:?submit with sbatch, or run scripts/rllib/train_sac.py directly}"
RAY=$(dirname "$PYTHON")/ray
[ -x "$RAY" ] || { echo "$RAY is missing: pip install \"ray[rllib]\" into $(dirname "$(dirname "$PYTHON")")" >&2; exit 1; }

nodes=($(scontrol show hostnames "$SLURM_JOB_NODELIST"))
# The batch script runs on the allocation's first node, where task 0 (the head) runs.
head_ip=$(hostname -I | awk '{print $1}')
# Not RAY_ADDRESS: `ray start --head` would take it for a cluster to join.
export HEAD_ADDRESS=$head_ip:${RAY_PORT:-6379}
want=$((SLURM_NTASKS * SLURM_CPUS_PER_TASK))
# Token authentication with a token of this job's own (Ray's default takes ~/.ray/auth_token
# on the head, which `ray status` and the workers need too): OUT is on the shared file system
# of a cluster, as the log is.
mkdir -p "$OUT" && OUT=$(cd "$OUT" && pwd)
(umask 077; "$PYTHON" -c 'import secrets; print(secrets.token_hex(32))' >"$OUT/ray-auth-token")
export RAY_AUTH_MODE=token RAY_AUTH_TOKEN_PATH=$OUT/ray-auth-token
echo "job $SLURM_JOB_ID: $SLURM_NTASKS tasks on ${nodes[*]}, $SLURM_CPUS_PER_TASK CPU(s) each;" \
    "the Ray head on $(hostname -s) ($HEAD_ADDRESS)"

cpus() { # the CPUs the Ray cluster has, 0 while there is none
    { "$RAY" status --address "$HEAD_ADDRESS" 2>/dev/null || true; } |
        awk '/ CPU$/ {split($1, a, "/"); print int(a[2]); f=1} END {if (!f) print 0}'
}
# One Ray node per Slurm task, each in the foreground of its task (--block): task 0 the head,
# the others workers that join it once it answers. The object store is small: the replay
# buffer lives in the driver.
export RAY SLURM_CPUS_PER_TASK
srun --overlap --kill-on-bad-exit=1 bash -c '
    store=$((200 * 1024 * 1024))
    if [ "$SLURM_PROCID" = 0 ]; then
        exec "$RAY" start --head --node-ip-address="${HEAD_ADDRESS%:*}" --port="${HEAD_ADDRESS#*:}" \
            --num-cpus="$SLURM_CPUS_PER_TASK" --num-gpus=0 --object-store-memory=$store \
            --include-dashboard=false --block
    fi
    for _ in $(seq 60); do "$RAY" status --address "$HEAD_ADDRESS" >/dev/null 2>&1 && break; sleep 2; done
    exec "$RAY" start --address="$HEAD_ADDRESS" --num-cpus="$SLURM_CPUS_PER_TASK" --num-gpus=0 \
        --object-store-memory=$store --block' &
ray_step=$!
have=0
for _ in $(seq 90); do
    have=$(cpus)
    [ "$have" -ge "$want" ] && break
    kill -0 $ray_step 2>/dev/null || break
    sleep 2
done
echo "Ray cluster: $have of $want CPUs joined"
"$RAY" status --address "$HEAD_ADDRESS" | sed -n '/Node status/,/Demands/p'
if [ "$have" -lt "$want" ]; then
    echo "the Ray nodes did not all come up: see the Ray logs in /tmp/ray/session_latest/logs" >&2
    kill $ray_step 2>/dev/null || true
    exit 1
fi

status=0
"$PYTHON" scripts/rllib/train_sac.py --address "$HEAD_ADDRESS" --out "$OUT" "$@" || status=$?
# Ends the step: Slurm signals every task, and each `ray start --block` stops its node.
kill $ray_step 2>/dev/null || true
wait $ray_step 2>/dev/null || true
exit "$status"
