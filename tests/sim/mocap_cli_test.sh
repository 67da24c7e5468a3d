#!/usr/bin/env bash
# End-to-end checks of `actionfarm import-bvh` and `actionfarm motion --from-bvh / --source
# captured`: outputs, exit codes (2 on bad input), one-line errors naming the file and the field,
# and no files left behind on failure. Usage: mocap_cli_test.sh path/to/actionfarm SHARED_DIR
# (the CMU files of SHARED_DIR/assets-thirdparty are used when present, else those checks skip).
set -u
bin="$1"
walk="$2/assets-thirdparty/mocap-cmu-walk-delfem2/walk.bvh"
pirouette="$2/assets-thirdparty/mocap-cmu-pirouette/pirouette.bvh"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# shellcheck source=../cli_lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/../cli_lib.sh"

# A small BVH of our own hierarchy, written by `motion --bvh`, imports with the actionfarm map.
"$bin" motion --action wave --fps 60 --out "$work/wave.json" --bvh "$work/wave.bvh" >/dev/null ||
  bad "motion --bvh failed"
if "$bin" import-bvh "$work/wave.bvh" --map actionfarm --action wave_back --out "$work/wave_db.json" >"$work/log"; then
  grep -q '"format": "actionfarm.actions"' "$work/wave_db.json" && ok || bad "import-bvh wrote no database"
  grep -q '"name": "wave_back_actionfarm_r_arm"' "$work/wave_db.json" && ok || bad "unit names"
  grep -q "actionlets" "$work/log" && ok || bad "no summary line"
  "$bin" actions --db "$work/wave_db.json" | grep -q "^wave_back " && ok || bad "captured action not listed"
  "$bin" motion --action wave_back --source captured --captured "$work/wave_db.json" \
    --out "$work/wave_back.json" >/dev/null && ok || bad "motion --source captured failed"
  rm -f "$work/wave_db.json" "$work/wave_back.json" "$work/log"
else
  bad "import-bvh of our own BVH failed"
fi

# Bad input: exit 2, one line naming the file or flag and the value.
printf 'HIERARCHY\r\nROOT a\r\n{\r\nOFFSET 0 0 0\r\nCHANNELS 3 Xrotation Yrotation Zrotation\r\n}\r\nMOTION\r\nFrames: 1\r\nFrame Time: 0.1\r\n1 2 x\r\n' >"$work/bad.bvh"
expect_error 2 "bad.bvh:10:5: frame 0, value 3 (a Zrotation): expected a finite number, found 'x'" \
  import-bvh "$work/bad.bvh" --action x --out "$work/x.json"
head -c 120 "$work/bad.bvh" >"$work/cut.bvh"
expect_error 2 "cut.bvh:" import-bvh "$work/cut.bvh" --action x --out "$work/x.json"
expect_error 2 "no such file" import-bvh "$work/none.bvh" --action x --out "$work/x.json"
expect_error 2 "--action: 'Walk'" import-bvh "$work/wave.bvh" --map actionfarm --action Walk --out "$work/x.json"
expect_error 2 "--map: 'mystery'" import-bvh "$work/wave.bvh" --map mystery --action x --out "$work/x.json"
expect_error 2 "--out: directory" import-bvh "$work/wave.bvh" --map actionfarm --action x --out "$work/no/x.json"
expect_error 2 "--scale: scale = -1" import-bvh "$work/wave.bvh" --scale -1 --action x --out "$work/x.json"
expect_error 2 "--tpose: 'maybe'" import-bvh "$work/wave.bvh" --tpose maybe --action x --out "$work/x.json"
expect_error 2 "joints.sacroiliac: map 'cmu': 'Hips' is not a joint of" import-bvh "$work/wave.bvh" --map cmu --action x --out "$work/x.json"
expect_error 2 "--source: 'recorded'" motion --action walk --source recorded --out "$work/x.json"
expect_error 2 "--captured: '$work/nothing' does not exist" motion --action walk --source captured --captured "$work/nothing" --out "$work/x.json"
expect_error 2 "--from-bvh: give at least one of" motion --from-bvh "$work/wave.bvh" --map actionfarm

# --map auto (the default) picks the built-in map that fits.
"$bin" import-bvh "$work/wave.bvh" --action wave_auto --out "$work/wave_auto.json" >"$work/log" &&
  grep -q "map 'actionfarm'" "$work/log" && ok || bad "--map auto did not pick actionfarm: $(cat "$work/log")"
rm -f "$work/wave_auto.json" "$work/log"

# --span BEGIN:END cuts the capture (the wave BVH is 60 fps); bad spans name the flag and value.
"$bin" import-bvh "$work/wave.bvh" --map actionfarm --span 0.5:1.5 --action wave_cut --out "$work/cut.json" >"$work/log" &&
  grep -q ": 61 frames at 60 fps" "$work/log" && ok || bad "--span 0.5:1.5 did not keep 61 frames: $(cat "$work/log")"
grep -q '"duration_s": 1' "$work/cut.json" && ok || bad "--span: action duration is not 1 s"
rm -f "$work/cut.json" "$work/log"
expect_error 2 "--span: '1.5' is not BEGIN:END in seconds" import-bvh "$work/wave.bvh" --map actionfarm --span 1.5 --action x --out "$work/x.json"
expect_error 2 "--span: 'a:b' is not BEGIN:END" import-bvh "$work/wave.bvh" --map actionfarm --span a:b --action x --out "$work/x.json"
expect_error 2 "--span: '2:1': need 0 ≤ BEGIN < END" import-bvh "$work/wave.bvh" --map actionfarm --span 2:1 --action x --out "$work/x.json"
expect_error 2 "span 0:1000: END is beyond the capture's last frame" import-bvh "$work/wave.bvh" --map actionfarm --span 0:1000 --action x --out "$work/x.json"
expect_error 2 "--span: '-1:2': need 0 ≤ BEGIN < END" motion --from-bvh "$work/wave.bvh" --map actionfarm --span -1:2 --out "$work/x.json"
# motion --from-bvh --sheet: the retargeted capture as a contact sheet, to set beside ours.
"$bin" motion --from-bvh "$work/wave.bvh" --map actionfarm --sheet "$work/wave_sheet.png" >/dev/null &&
  head -c 8 "$work/wave_sheet.png" | od -An -c | grep -q 'P   N   G' && ok || bad "--from-bvh --sheet wrote no PNG"
expect_error 2 "--sheet: directory" motion --from-bvh "$work/wave.bvh" --map actionfarm --sheet "$work/no/s.png"

# The shipped captured units are compiled in: `--source captured` works from any directory, and
# mutation mixes them with authored actionlets.
(cd "$work" && "$bin" motion --action walk --source captured --fps 30 --out w.json >/dev/null) &&
  grep -q '"unit": "walk_c05_01_l_leg' "$work/w.json" && ok || bad "built-in captured walk from $work"
"$bin" motion --action jump --source captured --mutate --seed 5 --fps 30 --out "$work/j.json" >/dev/null &&
  grep -q '"dof": "root.up"' "$work/j.json" && ok || bad "captured jump lacks root.up"
"$bin" motion --action walk --source captured --captured "$work/nothing.json" --out "$work/x.json" 2>/dev/null &&
  bad "--captured FILE must override the built-in units" || ok
rm -f "$work/w.json" "$work/j.json"

# ASF/AMC: a bad AMC names its line and the value; an AMC without a findable ASF asks for --asf.
mkdir -p "$work/acclaim"
printf ':units
  length 0.45
:root
  order TX TY TZ RX RY RZ
  axis XYZ
:bonedata
  begin
    name a
    direction 0 1 0
    length 2
    axis 0 0 0 XYZ
    dof rx
  end
:hierarchy
  begin
    root a
  end
' >"$work/acclaim/07.asf"
printf ':DEGREES
1
root 0 0 0 0 0 0
c 10
' >"$work/acclaim/07_01.amc"
expect_error 2 "07_01.amc:4: unknown bone 'c'" import-bvh "$work/acclaim/07_01.amc" --action x --out "$work/x.json"
cp "$work/acclaim/07_01.amc" "$work/lonely.amc"
expect_error 2 "give it with --asf FILE" import-bvh "$work/lonely.amc" --action x --out "$work/x.json"
expect_error 2 "--asf: '$work/acclaim/07.asf' is a skeleton for an .amc file" import-bvh "$work/wave.bvh" --asf "$work/acclaim/07.asf" --action x --out "$work/x.json"
expect_error 2 "--amc-fps: fps = 0" import-bvh "$work/lonely.amc" --amc-fps 0 --action x --out "$work/x.json"
rm -rf "$work/acclaim" "$work/lonely.amc"

run_amc="$2/mocap-dev/run/127_03.amc"
if [ -f "$run_amc" ]; then
  "$bin" import-bvh "$run_amc" --action run --out "$work/run_acclaim.json" >"$work/log" &&
    ok || bad "import-bvh 127_03.amc failed"
  grep -q "map 'acclaim'" "$work/log" && ok || bad "AMC not read with the acclaim map: $(cat "$work/log")"
  grep -q "332 frames at 120 fps" "$work/log" && ok || bad "AMC frames or rate: $(cat "$work/log")"
  grep -q '"name": "run_acclaim_l_leg"' "$work/run_acclaim.json" && ok || bad "AMC unit names"
  "$bin" motion --from-bvh "$run_amc" --amc-fps 60 --asf "$2/mocap-dev/run/127.asf" --plot "$work/run.png" \
    >"$work/log" && grep -q "332 frames at 60 fps" "$work/log" && ok || bad "motion --from-bvh AMC --amc-fps: $(cat "$work/log")"
  rm -f "$work/run_acclaim.json" "$work/run.png" "$work/log"
  # A captured jump keeps its flight (root.up) and the summary reports it.
  "$bin" import-bvh "$2/mocap-dev/jump/13_39.bvh" --span 0.14:1.86 --action jump --out "$work/jump.json" >"$work/log" &&
    grep -qE "flight 0\.(2[5-9]|[3-9])" "$work/log" && ok || bad "13_39 jump flight: $(cat "$work/log")"
  grep -q '"root.up"' "$work/jump.json" && ok || bad "13_39 jump: no root.up channel"
  grep -q '"root.tilt"' "$work/jump.json" && ok || bad "13_39 jump: no pelvis channels"
  rm -f "$work/jump.json" "$work/log"
else
  echo "SKIP: $run_amc is absent (../shared/mocap-dev)"
fi

if [ -f "$walk" ]; then
  "$bin" import-bvh "$walk" --map cmu --action walk --out "$work/walk_cmu.json" >"$work/log" && ok || bad "import-bvh walk.bvh failed"
  grep -q "inserted T-pose skipped" "$work/log" && ok || bad "T-pose not reported: $(cat "$work/log")"
  grep -q "CMU units" "$work/log" && ok || bad "unit not reported"
  "$bin" motion --action walk --source captured --captured "$work/walk_cmu.json" --mutate --seed 4 \
    --out "$work/walk.json" >/dev/null && ok || bad "captured walk mutation failed"
  grep -q '"unit": "walk_cmu_l_leg"' "$work/walk.json" && ok || bad "captured units not in the motion"
  "$bin" motion --action run --mutate --seed 4 --captured "$work/walk_cmu.json" --out "$work/run.json" >/dev/null &&
    ok || bad "authored run with the captured pool failed"
  "$bin" motion --from-bvh "$walk" --plot "$work/cmp.png" --out "$work/cap.json" --bvh "$work/cap.bvh" >/dev/null &&
    ok || bad "motion --from-bvh failed"
  head -c 8 "$work/cmp.png" | od -An -c | grep -q 'P   N   G' && ok || bad "cmp.png is not a PNG"
  grep -q '"kind": "actionlet"' "$work/cap.json" && ok || bad "capture JSON lacks actionlets"
  if command -v python3 >/dev/null; then
    python3 - "$work/cmp.png" <<'PY' && ok || bad "cmp.png does not decode"
import struct, sys, zlib
d = open(sys.argv[1], "rb").read()
i, idat, w, h = 8, b"", 0, 0
while i < len(d):
    n = struct.unpack(">I", d[i:i + 4])[0]
    t = d[i + 4:i + 8]
    if zlib.crc32(d[i + 4:i + 8 + n]) != struct.unpack(">I", d[i + 8 + n:i + 12 + n])[0]:
        sys.exit("bad CRC")
    if t == b"IHDR":
        w, h = struct.unpack(">II", d[i + 8:i + 16])
        depth, ctype = d[i + 16], d[i + 17]
    if t == b"IDAT":
        idat += d[i + 8:i + 8 + n]
    i += 12 + n
channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
assert w == 1200 and h > 400, (w, h)
assert len(zlib.decompress(idat)) == (w * channels * depth // 8 + 1) * h
PY
  fi
  expect_error 2 "'hip' is not a joint of" import-bvh "$walk" --map daz --action x --out "$work/x.json"
else
  echo "SKIP: $walk is absent (../shared/assets-thirdparty)"
fi
if [ -f "$pirouette" ]; then
  "$bin" import-bvh "$pirouette" --map daz --action pirouette --out "$work/pirouette.json" >"$work/log" &&
    ok || bad "import-bvh pirouette.bvh failed"
  grep -q "centimetres" "$work/log" && ok || bad "cm not detected"
else
  echo "SKIP: $pirouette is absent (../shared/assets-thirdparty)"
fi
ls "$work" | grep -q tmp && bad "temporary files left: $(ls "$work")" || ok

echo "mocap_cli_test: $pass passed, $failed failed"
[ "$failed" = 0 ]
