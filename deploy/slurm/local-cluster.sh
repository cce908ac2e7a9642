#!/usr/bin/env bash
# A one-machine Slurm cluster (munge, slurmctld, slurmd) for tests and trials of
# `pelletdemd --executor slurm`, with no systemd and no cgroups: everything lives under DIR.
#
#   deploy/slurm/local-cluster.sh start --dir DIR   starts it, waits until the node is idle and
#                                                   prints SLURM_CONF=DIR/slurm.conf
#   deploy/slurm/local-cluster.sh stop --dir DIR    stops what `start` started there
#   deploy/slurm/local-cluster.sh status --dir DIR  prints the node's state (exit 1 if down)
#
# Runs as root (slurmctld runs as SlurmUser=root here). Ports: $PELLETDEM_SLURM_PORT and the next
# one (default 16817, 16818). Exit status 2: the Slurm or munge packages are missing (a caller
# that skips without them tests for it); 1: the cluster did not come up (the logs are named).
set -euo pipefail

usage() { echo "usage: $0 start|stop|status --dir DIR" >&2; exit 64; }
[ $# -ge 1 ] || usage
cmd=$1; shift
dir=""
while [ $# -gt 0 ]; do
  case $1 in
    --dir) [ $# -ge 2 ] || usage; dir=$2; shift 2 ;;
    --dir=*) dir=${1#--dir=}; shift ;;
    *) usage ;;
  esac
done
[ -n "$dir" ] || usage
case $cmd in start|stop|status) ;; *) usage ;; esac

missing=()
for tool in munged mungekey munge slurmctld slurmd sinfo sbatch squeue scancel scontrol; do
  command -v "$tool" >/dev/null 2>&1 || [ -x "/usr/sbin/$tool" ] || missing+=("$tool")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "local-cluster: missing ${missing[*]} (apt-get install slurmctld slurmd slurm-client slurm-wlm-basic-plugins munge)" >&2
  exit 2
fi
PATH=$PATH:/usr/sbin

mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
conf=$dir/slurm.conf
export SLURM_CONF=$conf

# a pid file's process, if it is alive
alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

stop_one() {  # pidfile name
  local pidfile=$1 pid
  if alive "$pidfile"; then
    pid=$(cat "$pidfile")
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  fi
  rm -f "$pidfile"
}

if [ "$cmd" = stop ]; then
  # jobs first: slurmd's job steps are its children and would outlive it
  if alive "$dir/slurmctld.pid"; then scancel --full --quiet --user=root 2>/dev/null || true; fi
  stop_one "$dir/slurmd.pid"
  stop_one "$dir/slurmctld.pid"
  stop_one "$dir/munge/munged.pid"
  echo "local-cluster: stopped ($dir)"
  exit 0
fi

if [ "$cmd" = status ]; then
  alive "$dir/slurmctld.pid" || { echo "down"; exit 1; }
  sinfo -h -o %T
  exit 0
fi

if alive "$dir/slurmctld.pid"; then
  echo "local-cluster: already running in $dir" >&2
  echo "SLURM_CONF=$conf"
  exit 0
fi

port=${PELLETDEM_SLURM_PORT:-16817}
cpus=$(nproc)
mem_mb=$(awk '/MemTotal/ { m = int($2 / 1024) - 2048; if (m < 256) m = 256; print m }' /proc/meminfo)

# munge: its own key, socket and folders (munged wants its folders private)
mkdir -p "$dir/munge" "$dir/state" "$dir/spool" "$dir/log"
chmod 700 "$dir/munge"
[ -f "$dir/munge/munge.key" ] || mungekey -c -k "$dir/munge/munge.key" >/dev/null 2>&1
chmod 600 "$dir/munge/munge.key"
socket=$dir/munge/munge.socket
munged -f --socket="$socket" --key-file="$dir/munge/munge.key" --pid-file="$dir/munge/munged.pid" \
  --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munged.seed" >/dev/null 2>&1 &
for _ in $(seq 50); do munge -n --socket="$socket" 2>/dev/null | unmunge --socket="$socket" >/dev/null 2>&1 && break; sleep 0.1; done
if ! munge -n --socket="$socket" 2>/dev/null | unmunge --socket="$socket" >/dev/null 2>&1; then
  echo "local-cluster: munged did not start (see $dir/log/munged.log)" >&2
  exit 1
fi

cat > "$conf" <<CONF
# written by deploy/slurm/local-cluster.sh: one node, this machine, no cgroups
ClusterName=pelletdem-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire: a requeued job waits this long before it may start again (default 120 s)
AuthInfo=socket=$socket,cred_expire=10
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
MailProg=/bin/true
SchedulerType=sched/backfill
# quick turn-around for tests: the scheduler looks often, finished jobs leave after 30 s
SchedulerParameters=sched_interval=1,bf_interval=1
MinJobAge=30
KillWait=5
MaxArraySize=10001
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus Sockets=1 CoresPerSocket=$cpus ThreadsPerCore=1 RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
CONF

slurmctld -D -i -f "$conf" >"$dir/log/slurmctld.out" 2>&1 &
echo $! > "$dir/slurmctld.pid"
# the host is not called localhost: name the node explicitly
slurmd -D -N localhost -f "$conf" >"$dir/log/slurmd.out" 2>&1 &
echo $! > "$dir/slurmd.pid"

state=""
for _ in $(seq 150); do
  state=$(sinfo -h -o %T 2>/dev/null | head -1 || true)
  [ "$state" = idle ] && break
  sleep 0.2
done
if [ "$state" != idle ]; then
  echo "local-cluster: the node is '${state:-unreachable}', not idle (see $dir/log/slurmctld.log, $dir/log/slurmd.log)" >&2
  exit 1
fi
echo "SLURM_CONF=$conf"
