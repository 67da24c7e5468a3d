#!/usr/bin/env bash
# The farm as a Slurm job array on a real (single-machine) Slurm cluster: munged + slurmctld +
# two slurmd nodes on loopback (cluster.sh). Checks that
#   1. `actionfarm slurm --submit` runs a 4-task array + merge/verify job whose merged dataset is
#      byte-identical to a single-process `actionfarm farm` of the same spec;
#   2. a task cancelled mid-run leaves the dataset incomplete (status, merge refuse it), and
#      `slurm --missing --submit` resubmits just that task, which resumes (finished clips kept)
#      and the dataset again merges identically;
#   3. bad input (--shards 0, a DIR of another spec, sbatch missing) exits 2.
# Every daemon started is stopped by its PID on exit (trap). Exit 77 (ctest: skipped, with the
# reason printed) when not root or Slurm's packages are not installed.
# Usage: slurm_test.sh ACTIONFARM_BINARY
set -uo pipefail
bin=$(realpath "${1:?usage: slurm_test.sh ACTIONFARM_BINARY}")
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
export PATH="$PATH:/usr/sbin:/sbin"
if [ "$(id -u)" != 0 ]; then
  echo "SKIP: the local Slurm cluster runs its daemons as root; this is uid $(id -u)"
  exit 77
fi
for c in munged munge unmunge slurmctld slurmd sbatch squeue scontrol scancel sinfo; do
  if ! command -v "$c" >/dev/null; then
    echo "SKIP: '$c' not found: install munge slurmctld slurmd slurm-client (.ci/run does)"
    exit 77
  fi
done

work=$(mktemp -d /tmp/af-slurm.XXXXXX) # short: munge's socket path must fit in sun_path
cluster=$work/cluster
fails=0
checks=0
ok() { checks=$((checks + 1)); }
bad() {
  checks=$((checks + 1))
  fails=$((fails + 1))
  echo "FAIL: $*"
}
finish() {
  "$here/cluster.sh" stop "$cluster" || echo "WARNING: a daemon did not stop"
  if [ "$fails" != 0 ]; then
    for f in "$cluster"/log/slurmctld.log "$work"/ds*/slurm/logs/*; do
      [ -f "$f" ] && { echo "---- $f"; tail -n 20 "$f"; }
    done
  fi
  rm -rf "$work"
}
trap finish EXIT

# 8 clips of ~1 s each, so that a task can be caught between its two clips.
spec=$work/spec.json
printf '%s\n' '{"format": "actionfarm.corpus", "version": 1, "name": "slurm-test", "seed": 11,' \
  '"actions": ["walk", "clap", "wave", "kick"], "clips_per_action": 2, "fps": 15,' \
  '"max_frames": 24, "camera": {"sampler": {"margin_px": 2}},' \
  '"render": {"width": 96, "height": 72, "spp": 4}}' >"$spec"
"$bin" farm --spec "$spec" --out "$work/ref" --quiet --threads 2 || {
  echo "FAIL: the reference farm run failed"
  exit 1
}

"$here/cluster.sh" start "$cluster" 2 || exit 1
# shellcheck disable=SC1091
source "$cluster/env.sh"

# wait_job ID...: until none of the jobs is pending or running (300 s at most)
wait_jobs() {
  local deadline=$(($(date +%s) + 300)) ids
  ids=$(IFS=,; echo "$*")
  while [ -n "$(squeue -h -j "$ids" -o %i 2>/dev/null)" ]; do
    [ "$(date +%s)" -lt "$deadline" ] || { bad "jobs $ids still queued after 300 s"; return 1; }
    sleep 0.2
  done
}
# states ID: "JobState ExitCode" of each task of job ID, one per line, sorted
states() { scontrol -o show job "$1" | sed -E 's/.*JobState=([A-Z_]+).*ExitCode=([0-9:]+).*/\1 \2/' | sort; }
same_as_ref() { # DIR: the files a dataset user reads are the reference run's, byte for byte
  local d=$1 f n=0
  for f in manifest.jsonl dataset.json provenance.json; do
    cmp -s "$work/ref/$f" "$d/$f" || { bad "$d/$f differs from the single-process run"; return; }
  done
  diff -r "$work/ref/annotations" "$d/annotations" >/dev/null || bad "$d: COCO files differ"
  diff -r "$work/ref/clips" "$d/clips" >/dev/null || bad "$d: clips (labels, videos) differ"
  diff -r "$work/ref/report" "$d/report" >/dev/null || bad "$d: report/ differs"
  n=$(find "$d/clips" -name video.mp4 | wc -l)
  [ "$n" = 8 ] && ok || bad "$d: $n videos, expected 8"
}
submit() { # DIR ARGS...: prints "ARRAY MERGE" (ARRAY empty when no task was submitted)
  local d=$1 out
  shift
  out=$("$bin" slurm --spec "$spec" --out "$d" --shards 4 --cpus-per-task 1 --time 00:10:00 \
    --submit "$@") || { bad "slurm --submit $* failed: $out"; return 1; }
  echo "$out" | sed -nE 's/.*array job ([0-9]+).*merge job ([0-9]+).*/\1 \2/p'
}

# 1. The whole array, then merge + verify.
read -r array merge < <(submit "$work/ds1")
if [ -n "${merge:-}" ]; then
  ok
  wait_jobs "$array" "$merge"
  got=$(states "$array" | uniq -c | tr -s ' ')
  [ "$got" = " 4 COMPLETED 0:0" ] && ok || bad "array tasks: $got"
  [ "$(states "$merge")" = "COMPLETED 0:0" ] && ok || bad "merge job: $(states "$merge")"
  nodes=$(scontrol -o show job "$array" | sed -E 's/.* NodeList=([a-z0-9]+).*/\1/' | sort -u | wc -l)
  [ "$nodes" = 2 ] && ok || bad "the array ran on $nodes node(s), expected both"
  same_as_ref "$work/ds1"
  "$bin" status "$work/ds1" >/dev/null && ok || bad "status of the merged dataset is not complete"
  grep -q "0 problem(s)" "$work"/ds1/slurm/logs/merge-"$merge".log && ok ||
    bad "the merge job's verify did not report 0 problems"
  ls "$work"/ds1/manifest.shard-* >/dev/null 2>&1 && bad "shard manifests left after merge" || ok
else
  bad "no job ids from slurm --submit"
fi

# 2. Cancel task 2 between its clips, then resubmit only what is missing.
read -r array merge < <(submit "$work/ds2")
if [ -n "${merge:-}" ]; then
  shard2=$work/ds2/manifest.shard-2-of-4.jsonl
  deadline=$(($(date +%s) + 300))
  until [ -s "$shard2" ] || [ "$(date +%s)" -ge "$deadline" ]; do sleep 0.05; done
  scancel "${array}_2"
  wait_jobs "$array" "$merge"
  [ "$(states "$array" | grep -c CANCELLED)" = 1 ] && ok || bad "task 2 not cancelled: $(states "$array")"
  case "$(states "$merge")" in COMPLETED*) bad "the merge job ran over a cancelled task" ;; *) ok ;; esac
  st=$("$bin" status "$work/ds2")
  rc=$?
  [ "$rc" = 1 ] && ok || bad "status of an incomplete dataset exited $rc"
  case "$st" in *"7/8 clips done, 1 missing"*"shard 2/4: 1/2 done; missing:"*) ok ;;
  *) bad "status after the cancel: $st" ;; esac
  out=$("$bin" merge "$work/ds2" --out "$work/ds2" 2>&1)
  rc=$?
  [ "$rc" != 0 ] && ok || bad "merge of an incomplete dataset succeeded"
  case "$out" in *"1 clip(s) missing: "*) ok ;; *) bad "merge did not list the missing clip: $out" ;; esac
  read -r array2 merge2 < <(submit "$work/ds2" --missing)
  if [ -n "${merge2:-}" ]; then
    [ "$(scontrol -o show job "$array2" | wc -l)" = 1 ] && ok || bad "resubmitted more than task 2"
    wait_jobs "$array2" "$merge2"
    [ "$(states "$merge2")" = "COMPLETED 0:0" ] && ok || bad "second merge job: $(states "$merge2")"
    grep -q "1 rendered, 1 already done" "$work"/ds2/slurm/logs/farm-"$array2"_2.log && ok ||
      bad "the resubmitted task did not resume: $(tail -n 2 "$work"/ds2/slurm/logs/farm-"$array2"_2.log)"
    same_as_ref "$work/ds2"
    [ -z "$(find "$work/ds2/clips" -maxdepth 1 -name '.*')" ] && ok || bad "temporary folders left"
  else
    bad "no job ids from slurm --missing --submit"
  fi
else
  bad "no job ids from the second slurm --submit"
fi

# 3. Bad input: exit 2 and a one-line message naming the field.
expect2() { # WHAT ARGS...
  local what=$1 out rc
  shift
  out=$("$bin" "$@" 2>&1)
  rc=$?
  [ "$rc" = 2 ] && [ "$(echo "$out" | wc -l)" = 1 ] && [[ "$out" == *"$what"* ]] && ok ||
    bad "'$*' gave rc $rc: $out (expected 2 and '$what')"
}
expect2 "--shards: 0 must be >= 1" slurm --spec "$spec" --out "$work/b" --shards 0
expect2 "--shards: 9 is more than the spec's 8 clips" slurm --spec "$spec" --out "$work/b" --shards 9
expect2 "another spec" slurm --out "$work/ds1" --shards 4
expect2 "'no-such-sbatch' not found" slurm --spec "$spec" --out "$work/b" --shards 2 --submit \
  --sbatch no-such-sbatch
expect2 "--shard" farm --spec "$spec" --out "$work/ds1" --shard 4/4
expect2 "--time: '1h'" slurm --spec "$spec" --out "$work/b" --shards 2 --time 1h

echo "slurm_test: $checks checks, $fails failed"
[ "$fails" = 0 ]
