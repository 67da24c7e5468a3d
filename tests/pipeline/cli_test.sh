#!/usr/bin/env bash
# End-to-end checks of the actionfarm command line: outputs, exit codes, one-line errors, and no
# partial files on bad input. Usage: cli_test.sh path/to/actionfarm
set -u
bin="$1"
work="$(mktemp -d)"
trap 'umount "$work/mnt" 2>/dev/null; rm -rf "$work"' EXIT
# shellcheck source=../cli_lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/../cli_lib.sh"

# Listing.
out=$("$bin" actions) || bad "actions failed"
for a in walk run jump jump_forward wave wave_two_hands squat kick punch pick_up sit_down stand_up turn_around clap; do
  printf '%s\n' "$out" | grep -q "^$a " && ok || bad "actions lacks $a"
done

# A motion with every output.
if "$bin" motion --action run --seed 3 --mutate --fps 60 --out "$work/run.json" --bvh "$work/run.bvh" \
    --plot "$work/run.png" --sheet "$work/sheet.png" >/dev/null; then
  for f in run.json run.bvh run.png sheet.png; do [ -s "$work/$f" ] && ok || bad "$f missing"; done
  grep -q '"fps": 60' "$work/run.json" && ok || bad "fps not recorded"
  head -c 4 "$work/run.png" | od -An -c | grep -q 'P   N   G' && ok || bad "run.png is not a PNG"
  head -1 "$work/run.bvh" | grep -q HIERARCHY && ok || bad "run.bvh has no HIERARCHY"
else
  bad "motion --action run failed"
fi
ls "$work" | grep -q tmp && bad "temporary files left: $(ls "$work")" || ok

# Same seed, same bytes; another seed, other bytes.
"$bin" motion --action walk --mutate --seed 11 --out "$work/a.json" >/dev/null
"$bin" motion --action walk --mutate --seed 11 --out "$work/b.json" >/dev/null
"$bin" motion --action walk --mutate --seed 12 --out "$work/c.json" >/dev/null
cmp -s "$work/a.json" "$work/b.json" && ok || bad "same seed gave different bytes"
cmp -s "$work/a.json" "$work/c.json" && bad "different seeds gave the same bytes" || ok
rm -f "$work/a.json" "$work/b.json" "$work/c.json"

# A sequence with both junction strategies.
for j in transition blend; do
  "$bin" motion --sequence walk,run,jump --junction "$j" --out "$work/seq_$j.json" >/dev/null && ok || bad "sequence $j failed"
  grep -q '"action": "run"' "$work/seq_$j.json" && ok || bad "sequence $j lacks the run label"
done

# Cut and paste (Table 2): walk with a wave inserted is longer by the cut plus the transitions.
"$bin" motion --action walk --insert wave:0.2:2.4@1.5 --out "$work/ins.json" >/dev/null && ok || bad "insert failed"
grep -q '"action": "wave"' "$work/ins.json" && ok || bad "inserted wave not labelled"
"$bin" actions --units | grep -q '^walk_leg .*limb.*periodic' && ok || bad "actions --units lacks walk_leg"

# Cameras: sampled cameras around a simulated walk, OpenCV YAML per camera, labels, views.
if "$bin" cameras --action walk --fps 10 --out "$work/cams" >/dev/null; then
  for f in cameras.json camera_000.yml camera_003.yml views.png; do [ -s "$work/cams/$f" ] && ok || bad "cameras: $f missing"; done
  head -1 "$work/cams/camera_000.yml" | grep -q '%YAML:1.0' && ok || bad "camera_000.yml is not FileStorage YAML"
  grep -q '"points_2d"' "$work/cams/cameras.json" && ok || bad "cameras.json lacks points_2d"
else
  bad "cameras --action walk failed"
fi
printf '{"format": "actionfarm.cameras", "version": 1, "count": 2, "sweep": {"grid": [{"name": "azimuth_deg", "values": [0, 90, 180]}, {"name": "focal_mm", "values": [24, 50]}]}, "path": {"kind": "orbit", "orbit_deg_per_s": 20}}' >"$work/grid.json"
"$bin" cameras --action wave --spec "$work/grid.json" --out "$work/grid" >/dev/null && ok || bad "grid sweep failed"
[ "$(grep -c '"design"' "$work/grid/cameras.json")" = 6 ] && ok || bad "grid sweep should give 6 cameras with design coordinates"
rm -rf "$work/cams" "$work/grid" "$work/grid.json"

# Skin: the humanoid, a posed frame with ground truth, an animation.
"$bin" make-humanoid --height 1.62 --girth 1.1 --out "$work/h.glb" >/dev/null && ok || bad "make-humanoid failed"
head -c 4 "$work/h.glb" | grep -q glTF && ok || bad "h.glb is not a GLB"
"$bin" motion --action kick --fps 10 --out "$work/kick.json" >/dev/null
"$bin" pose --motion "$work/kick.json" --frame 9 --ground-truth "$work/gt.json" --out "$work/posed.glb" >/dev/null &&
  ok || bad "pose --frame failed"
grep -q '"coco17_world"' "$work/gt.json" && ok || bad "gt.json lacks coco17_world"
"$bin" pose --motion "$work/kick.json" --all-frames --out "$work/anim.glb" >/dev/null && ok || bad "pose --all-frames failed"
[ -s "$work/anim.glb" ] && ok || bad "anim.glb missing"
rm -f "$work/h.glb" "$work/posed.glb" "$work/anim.glb" "$work/gt.json"

# Render: frames (EXR with every AOV, PNGs), labels, and the same bytes on 1 and 2 threads.
if "$bin" render --motion "$work/kick.json" --start 3 --frames 2 --width 64 --height 48 --spp 4 \
    --threads 1 --out "$work/r1" >/dev/null; then
  for f in 000003.exr 000004.exr 000003.png 000003_part.png labels.json; do
    [ -s "$work/r1/$f" ] && ok || bad "render: $f missing"
  done
  grep -q '"visibility"' "$work/r1/labels.json" && ok || bad "labels.json lacks visibility"
  [ -z "$(find "$work/r1" -name '.*')" ] && ok || bad "render left temporary files"
  "$bin" render --motion "$work/kick.json" --start 3 --frames 2 --width 64 --height 48 --spp 4 \
    --threads 2 --out "$work/r2" --quiet >/dev/null
  cmp -s "$work/r1/000004.exr" "$work/r2/000004.exr" && ok || bad "render: 1 and 2 threads differ"
  cmp -s "$work/r1/labels.json" "$work/r2/labels.json" && ok || bad "render: labels differ"
else
  bad "render failed"
fi
rm -rf "$work/r1" "$work/r2"
# Render options: an HDR environment map, a folder of backplates, a ground texture, random body
# colours (the images come from our own renders, so no other tool is needed).
mkdir -p "$work/bgs"
if "$bin" render --motion "$work/kick.json" --frames 1 --width 64 --height 32 --spp 1 --no-ground \
    --out "$work/envsrc" --quiet; then
  cp "$work/envsrc/000000.exr" "$work/env.exr"
  cp "$work/envsrc/000000.png" "$work/bgs/plate.png"
  "$bin" render --motion "$work/kick.json" --frames 1 --width 48 --height 32 --spp 2 --env-map "$work/env.exr" \
    --env-rotation 90 --background "$work/bgs" --ground-texture "$work/bgs/plate.png" --body-colors-seed 7 --props 3 \
    --motion-blur --aperture 0.02 --out "$work/ropt" --quiet && [ -s "$work/ropt/000000.exr" ] && ok ||
    bad "render with env map, backplates, ground texture, blur and depth of field failed"
  grep -q "plate.png" "$work/ropt/labels.json" && ok || bad "labels.json does not name the backplate"
else
  bad "render (env source) failed"
fi
rm -rf "$work/envsrc" "$work/ropt"

# The farm: a tiny spec, killed with SIGKILL mid-run and resumed, equals an uninterrupted run.
printf '%s\n' '{"format": "actionfarm.corpus", "version": 1, "name": "tiny", "seed": 3,' \
  '"actions": ["walk", "clap"], "clips_per_action": 2, "fps": 15, "max_frames": 8,' \
  '"camera": {"sampler": {"margin_px": 2}}, "render": {"width": 64, "height": 48, "spp": 2}}' \
  >"$work/tiny.json"
if "$bin" farm --spec "$work/tiny.json" --out "$work/farm_ref" --quiet; then
  ok
  "$bin" farm --spec "$work/tiny.json" --out "$work/farm_kill" --quiet --threads 1 &
  pid=$!
  sleep 1
  kill -9 "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  "$bin" farm --spec "$work/tiny.json" --out "$work/farm_kill" --quiet && ok || bad "farm resume failed"
  diff -r "$work/farm_ref" "$work/farm_kill" >/dev/null && ok || bad "farm after kill -9 + resume differs"
  "$bin" verify "$work/farm_ref" >/dev/null 2>&1 && ok || bad "verify of a fresh dataset failed"
  out=$("$bin" farm --spec "$work/tiny.json" --out "$work/farm_ref") && ok || bad "farm re-run failed"
  case "$out" in *"0 rendered, 4 already done"*) ok ;; *) bad "farm re-run rendered again: $out" ;; esac
else
  bad "farm failed"
fi
rm -rf "$work/farm_kill"

# A full disk (a small tmpfs, root only): refused up front from the estimate; with the check off,
# the run stops at ENOSPC keeping the finished clips, and resumes to the uninterrupted bytes.
if [ "$(id -u)" = 0 ] && mkdir -p "$work/mnt" && mount -t tmpfs -o size=64k tmpfs "$work/mnt" 2>/dev/null; then
  err=$("$bin" farm --spec "$work/tiny.json" --out "$work/mnt/ds" --quiet 2>&1)
  rc=$?
  [ "$rc" = 2 ] && ok || bad "farm on a 64 kB disk exited $rc"
  case "$err" in *"--out: the 4 clip(s) left need about "*" MB, and '$work/mnt/ds' has "*" free"*) ok ;;
  *) bad "no disk estimate error: $err" ;; esac
  [ -z "$(find "$work/mnt/ds/clips" -mindepth 1 2>/dev/null)" ] && ok || bad "clips written on refusal"
  mount -o remount,size=240k "$work/mnt"
  err=$("$bin" farm --spec "$work/tiny.json" --out "$work/mnt/ds" --quiet --no-space-check 2>&1)
  rc=$?
  [ "$rc" = 2 ] && ok || bad "farm on a full disk exited $rc"
  case "$err" in *"is full: stopping after "*" clip(s)"*) ok ;; *) bad "no disk-full message: $err" ;; esac
  n=$(wc -l <"$work/mnt/ds/manifest.jsonl")
  [ "$n" -ge 1 ] && [ "$n" -lt 4 ] && ok || bad "$n clips listed after the disk filled"
  [ -z "$(find "$work/mnt/ds/clips" -maxdepth 1 -name '.*')" ] && ok || bad "temporary clip left on a full disk"
  mount -o remount,size=4m "$work/mnt"
  "$bin" farm --spec "$work/tiny.json" --out "$work/mnt/ds" --quiet && ok || bad "resume after freeing space failed"
  diff -r "$work/farm_ref" "$work/mnt/ds" >/dev/null && ok || bad "dataset after a full disk + resume differs"
  umount "$work/mnt"
else
  echo "SKIP: the full-disk checks need root and a tmpfs mount"
fi

# Bad input: exit 2, one line naming the field and value, nothing written.
expect_error 2 "unknown action 'moonwalk'" motion --action moonwalk --out "$work/x.json"
expect_error 2 "unknown action 'fly'" motion --sequence walk,fly --out "$work/x.json"
expect_error 2 "fps = 0" motion --action walk --fps 0 --out "$work/x.json"
expect_error 2 "fps = -3" motion --action walk --fps -3 --out "$work/x.json"
expect_error 2 "duration = -1" motion --action walk --duration -1 --out "$work/x.json"
expect_error 2 "duration = 0" motion --action walk --duration 0 --out "$work/x.json"
# Sizes past the documented maxima are refused before anything is built (issue 18: --duration 1e9
# grew to 7 GB and aborted).
expect_error 2 "duration = 1000000000 s is outside (0, 600] s" motion --action walk --mutate --duration 1e9 --out "$work/x.json"
expect_error 2 "fps = 1000000 is outside (0, 1000]" motion --action walk --fps 1e6 --out "$work/x.json"
printf '{"format": "actionfarm.actions", "version": 1, "units": [], "actions": [{"name": "long", "duration_s": 1e308, "units": []}]}' >"$work/long.json"
expect_error 2 "actions[0].duration_s" motion --db "$work/long.json" --action long --mutate --out "$work/x.json"
expect_error 2 "does not exist" motion --action walk --out "$work/no/such/dir/x.json"
expect_error 2 "--bvh" motion --action walk --out "$work/x.json" --bvh "$work/no/x.bvh"
expect_error 2 "unknown strategy 'glue'" motion --sequence walk,run --junction glue --out "$work/x.json"
expect_error 2 "is not SOURCE:T_BEGIN:T_END@T_TARGET" motion --action walk --insert wave:1@2 --out "$work/x.json"
expect_error 2 "outside 'wave'" motion --action walk --insert wave:0.5:9@1 --out "$work/x.json"
expect_error 2 "--plot-dofs" motion --action walk --plot-dofs l_tail --out "$work/x.json"
printf '{"format": "actionfarm.actions", "version": 1, "units": [{"name": "u", "type": "joint", "channels": {"l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 1, "T": 1.5}]}}}]}' >"$work/bad_T.json"
expect_error 2 "bad_T.json: units[0].channels.l_knee.flexion.segments[0].T: T = 1.5" actions --db "$work/bad_T.json"
printf '{"format": "actionfarm.actions", "version": 1, "actions": [{"name": "a", "duration_s": -2}]}' >"$work/bad_d.json"
expect_error 2 "actions[0].duration_s: duration -2 s" motion --action a --db "$work/bad_d.json" --out "$work/x.json"
printf '{"format": "actionfarm.actions", "version": 1, "actions": [' >"$work/trunc.json"
expect_error 2 "trunc.json: malformed JSON" actions --db "$work/trunc.json"
printf '{"format": "actionfarm.actions", "version": 1e999}' >"$work/overflow.json"
expect_error 2 "overflow.json: malformed JSON: number overflow parsing '1e999'" \
  actions --db "$work/overflow.json"
# A motion JSON edited by hand: the file, the field and the value (python3 rewrites one field).
bad_motion() {  # bad_motion NAME PYTHON-STATEMENT-ON-j
  python3 -c "import json, sys; j = json.load(open(sys.argv[1])); $2; json.dump(j, open(sys.argv[2], 'w'))" \
    "$work/kick.json" "$work/$1.json"
}
bad_motion m_fps "j['fps'] = 0"
expect_error 2 "m_fps.json: fps: 0 is outside (0, 1000]" render --motion "$work/m_fps.json" --out "$work/r"
bad_motion m_h "j['body_height_m'] = -1.5"
expect_error 2 "m_h.json: body_height_m: -1.5 must be > 0" pose --motion "$work/m_h.json" --frame 0 --out "$work/x.glb"
bad_motion m_frames "j['frames'] = 0"
expect_error 2 "m_frames.json: frames: 0 is outside [1, " cameras --motion "$work/m_frames.json" --out "$work/c"
bad_motion m_angle "j['angles_deg'][2][3] = 400"
expect_error 2 "m_angle.json: angles_deg[2][3]: l_shoulder.flexion = 400 deg is outside its range [-60, 180] deg" render --motion "$work/m_angle.json" --out "$work/r"
bad_motion m_label "j['labels'][0]['end_frame'] = 500"
kick_frames=$(python3 -c "import json, sys; print(json.load(open(sys.argv[1]))['frames'])" "$work/kick.json")
expect_error 2 "m_label.json: labels[0]: frames [0, 500) are not a span of [0, $kick_frames)" render --motion "$work/m_label.json" --out "$work/r"
expect_error 2 "no_such.json" actions --db "$work/no_such.json"
expect_error 2 "girth" make-humanoid --girth 3 --out "$work/x.glb"
expect_error 2 "frame 99" pose --motion "$work/kick.json" --frame 99 --out "$work/x.glb"
printf 'glTF\002\000\000\000' >"$work/trunc.glb"
expect_error 2 "trunc.glb" pose --motion "$work/kick.json" --model "$work/trunc.glb" --out "$work/x.glb"
rm -f "$work/trunc.glb"
printf '{"format": "actionfarm.cameras", "version": 1, "sampler": {"focal_mm": {"uniform": [50, 20]}}}' >"$work/cam_bad.json"
expect_error 2 "cam_bad.json: sampler.focal_mm" cameras --action walk --spec "$work/cam_bad.json" --out "$work/c"
printf '{"format": "actionfarm.cameras", "version": 1, "sampler": {"width_px": 0}}' >"$work/cam_w.json"
expect_error 2 "width_px" cameras --action walk --spec "$work/cam_w.json" --out "$work/c"
printf '{"format": "actionfarm.cameras", "version": 1, "path": {"kind": "spin"}}' >"$work/cam_p.json"
expect_error 2 "cam_p.json: path.kind" cameras --action walk --spec "$work/cam_p.json" --out "$work/c"
printf '{"format": "actionfarm.cameras", "version": 1, "lens": 3}' >"$work/cam_k.json"
expect_error 2 "cam_k.json: lens: unknown key" cameras --action walk --spec "$work/cam_k.json" --out "$work/c"
expect_error 2 "--spp" render --motion "$work/kick.json" --spp 0 --out "$work/r"
expect_error 2 "--width" render --motion "$work/kick.json" --width 100000 --out "$work/r"
expect_error 2 "no_such.json" render --motion "$work/no_such.json" --out "$work/r"
expect_error 2 "no_such.glb" render --motion "$work/kick.json" --model "$work/no_such.glb" --out "$work/r"
expect_error 2 "no_such.exr" render --motion "$work/kick.json" --env-map "$work/no_such.exr" --out "$work/r"
expect_error 2 "--background" render --motion "$work/kick.json" --background "$work/nowhere" --out "$work/r"
expect_error 2 "--turbidity" render --motion "$work/kick.json" --turbidity 20 --out "$work/r"
printf 'not an image' >"$work/bgs/broken.exr"
expect_error 2 "broken.exr" render --motion "$work/kick.json" --env-map "$work/bgs/broken.exr" --out "$work/r"
rm -f "$work/bgs/broken.exr"
expect_error 2 "--ground-tile" render --motion "$work/kick.json" --ground-tile 0 --out "$work/r"
expect_error 2 "cannot create" render --motion "$work/kick.json" --frames 1 --out "$work/kick.json/frames"
expect_error 2 "--shard" farm --spec "$work/tiny.json" --out "$work/f" --shard 2/2
expect_error 2 "--shard" farm --spec "$work/tiny.json" --out "$work/f" --shard 0/0
expect_error 2 "another spec" farm --out "$work/farm_ref"
printf '{"format": "actionfarm.corpus", "version": 1, "seed": 1, "render": {"spp": 0}}' >"$work/bad_spec.json"
expect_error 2 "bad_spec.json: does not match the corpus schema: /render/spp" farm --spec "$work/bad_spec.json" --out "$work/f"
expect_error 2 "no_spec.json" farm --spec "$work/no_spec.json" --out "$work/f"
# realism: our own BVH exports laid out like a capture folder, a small report, and its errors.
mkdir -p "$work/real/walk" "$work/real/squat" "$work/real/not_an_action"
"$bin" motion --action walk --mutate --seed 501 --out "$work/rw.json" --bvh "$work/real/walk/w1.bvh" >/dev/null
"$bin" motion --action squat --mutate --seed 502 --out "$work/rs.json" --bvh "$work/real/squat/s1.bvh" >/dev/null
rm -f "$work/rw.json" "$work/rs.json"
if out=$("$bin" realism --real "$work/real" --clips-per-action 3 --out "$work/rl"); then
  for f in realism.json realism.md confusion.png stat_speed_m_s.png stat_cadence_steps_min.png; do
    [ -s "$work/rl/$f" ] && ok || bad "realism: $f missing"
  done
  printf '%s\n' "$out" | grep -q 'macro recall' && ok || bad "realism summary lacks the macro recall"
  grep -q '"format": "actionfarm.realism"' "$work/rl/realism.json" && ok || bad "realism.json format"
  grep -q '"not_an_action/"' "$work/rl/realism.json" && ok || bad "unknown action folder not reported"
  ls -a "$work/rl" | grep -q tmp && bad "realism left its staging folder" || ok
else
  bad "realism failed"
fi
rm -rf "$work/rl"
expect_error 2 "--real" realism --real "$work/no_such_dir" --out "$work/rl"
expect_error 2 "--clips-per-action" realism --real "$work/real" --clips-per-action 0 --out "$work/rl"
expect_error 2 "--window-s" realism --real "$work/real" --window-s 100 --out "$work/rl"
printf '{"format": "actionfarm.realism_spans", "version": 1, "spans": {"walk/w1.bvh": [[2, 1]]}}' >"$work/spans_bad.json"
expect_error 2 "spans_bad.json: spans.walk/w1.bvh[0]" realism --real "$work/real" --spans "$work/spans_bad.json" --out "$work/rl"
printf '{"format": "actionfarm.realism_spans", "version": 1, "spans": {"walk/nope.bvh": [[0, 1]]}}' >"$work/spans_key.json"
expect_error 2 "no capture 'walk/nope.bvh'" realism --real "$work/real" --spans "$work/spans_key.json" --out "$work/rl"
printf 'HIERARCHY\nROOT x\n' >"$work/real/walk/broken.bvh"
expect_error 2 "broken.bvh" realism --real "$work/real" --out "$work/rl"
rm -rf "$work/real" "$work/spans_bad.json" "$work/spans_key.json"

if [ "$(id -u)" != 0 ]; then
  mkdir "$work/ro" && chmod a-w "$work/ro"
  expect_error 2 "not writable" motion --action walk --out "$work/ro/x.json"
else
  echo "SKIPPED: unwritable-directory check (running as root, which can write anywhere)"
fi

echo "$pass passed, $failed failed"
[ "$failed" = 0 ]
