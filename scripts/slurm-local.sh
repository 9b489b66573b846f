#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, for trying and testing the job-array
# scripts of docs/cluster.md (scripts/slurm/) with the real scheduler.
#
#   scripts/slurm-local.sh start     # install (if missing), configure, start; wait until idle
#   export SLURM_CONF=/tmp/harvest-twin-slurm/slurm.conf   # start prints this line
#   sbatch ... ; squeue ; sinfo
#   scripts/slurm-local.sh stop      # stop exactly the daemons that start started
#
# It installs Debian's slurm-wlm and munge when they are missing (as root, with
# apt-get; otherwise it says how and exits with status 3). Everything it writes is under
# one folder, $HARVEST_TWIN_SLURM_DIR (default /tmp/harvest-twin-slurm): slurm.conf, its
# own munge key and socket, the controller's state, the daemons' spool, logs and pid
# files. No system file is written, and a system Slurm or munge keeps running: the
# daemons here use their own socket and ports ($HARVEST_TWIN_SLURM_PORT and the next
# one, default 6917 and 6918). The node is this machine with all its CPUs, and jobs run
# as the user who submits them; the daemons run as root (`start` needs root).
#
# Configuration (the smallest that runs job arrays and dependencies on one machine):
# ProctrackType=proctrack/linuxproc, TaskPlugin=task/none (no cgroups needed),
# SelectType=select/cons_tres with CR_CPU, no accounting database.
set -euo pipefail

dir="${HARVEST_TWIN_SLURM_DIR:-${TMPDIR:-/tmp}/harvest-twin-slurm}"
port="${HARVEST_TWIN_SLURM_PORT:-6917}"
conf="$dir/slurm.conf"
say() { echo "slurm-local: $*" >&2; }

# A daemon's pid from its pid file, if that process is alive and is the daemon started
# with this folder's configuration (a stale pid file or a reused pid is not).
live_pid() {
  local pidfile="$1" pid
  [ -s "$pidfile" ] || return 1
  pid="$(cat "$pidfile")"
  [ -r "/proc/$pid/cmdline" ] || return 1
  tr '\0' ' ' <"/proc/$pid/cmdline" | grep -qF -- "$dir/" || return 1
  echo "$pid"
}

install_if_missing() {
  if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v sbatch >/dev/null && command -v munged >/dev/null; then
    return 0
  fi
  if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    say "Slurm is not installed; install it with 'sudo apt-get install slurm-wlm munge' and run this again as root."
    exit 3
  fi
  say "installing slurm-wlm and munge (apt-get)..."
  export DEBIAN_FRONTEND=noninteractive
  if ! apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1; then
    apt-get update -qq >/dev/null && apt-get install -y -qq slurm-wlm munge >/dev/null
  fi
}

write_conf() {
  local host cpus mem_mb
  host="$(hostname -s)"
  cpus="$(nproc --all)"
  # Leave 1 GiB (at least half) of the memory to the system.
  mem_mb="$(awk '/^MemTotal:/ { m = int($2 / 1024); r = m - 1024; if (r < m / 2) r = int(m / 2); print r }' /proc/meminfo)"
  cat >"$conf" <<EOF
# Written by scripts/slurm-local.sh: a single-node cluster of this machine.
ClusterName=harvesttwin
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
SwitchType=switch/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
KillWait=5
InactiveLimit=0
MinJobAge=600
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start() {
  install_if_missing
  if [ "$(id -u)" != 0 ]; then
    say "the Slurm daemons run as root here: run 'sudo $0 start'."
    exit 3
  fi
  if live_pid "$dir/slurmctld.pid" >/dev/null || live_pid "$dir/slurmd.pid" >/dev/null || live_pid "$dir/munge/munged.pid" >/dev/null; then
    say "already running from $dir (stop it with '$0 stop')"
  else
    rm -rf "$dir/state" "$dir/spool"
    mkdir -p -m 0700 "$dir" "$dir/munge"
    mkdir -p "$dir/state" "$dir/spool" "$dir/log"
    chmod 0755 "$dir"
    [ -s "$dir/munge/munge.key" ] || { dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none; chmod 0600 "$dir/munge/munge.key"; }
    write_conf
    munged --force --socket="$dir/munge/munge.socket" --key-file="$dir/munge/munge.key" \
      --pid-file="$dir/munge/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munged.seed"
    slurmctld -f "$conf"
    slurmd -f "$conf"
  fi
  local state=""
  for _ in $(seq 1 120); do
    state="$(SLURM_CONF="$conf" sinfo -h -N -o %T 2>/dev/null | head -n 1 || true)"
    [ "$state" = idle ] && break
    sleep 0.5
  done
  if [ "$state" != idle ]; then
    say "the node did not become idle within 60 s (state: '${state:-no answer}'); see $dir/log/"
    stop
    exit 1
  fi
  say "node $(hostname -s) idle with $(nproc --all) CPUs; configuration in $conf"
  echo "export SLURM_CONF=$conf"
}

stop() {
  local name pid stopped=0
  for name in slurmd slurmctld munge/munged; do
    if pid="$(live_pid "$dir/$name.pid")"; then
      kill -TERM "$pid" 2>/dev/null || true
      for _ in $(seq 1 50); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.2
      done
      kill -KILL "$pid" 2>/dev/null || true
      stopped=$((stopped + 1))
    fi
  done
  say "stopped $stopped daemon(s) started from $dir"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  *)
    echo "usage: $0 start|stop   (folder: $dir)" >&2
    exit 2
    ;;
esac
