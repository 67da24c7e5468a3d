#!/usr/bin/env bash
# Starts or stops a throwaway Slurm cluster on loopback for tests/slurm (after the tested recipe
# in ../shared/slurm-local, trimmed to what the test needs: munge auth, N slurmd nodes):
#   cluster.sh start DIR [NODES]   munged -> slurmctld -> NODES x slurmd; waits until all idle;
#                                  writes DIR/env.sh (SLURM_CONF) and DIR/run/pids
#   cluster.sh stop DIR            cancels jobs, stops every daemon by its recorded PID
# Exit 0 = done; start exits 1 with the log tails (having stopped what it started) on failure.
# Ports: AF_SLURM_CTLD_PORT (default 16817), nodes from AF_SLURM_SLURMD_PORT (16818).
set -uo pipefail
set +m # no job control: `setsid CMD &` execs in place, so $! is the daemon's own PID
export PATH="$PATH:/usr/sbin:/sbin"
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cmd=${1:?usage: cluster.sh start|stop DIR [NODES]}
DIR=${2:?usage: cluster.sh start|stop DIR [NODES]}
NODES=${3:-2}
CTLD_PORT=${AF_SLURM_CTLD_PORT:-16817}
SLURMD_PORT=${AF_SLURM_SLURMD_PORT:-16818}
export SLURM_CONF=$DIR/etc/slurm.conf
log() { printf '[cluster %s] %s\n' "$(date +%T)" "$*" >&2; }
alive() {
  [ -n "$1" ] && [ -r "/proc/$1/stat" ] || return 1
  local st
  st=$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null) || return 1
  [ -n "$st" ] && [ "$st" != Z ]
}
# ours PID: alive and its command line names DIR (a recycled PID is never signalled)
ours() { alive "$1" && { tr '\0' ' ' <"/proc/$1/cmdline"; } 2>/dev/null | grep -qF -- "$DIR/"; }

stop() {
  [ -f "$DIR/run/pids" ] || return 0
  local ctld jobs name pid i rc=0
  ctld=$(awk '$1 == "slurmctld" {print $2}' "$DIR/run/pids")
  if ours "$ctld"; then
    jobs=$(squeue -h -o %A 2>/dev/null | sort -u | tr '\n' ' ')
    if [ -n "${jobs// /}" ]; then
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null
      for ((i = 0; i < 75; i++)); do [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break; sleep 0.2; done
    fi
  fi
  while read -r name pid; do
    ours "$pid" || continue
    kill -TERM "$pid" 2>/dev/null
    for ((i = 0; i < 75; i++)); do alive "$pid" || break; sleep 0.2; done
    if alive "$pid"; then
      log "$name (pid $pid) ignored SIGTERM: SIGKILL"
      kill -KILL "$pid" 2>/dev/null
      sleep 0.5
    fi
    alive "$pid" && rc=1
  done < <(tac "$DIR/run/pids")
  # slurmstepd left behind by a killed slurmd: found by our SLURM_CONF in its environment
  for p in /proc/[0-9]*; do
    [ "$(cat "$p/comm" 2>/dev/null)" = slurmstepd ] || continue
    { tr '\0' '\n' <"$p/environ"; } 2>/dev/null | grep -qxF "SLURM_CONF=$SLURM_CONF" || continue
    kill -KILL "${p#/proc/}" 2>/dev/null
  done
  [ "$rc" = 0 ] && mv "$DIR/run/pids" "$DIR/run/pids.stopped"
  return "$rc"
}

die() {
  log "ERROR: $*"
  for f in "$DIR"/log/*; do [ -f "$f" ] && { echo "---- $f" >&2; tail -n 15 "$f" >&2; }; done
  stop
  exit 1
}
# wait_for SECONDS WHAT "PIDS" CMD...: polls CMD every 0.2 s; gives up when a PID exits
wait_for() {
  local secs=$1 what=$2 pids=$3 p
  shift 3
  local deadline=$(($(date +%s) + secs))
  until "$@" >/dev/null 2>&1; do
    for p in $pids; do alive "$p" || die "pid $p exited while waiting for $what"; done
    [ "$(date +%s)" -lt "$deadline" ] || die "timed out after ${secs}s waiting for $what"
    sleep 0.2
  done
}
start_daemon() { # NAME LOG CMD...: own session, no terminal, output to LOG
  local name=$1 logf=$2
  shift 2
  setsid "$@" </dev/null >>"$logf" 2>&1 &
  echo "$name $!" >>"$DIR/run/pids"
  PIDS+=" $!"
}

case $cmd in
stop)
  stop
  exit $?
  ;;
start) ;;
*)
  echo "cluster.sh: unknown command '$cmd'" >&2
  exit 2
  ;;
esac
for port in "$CTLD_PORT" $(seq "$SLURMD_PORT" $((SLURMD_PORT + NODES - 1))); do
  if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
    echo "cluster.sh: 127.0.0.1:$port is in use (set AF_SLURM_CTLD_PORT / AF_SLURM_SLURMD_PORT)" >&2
    exit 1
  fi
done
rm -rf "$DIR"
mkdir -p "$DIR"/{etc,munge,state,spool,log,run}
chmod 755 "$DIR" "$DIR/munge" # munged wants every directory above its socket world-executable
: >"$DIR/run/pids"
nodes=
for i in $(seq 1 "$NODES"); do
  nodes+="NodeName=node$i NodeHostname=localhost NodeAddr=127.0.0.1 Port=$((SLURMD_PORT + i - 1)) CPUs=$(nproc) RealMemory=1000 State=UNKNOWN"$'\n'
  mkdir -p "$DIR/spool/node$i"
done
awk -v dir="$DIR" -v ctld="$CTLD_PORT" -v slurmd="$SLURMD_PORT" -v n="$NODES" -v nodes="${nodes%$'\n'}" '
  { gsub(/@DIR@/, dir); gsub(/@CTLD_PORT@/, ctld); gsub(/@SLURMD_PORT@/, slurmd);
    gsub(/@NODES_COUNT@/, n); if ($0 == "@NODES@") $0 = nodes; print }' \
  "$here/slurm.conf.in" >"$SLURM_CONF"
printf 'export SLURM_CONF=%q\nexport PATH="$PATH:/usr/sbin:/sbin"\n' "$SLURM_CONF" >"$DIR/env.sh"
PIDS=
dd if=/dev/urandom of="$DIR/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$DIR/munge/munge.key"
start_daemon munged "$DIR/log/munged.log" munged --foreground --force \
  --key-file="$DIR/munge/munge.key" --socket="$DIR/munge/munge.socket" \
  --pid-file="$DIR/run/munged.pid" --seed-file="$DIR/munge/munged.seed" \
  --log-file="$DIR/log/munged.log"
munge_ok() { munge -n -S "$DIR/munge/munge.socket" | unmunge -S "$DIR/munge/munge.socket"; }
wait_for 60 munged "$PIDS" munge_ok
start_daemon slurmctld "$DIR/log/slurmctld.stderr" slurmctld -D -i -f "$SLURM_CONF"
ctld_up() { scontrol ping | grep -q 'is UP'; }
wait_for 60 slurmctld "$PIDS" ctld_up
for i in $(seq 1 "$NODES"); do
  start_daemon "slurmd-node$i" "$DIR/log/slurmd-node$i.stderr" slurmd -D -N "node$i" -f "$SLURM_CONF"
done
nodes_idle() { [ "$(sinfo -h -N -t idle -o '%N' | sort -u | wc -l)" -eq "$NODES" ]; }
wait_for 60 "$NODES node(s) idle" "$PIDS" nodes_idle
log "cluster up: $NODES node(s) x $(nproc) CPUs; source $DIR/env.sh"
