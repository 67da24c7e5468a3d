#!/usr/bin/env bash
# Wall time and peak RSS of `actionfarm farm` against the clip count. For each N in SIZES a spec
# is derived from assets/specs/default.json keeping its first N/2 actions (2 clips each, as the
# default; N = 28 is the default's plan), run once into a fresh folder under /usr/bin/time -v, and
# a Markdown table is printed. Memory flat in clip count means max RSS does not grow with N.
#
#   tests/bench/farm_scaling.sh                      # build/release/actionfarm, all cores
#   ACTIONFARM=build/helper-bench/actionfarm THREADS=2 SIZES="2 8 16 28" tests/bench/farm_scaling.sh
#
# Needs jq and GNU time (/usr/bin/time). N must be even and at most 28.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
bin=${ACTIONFARM:-$root/build/release/actionfarm}
threads=${THREADS:-0}
sizes=${SIZES:-2 8 16 28}
[[ -x $bin ]] || { echo "farm_scaling.sh: no actionfarm at $bin (set ACTIONFARM)" >&2; exit 2; }
command -v jq >/dev/null || { echo "farm_scaling.sh: needs jq" >&2; exit 2; }
[[ -x /usr/bin/time ]] || { echo "farm_scaling.sh: needs GNU time (/usr/bin/time)" >&2; exit 2; }

work=$(mktemp -d "${TMPDIR:-/tmp}/farm_scaling.XXXXXX")
trap 'rm -rf "$work"' EXIT
mapfile -t actions < <("$bin" actions | awk '{print $1}')

echo "actionfarm farm --threads $threads ($(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg))"
echo
echo "| clips | frames | wall s | s/clip | clips/h | frames/s | max RSS MB |"
echo "|---|---|---|---|---|---|---|"
for n in $sizes; do
  k=$((n / 2))
  if ((n % 2 != 0 || k < 1 || k > ${#actions[@]})); then
    echo "farm_scaling.sh: $n clips: must be even, in [2, $((2 * ${#actions[@]}))]" >&2
    exit 2
  fi
  spec=$work/spec_$n.json
  jq --argjson a "$(printf '%s\n' "${actions[@]:0:k}" | jq -R . | jq -s .)" \
     --arg name "scaling_$n" '.actions = $a | .name = $name' "$root/assets/specs/default.json" >"$spec"
  out=$work/out_$n
  /usr/bin/time -v -o "$work/time_$n.txt" \
    "$bin" farm --spec "$spec" --out "$out" --threads "$threads" --quiet
  wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {
           n = split($2, p, ":"); s = 0; for (i = 1; i <= n; ++i) s = s * 60 + p[i]; print s }' \
           "$work/time_$n.txt")
  rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$work/time_$n.txt")
  clips=$(wc -l <"$out/manifest.jsonl")
  frames=$(jq -s 'map(.frames) | add' "$out/manifest.jsonl")
  awk -v c="$clips" -v f="$frames" -v w="$wall" -v r="$rss" 'BEGIN {
    printf "| %d | %d | %.1f | %.2f | %.0f | %.2f | %.0f |\n", c, f, w, w / c, 3600 * c / w, f / w, r / 1024 }'
  rm -rf "$out"
done
