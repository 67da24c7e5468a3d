#!/usr/bin/env bash
# Builds the fuzz preset and runs every libFuzzer target for SECONDS each (default 60) on a seed
# corpus made from the repository's own files (and ../shared's BVH files when present). A crash,
# leak, sanitizer report or timeout stops that target and leaves the reproducer in
# build/fuzz/findings/<target>/; the script exits 1 if any target found one.
#   tests/fuzz/run.sh [SECONDS] [TARGET...]     TARGET: bvh asf database camera spec gltf
#                                               motion
#   tests/fuzz/run.sh --runs N [TARGET...]      CI's smoke check: N inputs a target, fixed seed,
#                                               seeds only (the same inputs every time)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
seconds=60 runs=""
if [[ "${1:-}" == --runs ]]; then
  runs="$2"
  shift 2
elif [[ $# -gt 0 ]]; then
  seconds="$1"
  shift
fi
targets=("$@")
[[ ${#targets[@]} -gt 0 ]] || targets=(bvh asf database camera spec gltf motion)
cd "$root"
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz
b="$root/build/fuzz"

# --- seed corpora --------------------------------------------------------------------------
seeds="$(mktemp -d "$b/seeds.XXXXXX")"  # one per run: two runs may share build/fuzz
trap 'rm -rf "$seeds"' EXIT
mkdir -p "$seeds"/{bvh,asf,database,camera,spec,gltf,motion}
cp assets/actions/*.json "$seeds/database/"
cp assets/specs/default.json assets/mocap/*.json "$seeds/spec/"
# Files our own binary writes (release or test build): a BVH export, a motion JSON, two cameras
# and the coarsest humanoid.
af="$root/build/release/actionfarm"
[[ -x "$af" ]] || af="$root/build/test/actionfarm"
if [[ -x "$af" ]]; then
  t="$(mktemp -d)"
  "$af" motion --action wave --out "$t/m.json" --bvh "$seeds/bvh/wave.bvh" >/dev/null
  "$af" motion --action kick --fps 5 --out "$seeds/motion/kick.json" >/dev/null
  "$af" cameras --motion "$t/m.json" --out "$t/cams" >/dev/null
  cams=("$t/cams"/camera_*.yml)
  cp "${cams[@]:0:2}" "$seeds/camera/"
  # The coarsest humanoid (≈ 80 kB), as .glb and as .gltf with a data-URI buffer.
  "$af" make-humanoid --voxel 0.05 --out "$seeds/gltf/humanoid.glb" >/dev/null
  python3 "$here/glb_to_gltf.py" "$seeds/gltf/humanoid.glb" "$seeds/gltf/humanoid.gltf"
  rm -rf "$t"
else
  echo "note: actionfarm is not built (release or test preset): the bvh, camera, gltf and motion" \
    "targets start from an empty corpus"
fi
shared="$root/../shared/assets-thirdparty"
if [[ -d "$shared" ]]; then
  # The first 200 lines of each: the hierarchy and some frames (libFuzzer caps input size).
  find "$shared" -name '*.bvh' | while read -r f; do
    head -200 "$f" >"$seeds/bvh/$(basename "$f")"
  done
else
  echo "note: $shared is absent: no third-party BVH seeds"
fi
dev="$root/../shared/mocap-dev"
if [[ -d "$dev" ]]; then
  # ASF/AMC seeds: a skeleton, a NUL byte, then the AMC header and its first frames.
  for amc in "$dev/run/127_03.amc" "$dev/squat/HDM_bd_squat1Reps_007_120.amc"; do
    [[ -f "$amc" ]] || continue
    base="$(basename "$amc" .amc)"
    asf="$(dirname "$amc")/${base%%_*}.asf"
    [[ $base == HDM_* ]] && asf="$(dirname "$amc")/$(echo "$base" | cut -d_ -f1-2).asf"
    { cat "$asf"; printf '\0'; head -120 "$amc"; } >"$seeds/asf/$base"
  done
else
  echo "note: $dev is absent: no ASF/AMC seeds (fuzz_asf starts from an empty corpus)"
fi

# --- runs ----------------------------------------------------------------------------------
found=0
for t in "${targets[@]}"; do
  corpus="$b/corpus/$t" findings="$b/findings/$t"
  budget=(-max_total_time="$seconds")
  if [[ -n "$runs" ]]; then
    corpus="$seeds/run-$t"  # a throwaway corpus: the seeds alone decide what runs
    budget=(-runs="$runs" -seed=1)
  fi
  mkdir -p "$corpus" "$findings"
  what="$seconds s"
  [[ -n "$runs" ]] && what="$runs inputs"
  echo "== fuzz_$t: $what, seeds $(ls "$seeds/$t" | wc -l), corpus $(ls "$corpus" | wc -l)"
  max_len=65536
  [[ $t == gltf ]] && max_len=262144
  if ! "$b/tests/fuzz/fuzz_$t" "$corpus" "$seeds/$t" "${budget[@]}" -max_len="$max_len" \
      -timeout=10 -rss_limit_mb=2048 -artifact_prefix="$findings/" -print_final_stats=1 \
      >"$b/fuzz_$t.log" 2>&1; then
    found=1
    echo "fuzz_$t FOUND a failure (reproducer in $findings/):"
    grep -E "ERROR|SUMMARY|runtime error|Test unit written" "$b/fuzz_$t.log" | head -8
  fi
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb" "$b/fuzz_$t.log" | tr '\n' ' '
  echo
done
exit "$found"
