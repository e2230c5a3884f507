#!/usr/bin/env bash
# A one-node Slurm of its own, for tests and demos on one machine: sourced, then
#
#   slurm_up WORK
#
# starts munged (a key and a socket of its own), slurmctld and slurmd (ports of their own, so
# another Slurm on the machine is not in the way) with their state, logs and configuration in
# WORK, exports SLURM_CONF, waits for the node to be idle, and stops the three daemons by their
# pids when the sourcing shell exits. As root on these machines, `ProctrackType=proctrack/linuxproc`
# and `TaskPlugin=task/none` need no cgroups. Fails with a clear message when Slurm is missing
# or does not start. Needs Debian's `slurm-wlm` and `munge` (scripts/setup.sh installs them).

fail() { echo "slurm: $*" >&2; exit 1; }

slurm_pids=()
# Stops the daemons slurm_up started, by their pids (TERM, then KILL after 5 s).
slurm_down() {
  for p in "${slurm_pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${slurm_pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null || true
  done
  slurm_pids=()
}

# The pid in file $1, waited for; $2 names the daemon, $3 its log.
slurm_pid_of() {
  for _ in $(seq 100); do [ -s "$1" ] && { cat "$1"; return; }; sleep 0.1; done
  fail "$2 did not start (no $1); its log: $3"
}

slurm_up() {
  local work="$1"
  for b in munged slurmctld slurmd sbatch scontrol squeue sinfo; do
    command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] ||
      fail "$b is not installed: run 'bash scripts/setup.sh' (it installs Debian's slurm-wlm and munge)"
  done
  export PATH="$PATH:/usr/sbin"
  mkdir -p "$work"/{munge,run,state,spool,log}
  # munged wants its key private and its socket's folder open to all.
  chmod 700 "$work/munge"; chmod 755 "$work" "$work/run"

  trap slurm_down EXIT

  # munge, with a key of its own and its socket here.
  head -c 1024 /dev/urandom > "$work/munge/key"; chmod 400 "$work/munge/key"
  munged --key-file="$work/munge/key" --socket="$work/run/munge.socket" --pid-file="$work/munge/pid" \
    --log-file="$work/munge/log" --seed-file="$work/munge/seed" ||
    fail "munged did not start: $(tail -n 3 "$work/munge/log" 2>/dev/null)"
  slurm_pids+=("$(slurm_pid_of "$work/munge/pid" munged "$work/munge/log")")

  # Ports of their own, so that another Slurm on this machine is not in the way.
  local port host user
  port=$((20000 + RANDOM % 20000))
  host=$(hostname -s)
  user=$(id -un)
  cat > "$work/slurm.conf" <<CONF
ClusterName=lpnn
SlurmctldHost=$host
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
AuthInfo=socket=$work/run/munge.socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
SlurmctldPort=$port
SlurmdPort=$((port + 1))
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerParameters=sched_interval=1
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$work/slurm.conf"
  slurmctld -f "$SLURM_CONF" || fail "slurmctld did not start: $(tail -n 5 "$work/log/slurmctld.log" 2>/dev/null)"
  slurm_pids+=("$(slurm_pid_of "$work/slurmctld.pid" slurmctld "$work/log/slurmctld.log")")
  slurmd -f "$SLURM_CONF" || fail "slurmd did not start: $(tail -n 5 "$work/log/slurmd.log" 2>/dev/null)"
  slurm_pids+=("$(slurm_pid_of "$work/slurmd.pid" slurmd "$work/log/slurmd.log")")
  for _ in $(seq 100); do
    [ "$(sinfo -h -o %t 2>/dev/null)" = "idle" ] && break
    sleep 0.2
  done
  [ "$(sinfo -h -o %t 2>/dev/null)" = "idle" ] ||
    fail "the Slurm node is not idle ($(sinfo -h -o %t 2>&1)); logs in $work/log"
  echo "slurm: munged, slurmctld, slurmd up (pids ${slurm_pids[*]}), port $port"
}
