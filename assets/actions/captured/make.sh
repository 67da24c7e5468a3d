#!/usr/bin/env bash
# Regenerates assets/actions/captured/*.json — the captured action units shipped with actionfarm —
# from the CMU clips of the motion-capture development set (never from HDM05: CC BY-SA).
#
# Usage: assets/actions/captured/make.sh MOCAP_DEV_DIR [ACTIONFARM]
#   MOCAP_DEV_DIR  the dev set (e.g. ../shared/mocap-dev; its README lists the clips and spans)
#   ACTIONFARM     the actionfarm binary (default build/test/actionfarm)
# Each clip span is imported with `actionfarm import-bvh --span`, the imports of one action are
# merged into <action>.json (units prefixed per clip, the description naming every unit's CMU
# trial, span and performer, and CMU's acknowledgement), and every file is checked by building
# and compiling each of its actions. Deterministic: the same inputs give the same bytes.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
dev="${1:?usage: make.sh MOCAP_DEV_DIR [ACTIONFARM]}"
bin="${2:-$here/../../../build/test/actionfarm}"
[ -d "$dev" ] || { echo "make.sh: $dev: no such directory (the mocap-dev set)" >&2; exit 2; }
[ -x "$bin" ] || { echo "make.sh: $bin: not an executable actionfarm" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# action  file (relative to MOCAP_DEV_DIR)  BEGIN:END seconds — CMU trials only. The first line
# of an action is the action itself (`motion --action walk --source captured`); the others are
# its variants <action>_<trial>[_<n>].
clips="
walk         walk/05_01.bvh          0:2.5
walk         walk/08_01.bvh          0:2.31
walk         walk/07_01.bvh          0:2.63
run          run/127_03.amc          1.75:2.75
run          run/127_05.amc          0:1.0
run          run/49_04.amc           0:1.32
jump         jump/13_39.bvh          0.14:1.86
jump         jump/13_41.bvh          0.32:2.07
jump         jump/49_03.amc          1.09:3.66
jump_forward jump_forward/13_11.bvh  1.03:3.11
jump_forward jump_forward/13_32.bvh  0.53:2.42
wave         wave/14_25.amc          19.1:22.0
wave         wave/14_26.amc          8.1:9.2
punch        punch/14_02.amc         1.25:1.55
punch        punch/14_02.amc         5.55:5.85
punch        punch/14_02.amc         12.95:13.25
punch        punch/14_02.amc         16.25:16.55
sit_down     sit_down/14_29.amc      2.39:3.48
sit_down     sit_down/14_30.amc      1.56:2.36
stand_up     stand_up/14_29.amc      5.51:6.14
stand_up     stand_up/14_30.amc      5.6:6.22
turn_around  turn_around/29_01.amc   3.97:6.42
"

rm -f "$here"/*.json
printf '%s\n' "$clips" | while read -r action file span; do
  [ -n "$action" ] || continue
  trial="$(basename "$file")"
  trial="${trial%.*}"
  prefix="${action}_c${trial}"
  n=1
  while [ -e "$work/$action/$prefix.json" ]; do
    n=$((n + 1))
    prefix="${action}_c${trial}_$n"
  done
  mkdir -p "$work/$action"
  "$bin" import-bvh "$dev/$file" --span "$span" --action "$action" --prefix "$prefix" \
    --out "$work/$action/$prefix.json" >"$work/$action/$prefix.log"
  printf '%s\t%s\t%s\t%s\n' "$prefix" "$file" "$span" "$(cat "$work/$action/$prefix.log")" \
    >>"$work/$action/order.tsv"
done

for dir in "$work"/*/; do
  action="$(basename "$dir")"
  python3 - "$dir" "$action" "$here/$action.json" <<'PY'
import json, os, sys
d, action, out = sys.argv[1], sys.argv[2], sys.argv[3]
ack = ("The data used in this project was obtained from mocap.cs.cmu.edu. "
       "The database was created with funding from NSF EIA-0196217.")
units, actions, lines = [], [], []
for i, row in enumerate(open(os.path.join(d, "order.tsv"), encoding="utf-8")):
    prefix, file, span, log = row.rstrip("\n").split("\t")
    db = json.load(open(os.path.join(d, prefix + ".json"), encoding="utf-8"))
    trial = os.path.splitext(os.path.basename(file))[0]
    subject = int(trial.split("_")[0])
    begin, end = span.split(":")
    name = action if i == 0 else prefix.replace(action + "_c", action + "_", 1)
    (a,) = db["actions"]
    a["name"] = name
    a["description"] = (f"CMU trial {trial} (subject {subject}), {begin}-{end} s of {file}: "
                        f"{action}")
    units += db["units"]
    actions.append(a)
    fmt = "BVH (cgspeed Daz-friendly conversion)" if file.endswith(".bvh") else "ASF/AMC"
    lines.append(f"{prefix}_* (action '{name}'): CMU trial {trial}, performer CMU subject "
                 f"{subject}, span {begin}-{end} s of {file} ({fmt})")
desc = (f"Captured action units for '{action}' from the CMU Graphics Lab Motion Capture Database "
        "(mocap.cs.cmu.edu; free for all uses, not to be resold as data). " + ack +
        " Made by assets/actions/captured/make.sh (actionfarm import-bvh --span). Units: " +
        "; ".join(lines) + ".")
text = json.dumps({"format": "actionfarm.actions", "version": 1, "description": desc,
                   "units": units, "actions": actions}, indent=None, separators=(",", ":"))
with open(out + ".tmp", "w", encoding="utf-8") as f:
    f.write(text + "\n")
os.replace(out + ".tmp", out)
PY
done

# Every action of every file builds and compiles.
"$bin" actions --db "$here" >"$work/actions.txt"
for f in "$here"/*.json; do
  python3 -c 'import json,sys; [print(a["name"]) for a in json.load(open(sys.argv[1]))["actions"]]' "$f" |
    while read -r a; do
      "$bin" motion --action "$a" --source captured --captured "$here" --fps 30 \
        --out "$work/check.json" >/dev/null
    done
done
du -b "$here"/*.json
