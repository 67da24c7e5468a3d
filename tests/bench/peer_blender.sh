#!/usr/bin/env bash
# Peer comparison: `actionfarm render` vs Blender Cycles (CPU) on the same posed body, camera and
# lighting. Interleaves timed frames (ours, Cycles, ours, Cycles, ...), prints a table, medians
# and the ratio, then checks the camera conversion (silhouette IoU) and the lighting conventions.
#
#   tests/bench/peer_blender.sh [--spp N] [--bounces B] [--threads T] [--width W --height H]
#       [--reps R] [--bin PATH] [--out DIR] [--frame F] [--camera N] [--persistent] [--no-checks]
#       [--map-resolution N]  (Cycles world importance map; Blender's default is 1024)
#       [--sun W/m2] [--sun-elevation DEG] [--sun-azimuth DEG] [--sun-angle DEG]  (sun check;
#       default azimuth: 45 deg to the side of the camera, so the lit side is seen)
#       [--zoom F]  (focal length × F about the principal point: the body fills more of the frame,
#       so the timing weighs path tracing on the body, not background lookups)
#       [--quality [LEVELS]]  (also the speed at equal quality: relative RMSE against each renderer's
#       own 1024-spp reference at LEVELS spp, default 4,16,64; see peer_blender.py cmd_quality)
#       [--cpus LIST]  (taskset CPU list for both renderers, e.g. 0 with --threads 1: on a VM whose
#       vCPUs differ in speed, an unpinned 1-thread run lands on either and the pairs disagree)
#
# What the numbers include:
#   ours frame      the "frame N: X s" our CLI prints: the pixel loop only (scene already built and
#                   committed; no process start, glTF load, skinning, BVH build or file writes).
#   ours process    wall time of the whole `actionfarm render` process, for reference.
#   Cycles render() wall time of bpy.ops.render.render(write_still=True) in a Blender that has the
#                   scene loaded and has rendered it once (warm-up): Cycles' scene sync (BVH
#                   build, world importance map, shaders), path tracing, EXR write.
#   Cycles after sync  from Cycles' "Sample 0/N" status to the end of render(): path tracing +
#                   writing the EXR (~10 ms); the closest peer of "ours frame".
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
spp=16 bounces=1 threads=2 width=320 height=240 reps=5 frame=20 camera=0 map_res=256
bin="" out="$root/build/peer-blender" persistent="" checks=1 cpus="" zoom=1 quality=""
sun=3 sun_elev=40 sun_azim="" sun_angle=2 env_strength=1
usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit "${1:-0}"; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --spp) spp="$2"; shift 2 ;;
    --bounces) bounces="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --width) width="$2"; shift 2 ;;
    --height) height="$2"; shift 2 ;;
    --reps) reps="$2"; shift 2 ;;
    --bin) bin="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --frame) frame="$2"; shift 2 ;;
    --camera) camera="$2"; shift 2 ;;
    --map-resolution) map_res="$2"; shift 2 ;;
    --persistent) persistent="--persistent"; shift ;;
    --sun) sun="$2"; shift 2 ;;
    --sun-elevation) sun_elev="$2"; shift 2 ;;
    --sun-azimuth) sun_azim="$2"; shift 2 ;;
    --sun-angle) sun_angle="$2"; shift 2 ;;
    --no-checks) checks=0; shift ;;
    --cpus) cpus="$2"; shift 2 ;;
    --zoom) zoom="$2"; shift 2 ;;
    --quality)
      quality="4,16,64"
      if [[ $# -gt 1 && "$2" =~ ^[0-9]+(,[0-9]+)*$ ]]; then quality="$2"; shift; fi
      shift ;;
    -h|--help) usage 0 ;;
    *) echo "peer_blender.sh: unknown argument '$1'" >&2; usage 2 >&2 ;;
  esac
done

# --- tools ---------------------------------------------------------------------------------
need=()
command -v blender >/dev/null || need+=(blender)
dpkg -s python3-numpy >/dev/null 2>&1 || need+=(python3-numpy)
command -v oiiotool >/dev/null || need+=(openimageio-tools)
if [[ ${#need[@]} -gt 0 ]]; then
  echo "installing ${need[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}"
fi

if [[ -z "$bin" ]]; then
  bin="$root/build/release/actionfarm"
  if [[ ! -x "$bin" ]]; then
    bin="$(ls -t "$root"/build/*/actionfarm 2>/dev/null | head -1 || true)"
  fi
fi
[[ -x "$bin" ]] || { echo "no actionfarm binary (build it, or pass --bin PATH)" >&2; exit 1; }
bin="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
py="$here/peer_blender.py"
blender_run() {  # blender_run LOG ARGS... ; Blender's chatter goes to LOG
  local logf="$1"; shift
  local pin=()
  [[ -n "$cpus" ]] && pin=(taskset -c "$cpus")
  if ! timeout 600 "${pin[@]}" blender -b --factory-startup --python "$py" -- "$@" >"$logf" 2>&1; then
    echo "Blender failed; last lines of $logf:" >&2; tail -30 "$logf" >&2; exit 1
  fi
}
echo "ours:    $bin"
echo "Blender: $(blender --version 2>/dev/null | head -1), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "work:    $out"

# --- shared inputs -------------------------------------------------------------------------
cd "$out"
"$bin" motion --action walk --out walk.json >/dev/null
"$bin" cameras --motion walk.json --out cams >/dev/null
cam="$out/cams/camera_$(printf %03d "$camera").yml"
[[ -f "$cam" ]] || { echo "no camera $cam" >&2; exit 1; }
if [[ "$zoom" != 1 ]]; then
  zcam="$out/cams/camera_zoom.yml"
  awk -v z="$zoom" '/camera_matrix/{k=1}
       k && /data:/ { sub(/.*\[ */, ""); n = split($0, v, / *, */);
         printf "   data: [ %.17g, 0., %.17g, 0., %.17g, %.17g,\n", v[1] * z, v[3], v[5] * z, v[6];
         k = 0; next } {print}' "$cam" >"$zcam"
  cam="$zcam"
fi
"$bin" pose --motion walk.json --frame "$frame" --out posed.glb >/dev/null
blender_run env.log env env.exr
if [[ -z "$sun_azim" ]]; then
  blender_run sunaz.log sun-azimuth "$cam" --offset 45
  sun_azim="$(sed -n 's/^SUN_AZIMUTH //p' sunaz.log)"
fi
echo "inputs:  walk.json, $cam, posed.glb (frame $frame), env.exr (256x128 linear)"

# Our command line (one argument a line); peer_blender.py appends --out and runs it.
ours_args() {  # ours_args FILE CAMERA LIGHTING
  local f="$1" c="$2" lighting="$3"
  {
    printf '%s\n' "$bin" render --motion "$out/walk.json" --start "$frame" --frames 1 \
      --camera "$c" --width "$width" --height "$height" --spp "$spp" --bounces "$bounces" \
      --threads "$threads" --no-ground --tonemap standard
    if [[ "$lighting" == env ]]; then
      # (Our CLI drops the sun whenever --env-map is given; --sun 0 makes that explicit.)
      printf '%s\n' --env-map "$out/env.exr" --env-strength "$env_strength" --background sky --sun 0
    else
      # Sun only: our sky cannot be switched off, so make it negligible; black background.
      printf '%s\n' --sky-intensity 1e-6 --background color:0,0,0 --sun "$sun" \
        --sun-elevation "$sun_elev" --sun-azimuth "$sun_azim" --sun-angle "$sun_angle"
    fi
  } >"$f"
}
common=(--glb "$out/posed.glb" --env "$out/env.exr" --env-strength "$env_strength"
        --spp "$spp" --bounces "$bounces" --threads "$threads" --width "$width" --height "$height"
        --map-resolution "$map_res" --sun "$sun" --sun-elevation "$sun_elev" --sun-azimuth "$sun_azim" --sun-angle "$sun_angle")

# --- timed pairs (environment lighting) ----------------------------------------------------
ours_args "$out/ours_env.txt" "$cam" env
echo
echo "== timing: $reps pairs, environment map lighting (ours, Cycles, ours, Cycles, ...)"
blender_run "$out/env_run.log" run "${common[@]}" --camera "$cam" --lighting env \
  --ours-args "$out/ours_env.txt" --out "$out/env" --reps "$reps" $persistent
cat "$out/env/report.txt"

if [[ -n "$quality" ]]; then
  # --- equal quality: error against each renderer's own converged reference -----------------
  echo
  echo "== equal quality: $quality spp against 1024-spp references, 3 timed runs a level"
  blender_run "$out/quality_run.log" quality "${common[@]}" --camera "$cam" --lighting env \
    --ours-args "$out/ours_env.txt" --out "$out/quality" --reps 3 --levels "$quality" $persistent
  cat "$out/quality/quality.txt"
fi

if [[ "$checks" == 1 ]]; then
  # --- sun-only lighting: sun direction / strength / angle conventions -----------------------
  ours_args "$out/ours_sun.txt" "$cam" sun
  for mat in principled matched; do
    echo
    echo "== check: sun only (elevation $sun_elev, azimuth $sun_azim, $sun W/m^2, $sun_angle deg)," \
      "Blender material $mat, 1 pair"
    blender_run "$out/sun_${mat}_run.log" run "${common[@]}" --camera "$cam" --lighting sun \
      --material "$mat" --ours-args "$out/ours_sun.txt" --out "$out/sun_$mat" --reps 1
    grep -E '^mean|^side' "$out/sun_$mat/report.txt"
  done
  echo
  echo "== check: environment map, Blender material matched (Fresnel-weighted Lambert + GGX), 1 pair"
  blender_run "$out/env_matched_run.log" run "${common[@]}" --camera "$cam" --lighting env \
    --material matched --ours-args "$out/ours_env.txt" --out "$out/env_matched" --reps 1
  grep -E '^mean|^side' "$out/env_matched/report.txt"

  # --- off-centre principal point and fy != fx: the shift / pixel-aspect conversion ----------
  off="$out/cams/camera_offcentre.yml"
  awk '/camera_matrix/{k=1}
       k && /data:/ { sub(/.*\[ */, ""); n = split($0, v, / *, */);
         printf "   data: [ %.17g, 0., %.17g, 0., %.17g, %.17g,\n", v[1], v[3] + 23.5, v[1] * 1.08, v[6] - 17.25;
         k = 0; next } {print}' "$cam" >"$off"
  ours_args "$out/ours_off.txt" "$off" env
  echo
  echo "== check: off-centre camera (cx + 23.5 px, cy - 17.25 px, fy = 1.08 fx), 1 pair"
  blender_run "$out/off_run.log" run "${common[@]}" --camera "$off" --lighting env \
    --ours-args "$out/ours_off.txt" --out "$out/offcentre" --reps 1
  grep -E '^silhouette|^coverage|body  ' "$out/offcentre/report.txt"
fi
echo
echo "results: $out/env/results.json, $out/env/side_by_side.png (ours | Cycles)"
