#!/usr/bin/env bash
# Every figure of tests/bench/README.md in one run, written to a results folder with the machine
# facts, and summarised as the README's tables. About 28 minutes on the 2-core machine (5 with
# --quick).
#
#   tests/bench/run_all.sh [--out DIR] [--build DIR] [--quick] [--no-peer] [--no-farm]
#
#   --out DIR    results (default build/bench-results/<date>-<commit>): machine.txt, *.json
#                (Google Benchmark), peer_*.txt (peer_blender.sh reports; peer_quality_*.txt: the
#                speed at equal quality, default framing and --zoom 3), farm_*.time,
#                summary.md
#   --build DIR  the build with the binaries (default build/release)
#   --quick      one repetition, no peer comparison, no full-default farm
#   --no-peer    skip the Blender Cycles comparison (it installs blender if missing)
#   --no-farm    skip the two full-default farm runs (1 thread pinned, 2 threads)
#
# One-thread stages run pinned (taskset) to the vCPU measured faster just before each of them
# (machine.txt logs it): on the project's VM one vCPU runs a one-thread process 25-35% slower than
# the other (vCPU 1 on 2026-12-12, vCPU 0 at times on 2026-12-13, flipping within a run), so
# unpinned runs jump between two levels.
# Run it on an otherwise idle machine; machine.txt records the load average before and after.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="$root/build/release" out="" quick=0 peer=1 farm=1
usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit "${1:-0}"; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --build) build="$2"; shift 2 ;;
    --quick) quick=1; peer=0; farm=0; shift ;;
    --no-peer) peer=0; shift ;;
    --no-farm) farm=0; shift ;;
    -h|--help) usage 0 ;;
    *) echo "run_all.sh: unknown argument '$1'" >&2; usage 2 ;;
  esac
done
build="$(cd "$build" && pwd)"
for b in sim_bench skin_bench render_bench pipeline_bench; do
  [[ -x "$build/tests/bench/$b" ]] || { echo "run_all.sh: no $build/tests/bench/$b (build it)" >&2; exit 2; }
done
[[ -x "$build/actionfarm" ]] || { echo "run_all.sh: no $build/actionfarm" >&2; exit 2; }
command -v taskset >/dev/null || { echo "run_all.sh: needs taskset (util-linux)" >&2; exit 2; }
command -v python3 >/dev/null || { echo "run_all.sh: needs python3 for the summary" >&2; exit 2; }
commit="$(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo unknown)"
[[ -n "$out" ]] || out="$root/build/bench-results/$(date +%Y%m%d-%H%M)-$commit"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
reps=3
[[ "$quick" == 1 ]] && reps=1

{
  echo "date: $(date -u +%Y-%m-%dT%H:%MZ)"
  echo "commit: $commit$(git -C "$root" diff --quiet 2>/dev/null || echo ' (with local changes)')"
  echo "build: $build ($(grep -m1 CMAKE_BUILD_TYPE: "$build/CMakeCache.txt" 2>/dev/null | cut -d= -f2))"
  echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) online"
  echo "memory: $(awk '/MemTotal/ {printf "%.1f GB", $2 / 1048576}' /proc/meminfo)"
  echo "os: $(. /etc/os-release && echo "$PRETTY_NAME"), kernel $(uname -r)"
  echo "compiler: $(c++ --version | head -1)"
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
} >"$out/machine.txt"

# The vCPU for one-thread runs: the faster one at the time. On the project's VM the two differ by
# 25-35%, and which one is slow has changed between days and within a run, so it is measured
# before every one-thread stage (a 1 s render each), not assumed; machine.txt logs the picks.
pick_cpu() {  # pick_cpu STAGE -> sets fast_cpu
  local c ms best="" line=""
  for c in $(seq 0 $(($(nproc) - 1))); do
    ms="$(taskset -c "$c" "$build/tests/bench/render_bench" --benchmark_min_time=1 \
      --benchmark_filter='BM_RenderFrame/w:320/h:240/spp:1/bounces:0/threads:1/real_time$' \
      --benchmark_format=json 2>/dev/null | python3 -c \
      'import json, sys; print(round(json.load(sys.stdin)["benchmarks"][0]["real_time"], 1))')"
    line+=" vcpu $c $ms ms;"
    if [[ -z "$best" ]] || python3 -c "import sys; sys.exit(0 if $ms < $best else 1)"; then
      best="$ms" fast_cpu="$c"
    fi
  done
  echo "$1: pinned to vcpu $fast_cpu (320x240 1-spp frame:$line)" >>"$out/machine.txt"
}
fast_cpu=0
cat "$out/machine.txt"

gbench() {  # gbench NAME pin|all FILTER  -> $out/NAME.json; pin: on the vCPU faster now
  local name="$1" cpus="$2" filter="$3" bin="$build/tests/bench/${1%%.*}"
  local cmd=("$bin" "--benchmark_filter=$filter" "--benchmark_repetitions=$reps"
             --benchmark_report_aggregates_only=true --benchmark_format=json)
  local note=""
  if [[ "$cpus" == pin ]]; then
    pick_cpu "$name"
    cmd=(taskset -c "$fast_cpu" "${cmd[@]}")
    note=", pinned to CPU $fast_cpu"
  fi
  echo "== $name ($filter$note)"
  "${cmd[@]}" >"$out/$name.json" 2>"$out/$name.err"
}
gbench sim_bench pin '.'
gbench skin_bench.t1 pin '-threads:2'
gbench skin_bench.t2 all 'threads:2'
gbench render_bench.t1 pin 'threads:1/'
gbench render_bench.t2 all 'threads:2/'
gbench render_bench.update pin 'BM_(SceneUpdate|RefitOnly|WriteExr)'
gbench pipeline_bench.t1 pin '-threads:2'
gbench pipeline_bench.t2 all 'threads:2'

if [[ "$peer" == 1 ]]; then
  i=0
  for setting in "" "--zoom 3" "--width 640 --height 480" "--spp 64 --bounces 2" \
      "--threads 1 --cpus VCPU" "--spp 1 --bounces 0"; do
    if [[ "$setting" == *VCPU* ]]; then
      pick_cpu "peer $setting"
      setting="${setting/VCPU/$fast_cpu}"
    fi
    echo "== peer_blender.sh $setting"
    # shellcheck disable=SC2086  # the setting is a list of words
    "$here/peer_blender.sh" $setting --reps 5 --no-checks --bin "$build/actionfarm" \
      --out "$out/peer_work" >"$out/peer_$i.log" 2>&1
    { echo "setting: ${setting:-(default)}"; cat "$out/peer_work/env/report.txt"; } >"$out/peer_$i.txt"
    i=$((i + 1))
  done
  # Speed at equal quality (error against each renderer's own converged reference).
  i=0
  for setting in "" "--zoom 3"; do
    echo "== peer_blender.sh $setting --quality 4,16,64,256"
    # shellcheck disable=SC2086
    "$here/peer_blender.sh" $setting --reps 1 --no-checks --quality 4,16,64,256 \
      --bin "$build/actionfarm" --out "$out/peer_work" >"$out/peer_quality_$i.log" 2>&1
    { echo "setting: ${setting:-(default)}"; cat "$out/peer_work/quality/quality.txt"; } \
      >"$out/peer_quality_$i.txt"
    i=$((i + 1))
  done
  rm -rf "$out/peer_work"
fi

if [[ "$farm" == 1 ]]; then
  for t in 2 1; do
    echo "== actionfarm farm (embedded default), $t thread(s)"
    rm -rf "$out/farm_$t"
    pin=()
    if [[ "$t" == 1 ]]; then
      pick_cpu "farm, 1 thread"
      pin=(taskset -c "$fast_cpu")
    fi
    "${pin[@]}" /usr/bin/time -v "$build/actionfarm" farm --out "$out/farm_$t" --threads "$t" \
      --quiet >"$out/farm_$t.log" 2>"$out/farm_$t.time"
    (cd "$out/farm_$t" && find . -type f ! -name '*.log' | sort | xargs md5sum) >"$out/farm_$t.md5"
  done
  if cmp -s "$out/farm_1.md5" "$out/farm_2.md5"; then
    echo "farm: 1 and 2 threads byte-identical" >>"$out/machine.txt"
  else
    echo "farm: 1 and 2 threads DIFFER (see farm_*.md5)" >>"$out/machine.txt"
  fi
  rm -rf "$out/farm_1" "$out/farm_2"
fi
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >>"$out/machine.txt"

python3 - "$out" <<'EOF' >"$out/summary.md"
import glob, json, os, re, sys
out = sys.argv[1]

def medians(name):
    path = os.path.join(out, name + ".json")
    if not os.path.exists(path):
        return {}
    runs = json.load(open(path))["benchmarks"]
    agg = [b for b in runs if b.get("aggregate_name") == "median"]
    return {b["run_name"]: b for b in (agg or runs)}

print("# Benchmark results\n")
print("```\n" + open(os.path.join(out, "machine.txt")).read().strip() + "\n```\n")
r = {**medians("render_bench.t1"), **medians("render_bench.t2")}
rows = [k for k in r if k.startswith("BM_RenderFrame")]
if rows:
    print("## render_bench\n")
    print("| image | spp | bounces | threads | ms/frame | frames/s | Mrays/s | Embree-only Mrays/s | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k in rows:
        a = dict(re.findall(r"(\w+):(\d+)", k))
        b = r.get(k.replace("BM_RenderFrame", "BM_EmbreeBaseline"), {})
        base = b.get("Mrays/s", float("nan"))
        print(f"| {a['w']}×{a['h']} | {a['spp']} | {a['bounces']} | {a['threads']} | "
              f"{r[k]['real_time']:.1f} | {r[k]['frames/s']:.2f} | {r[k]['Mrays/s']:.1f} | "
              f"{base:.1f} | {100 * r[k]['Mrays/s'] / base:.0f}% |")
    print()
for name in ("sim_bench", "skin_bench.t1", "skin_bench.t2", "render_bench.update",
             "pipeline_bench.t1", "pipeline_bench.t2"):
    m = medians(name)
    if not m:
        continue
    print(f"## {name}\n\n| benchmark | real time | counters |\n|---|---|---|")
    skip = {"name", "run_name", "run_type", "repetitions", "repetition_index", "threads",
            "iterations", "real_time", "cpu_time", "time_unit", "aggregate_name", "aggregate_unit",
            "family_index", "per_family_instance_index", "label"}
    for k, b in m.items():
        extra = ", ".join(f"{c} {v:.4g}" for c, v in b.items()
                          if c not in skip and isinstance(v, (int, float)))
        print(f"| `{k}` | {b['real_time']:.4g} {b['time_unit']} | {extra} |")
    print()
peers = sorted(glob.glob(os.path.join(out, "peer_[0-9]*.txt")))
if peers:
    print("## Against Blender Cycles (peer_blender.sh)\n")
    print("| setting | ours frame s | Cycles after sync s | Cycles render() s | per-pair ratio (render(), after sync) |")
    print("|---|---|---|---|---|")
    for p in peers:
        t = open(p).read()
        lines = t.splitlines()
        head = f"{lines[1]} — `{lines[0][len('setting: '):]}`"
        med = re.search(r"^\| median \| ([\d.]+) \| [\d.]+ \| ([\d.]+) \| ([\d.]+) \|", t, re.M)
        ratio = re.search(r"median of per-pair ratios: ([\d.]+)x, ([\d.]+)x", t)
        if med and ratio:
            print(f"| {head} | {med.group(1)} | {med.group(3)} | {med.group(2)} | "
                  f"{ratio.group(1)}×, {ratio.group(2)}× |")
    print()
for p in sorted(glob.glob(os.path.join(out, "peer_quality_*.txt"))):
    lines = open(p).read().splitlines()
    print(f"## Equal quality against Cycles — `{lines[0][len('setting: '):]}`\n")
    print("\n".join(lines[1:]) + "\n")
times = sorted(glob.glob(os.path.join(out, "farm_*.time")))
if times:
    print("## The farm, embedded default (28 clips × 32 frames)\n")
    print("| threads | wall s | clips/h | user s | peak RSS MB |\n|---|---|---|---|---|")
    wall = {}
    for p in times:
        t = open(p).read()
        th = re.search(r"farm_(\d+)\.time", p).group(1)
        e = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", t)
        s = (int(e.group(1) or 0) * 3600 + int(e.group(2)) * 60 + float(e.group(3))) if e else float("nan")
        wall[th] = s
        user = float(re.search(r"User time \(seconds\): ([\d.]+)", t).group(1))
        rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1000
        print(f"| {th} | {s:.1f} | {28 * 3600 / s:.0f} | {user:.1f} | {rss:.0f} |")
    if "1" in wall and "2" in wall:
        print(f"\nScaling 1 → 2 threads: {wall['1'] / wall['2']:.2f}×")
EOF
cat "$out/summary.md"
echo
echo "results: $out"
