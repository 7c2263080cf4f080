#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for the Slurm executor's
# tests (no systemd needed):
#   scripts/slurm-local.sh install # the Debian packages (scripts/setup.sh runs it)
#   scripts/slurm-local.sh start   # start the daemons, wait until the node is idle
#   scripts/slurm-local.sh stop    # cancel jobs, stop what start started
#   scripts/slurm-local.sh env     # print the export line clients need
# State lives in $LAGVAE_SLURM_DIR (default /tmp/lagvae-slurm): slurm.conf,
# logs, pids. Clients need SLURM_CONF=$LAGVAE_SLURM_DIR/slurm.conf.
# `start` never installs anything (the tests call it); see docs/sweeps.md.
set -euo pipefail
dir="${LAGVAE_SLURM_DIR:-/tmp/lagvae-slurm}"
conf="$dir/slurm.conf"
say() { echo "[slurm-local] $*" >&2; }
sudo_cmd=""
if [ "$(id -u)" -ne 0 ]; then sudo_cmd="sudo"; fi

alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

install() {
  local missing=()
  for p in slurmctld slurmd slurm-client munge; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    say "installing ${missing[*]}"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
}

write_conf() {
  local host mem hw
  host="$(hostname -s)"
  mem=$(awk '/MemTotal/ {printf "%d", $2 / 1024 * 0.85}' /proc/meminfo)
  # slurmd -C prints this machine's hardware line; keep its topology fields.
  hw=$(slurmd -C 2>/dev/null | head -1 | tr ' ' '\n' | grep -E '^(CPUs|Boards|SocketsPerBoard|CoresPerSocket|ThreadsPerCore)=' | tr '\n' ' ')
  mkdir -p "$dir/state" "$dir/spool"
  cat >"$conf" <<EOF
# Written by scripts/slurm-local.sh: a single-node cluster on $host.
ClusterName=lagvae
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/%n
SlurmctldPidFile=$dir/slurmctld.pidfile
SlurmdPidFile=$dir/slurmd.pidfile
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/state/jobcomp.log
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
MinJobAge=600
SchedulerParameters=batch_sched_delay=0,sched_interval=2,sched_min_interval=100000
DependencyParameters=kill_invalid_depend
NodeName=$host NodeAddr=127.0.0.1 $hw RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
}

installed() {
  for p in slurmctld slurmd slurm-client munge; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || return 1
  done
}

start() {
  if ! installed; then
    say "Slurm is not installed: run scripts/setup.sh (or scripts/slurm-local.sh install) first"
    exit 1
  fi
  mkdir -p "$dir"
  export SLURM_CONF="$conf"
  if alive "$dir/slurmctld.pid" && alive "$dir/slurmd.pid"; then
    say "already running ($conf)"
  else
    write_conf
    # munge: as the munge user (as root it refuses its seed directory).
    mkdir -p /run/munge && chown munge:munge /run/munge && chmod 0755 /run/munge
    [ -f /etc/munge/munge.key ] || mungekey >/dev/null 2>&1 || /usr/sbin/mungekey
    if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
      su -s /bin/sh munge -c 'exec /usr/sbin/munged'
      echo started >"$dir/munged.started"
      for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
    fi
    setsid slurmctld -D -i -f "$conf" >"$dir/slurmctld.log" 2>&1 </dev/null &
    echo $! >"$dir/slurmctld.pid"
    setsid slurmd -D -f "$conf" >"$dir/slurmd.log" 2>&1 </dev/null &
    echo $! >"$dir/slurmd.pid"
  fi
  local host
  host="$(hostname -s)"
  for _ in $(seq 300); do
    if [ "$(sinfo -h -n "$host" -o %T 2>/dev/null)" = idle ]; then
      say "node $host idle; clients: export SLURM_CONF=$conf"
      return 0
    fi
    sleep 0.2
  done
  say "the node did not become idle in 60 s; logs in $dir"
  tail -5 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
  return 1
}

stop() {
  export SLURM_CONF="$conf"
  if alive "$dir/slurmctld.pid"; then
    scancel --user="$(id -un)" 2>/dev/null || true
    sleep 1
  fi
  for d in slurmd slurmctld; do
    if alive "$dir/$d.pid"; then
      kill "$(cat "$dir/$d.pid")" 2>/dev/null || true
    fi
  done
  for d in slurmd slurmctld; do
    for _ in $(seq 50); do alive "$dir/$d.pid" || break; sleep 0.1; done
    alive "$dir/$d.pid" && kill -9 "$(cat "$dir/$d.pid")" 2>/dev/null || true
    rm -f "$dir/$d.pid"
  done
  # Jobs' step daemons outlive slurmd.
  pkill -f "slurmstepd.*$dir" 2>/dev/null || true
  if [ -f "$dir/munged.started" ]; then
    pkill -x munged 2>/dev/null || true
    rm -f "$dir/munged.started"
  fi
  say "stopped"
}

case "${1:-}" in
  install) install ;;
  start) start ;;
  stop) stop ;;
  env) echo "export SLURM_CONF=$conf" ;;
  *) echo "usage: $0 install|start|stop|env" >&2; exit 2 ;;
esac
