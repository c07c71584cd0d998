#!/usr/bin/env bash
# CI: a real single-node Slurm on loopback (slurmctld, slurmd and munge from
# Debian's packages) runs a 4-job `neuroretract sweep` array; all 4 results
# must come back ok. Needs root (CI runs as root) and the release binary.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="$(pwd)/${CARGO_TARGET_DIR:-target}/release/neuroretract"
case "${CARGO_TARGET_DIR:-}" in /*) BIN="$CARGO_TARGET_DIR/release/neuroretract" ;; esac

install() {
  if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q >/dev/null
    apt-get install -y -q slurm-wlm munge >/dev/null
  fi
}
install
# `.ci/slurm_test.sh install`: the packages only (CI fetches them while
# cargo compiles).
if [ "${1:-}" = install ]; then exit 0; fi
[ -x "$BIN" ] || { echo "slurm_test: no binary at $BIN" >&2; exit 1; }

# munge: a key and the daemon.
mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
if [ ! -s /etc/munge/munge.key ]; then
  dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
chmod 0400 /etc/munge/munge.key
pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged

# A one-node cluster on this machine.
cpus=$(nproc)
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
conf_dir=/etc/slurm
mkdir -p "$conf_dir" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > "$conf_dir/slurm.conf" <<CONF
ClusterName=neuroretract-ci
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=ci Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
pgrep -x slurmctld >/dev/null || /usr/sbin/slurmctld
pgrep -x slurmd >/dev/null || /usr/sbin/slurmd -N localhost
for _ in $(seq 1 30); do
  if sinfo -h -o '%T' 2>/dev/null | grep -qE 'idle|mixed|allocated'; then break; fi
  sleep 1
done
sinfo

# The sweep: 4 jobs, submitted as an array.
work=$(mktemp -d)
cat > "$work/sweep.toml" <<'TOML'
preset = "variational"
seeds = [0, 1, 2, 3]
eval_episodes = 2
[grid]
"train.max_episodes" = [15]
TOML
"$BIN" sweep plan "$work/sweep.toml" --out "$work/sweep"
"$BIN" sweep slurm "$work/sweep" --mem-mb 500 --time-min 10
for _ in $(seq 1 300); do
  n=$(ls "$work/sweep/results" | wc -l)
  [ "$n" -ge 4 ] && break
  sleep 1
done
ls -l "$work/sweep/results"
for i in 0 1 2 3; do
  f="$work/sweep/results/$i.json"
  [ -s "$f" ] || { echo "slurm_test: job $i wrote no result" >&2; cat "$work"/sweep/logs/* >&2 || true; exit 1; }
  grep -q '"status":"ok"' "$f" || { echo "slurm_test: job $i failed: $(cat "$f")" >&2; exit 1; }
done
"$BIN" sweep report "$work/sweep"
echo "slurm_test: 4 of 4 array jobs ok"
