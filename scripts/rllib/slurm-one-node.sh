#!/usr/bin/env bash
# A one-node Slurm cluster on this host, to run scripts/rllib/ray.sbatch under a real
# slurmctld and slurmd: Debian's slurm-wlm and munge, a slurm.conf of this host's CPUs and
# memory (`slurmd -C`), one partition `ttfs`, no accounting, no cgroups (proctrack/linuxproc:
# it also runs in a container). Run as root:
#
#   bash scripts/rllib/slurm-one-node.sh          # install (once), write the config, start
#   bash scripts/rllib/slurm-one-node.sh stop     # stop slurmd, slurmctld and munged
#
# It overwrites /etc/slurm/slurm.conf: for a host with no other Slurm.
set -euo pipefail
CONF=/etc/slurm/slurm.conf

daemon_pid() { # the pid in pid file $1, if that process runs
    [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null && cat "$1"
}

if [ "${1:-start}" = stop ]; then
    for f in /run/slurmd.pid /run/slurmctld.pid /run/munge/munged.pid; do
        if p=$(daemon_pid "$f"); then kill "$p"; echo "stopped $(basename "$f" .pid) ($p)"; fi
    done
    exit
fi
[ "$(id -u)" = 0 ] || { echo "run as root: it installs packages and starts the daemons" >&2; exit 1; }
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y slurm-wlm munge
fi
[ -s /etc/munge/munge.key ] || { mungekey --create; chown munge:munge /etc/munge/munge.key; }
if ! daemon_pid /run/munge/munged.pid >/dev/null; then
    mkdir -p /run/munge && chown munge:munge /run/munge
    runuser -u munge -- munged
fi
munge -n | unmunge >/dev/null

host=$(hostname -s)
node=$(slurmd -C | head -1) # NodeName=HOST CPUs=.. Boards=.. ... RealMemory=..
mkdir -p /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat >"$CONF" <<CONF
# Written by scripts/rllib/slurm-one-node.sh: a one-node cluster on $host.
ClusterName=ttfs
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
$node State=UNKNOWN
PartitionName=ttfs Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
daemon_pid /run/slurmctld.pid >/dev/null || slurmctld
daemon_pid /run/slurmd.pid >/dev/null || slurmd
for _ in $(seq 30); do
    if sinfo -h -N -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
        sinfo -N -l
        exit 0
    fi
    sleep 1
done
echo "the node did not come up: see /var/log/slurm/slurmctld.log and slurmd.log" >&2
sinfo -N -l >&2 || true
exit 1
