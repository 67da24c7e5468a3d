# Blender side of tests/bench/peer_blender.sh: renders the same posed body, camera and lighting
# as `actionfarm render` with Cycles, interleaving timed renders with runs of our binary.
#
#   blender -b --factory-startup --python peer_blender.py -- env OUT.exr
#   blender -b --factory-startup --python peer_blender.py -- run --glb posed.glb --camera cam.yml
#       --env env.exr --ours-args ours_args.txt --out DIR [--spp N --bounces B --threads T
#       --width W --height H --reps R --sun-elevation E --sun-azimuth A --sun-angle D --sun S
#       --lighting env|sun]
#   blender -b --factory-startup --python peer_blender.py -- quality (the run options)
#       [--levels 4,16,64 --ref-spp 1024]   (speed at equal error; see cmd_quality)
#
# Conventions (see peer_results.md): glTF world (+Y up) -> Blender world (+Z up) is
# (x, y, z) -> (x, -z, y), the glTF importer's conversion. OpenCV camera axes (x right, y down,
# z forward) -> Blender camera axes (x right, y up, looking down -Z) is diag(1, -1, -1).
import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import time

import numpy

if not hasattr(numpy, "bool"):  # Debian Blender 3.4's glTF importer uses numpy.bool (gone in 1.24)
    numpy.bool = bool

import bpy  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402

GLTF_TO_BLENDER = numpy.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def log(*a):
    print("[peer]", *a, flush=True)


# ------------------------------------------------------------------------------------------
# Environment map: a smooth sky gradient, ground colour and two coloured lobes (asymmetric, so
# a mirrored or rotated mapping shows on the body). Written in our map convention (which is
# documented to equal Cycles' equirectangular after the glTF import): row 0 = top (+Y),
# u = 0.5 + atan2(z, x) / 2pi in glTF world.

def env_rgb(d):
    """Linear RGB radiance for unit glTF-world directions d (..., 3)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    up = numpy.clip(y, 0.0, 1.0)[..., None]
    down = numpy.clip(-y, 0.0, 1.0)[..., None]
    horizon = numpy.array([0.85, 0.90, 1.00])
    zenith = numpy.array([0.20, 0.38, 0.85])
    ground = numpy.array([0.30, 0.24, 0.18])
    sky = horizon + (zenith - horizon) * numpy.sqrt(up)
    rgb = numpy.where((y >= 0.0)[..., None], sky, ground * (1.0 - 0.5 * down))
    warm = numpy.array([2.0, 0.9, 0.25])  # toward glTF +X, a little up
    a = numpy.array([1.0, 0.35, 0.0]) / math.hypot(1.0, 0.35)
    rgb = rgb + warm * numpy.clip(d @ a, 0.0, 1.0)[..., None] ** 6
    green = numpy.array([0.1, 0.9, 0.2])  # toward glTF +Z (the default camera's side varies)
    b = numpy.array([0.0, 0.2, 1.0]) / math.hypot(0.2, 1.0)
    rgb = rgb + green * numpy.clip(d @ b, 0.0, 1.0)[..., None] ** 8
    return rgb


def write_env(path, w=256, h=128):
    u = (numpy.arange(w) + 0.5) / w
    t = (numpy.arange(h) + 0.5) / h  # 0 at the top row
    phi = (u - 0.5) * 2.0 * math.pi
    el = (0.5 - t) * math.pi
    P, E = numpy.meshgrid(phi, el)  # (h, w), row 0 = top
    d = numpy.stack([numpy.cos(E) * numpy.cos(P), numpy.sin(E), numpy.cos(E) * numpy.sin(P)], -1)
    rgb = env_rgb(d)
    rgba = numpy.concatenate([rgb, numpy.ones((h, w, 1))], -1)[::-1]  # Blender rows: bottom-up
    img = bpy.data.images.new("env", w, h, alpha=True, float_buffer=True)
    img.pixels.foreach_set(rgba.astype(numpy.float32).ravel())
    scene = bpy.context.scene
    s = scene.render.image_settings
    s.file_format = "OPEN_EXR"
    s.color_depth = "32"
    s.color_mode = "RGB"
    s.exr_codec = "ZIP"
    img.save_render(path, scene=scene)
    log(f"environment {w}x{h} -> {path}, mean {rgb.reshape(-1, 3).mean(0).round(3).tolist()}")


# ------------------------------------------------------------------------------------------
# OpenCV FileStorage YAML (the subset `actionfarm cameras` writes).

def read_opencv_yaml(path):
    text = open(path).read()
    out = {}
    for m in re.finditer(r"^(\w+):\s*!!opencv-matrix\s+rows:\s*(\d+)\s+cols:\s*(\d+)\s+dt:\s*\w+\s+"
                         r"data:\s*\[([^\]]*)\]", text, re.M):
        vals = [float(v) for v in m.group(4).replace("\n", " ").split(",") if v.strip()]
        out[m.group(1)] = numpy.array(vals).reshape(int(m.group(2)), int(m.group(3)))
    for m in re.finditer(r"^(\w+):\s*([-+0-9.eE]+)\s*$", text, re.M):
        out[m.group(1)] = float(m.group(2))
    return out


def setup_camera(scene, cam_yml, width, height):
    c = read_opencv_yaml(cam_yml)
    W0, H0 = int(c["image_width"]), int(c["image_height"])
    K = c["camera_matrix"]
    if numpy.any(numpy.abs(c.get("distortion_coefficients", numpy.zeros(1))) > 0):
        log("WARNING: distortion coefficients are ignored (Blender has no Brown-Conrady model)")
    sx, sy = width / W0, height / H0  # the same rescaling as `actionfarm render --width/--height`
    fx, fy, cx, cy = K[0, 0] * sx, K[1, 1] * sy, K[0, 2] * sx, K[1, 2] * sy
    t = c["tvec"].reshape(3)
    if "R" in c:
        R = c["R"]
    else:  # Rodrigues
        rv = c["rvec"].reshape(3)
        R = numpy.array(Matrix.Rotation(numpy.linalg.norm(rv), 3, Vector((rv / max(numpy.linalg.norm(rv), 1e-300)).tolist())))
    cam_data = bpy.data.cameras.new("opencv")
    cam_data.type = "PERSP"
    cam_data.sensor_fit = "HORIZONTAL"  # viewplane width = sensor_width, whatever W vs H
    cam_data.sensor_width = 36.0
    cam_data.lens = fx * cam_data.sensor_width / width
    # Blender/Cycles: pixel width/height = aspect_x/aspect_y, and fy = fx * aspect_x/aspect_y.
    r = scene.render
    if fy >= fx:
        r.pixel_aspect_x, r.pixel_aspect_y = fy / fx, 1.0
    else:
        r.pixel_aspect_x, r.pixel_aspect_y = 1.0, fx / fy
    # Shifts are in units of the fitted (horizontal) viewplane extent, i.e. of width pixels;
    # vertical pixels are fx/fy horizontal-pixel units tall; OpenCV y points down.
    cam_data.shift_x = (0.5 * width - cx) / width
    cam_data.shift_y = (cy - 0.5 * height) * (fx / fy) / width
    cam_data.clip_start = 0.01
    cam_data.clip_end = 1000.0
    cam = bpy.data.objects.new("opencv", cam_data)
    scene.collection.objects.link(cam)
    cam_to_world = GLTF_TO_BLENDER @ R.T @ numpy.diag([1.0, -1.0, -1.0])
    centre = GLTF_TO_BLENDER @ (-R.T @ t)
    M = Matrix.Identity(4)
    for i in range(3):
        for j in range(3):
            M[i][j] = cam_to_world[i, j]
        M[i][3] = centre[i]
    cam.matrix_world = M
    scene.camera = cam
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    return dict(fx=fx, fy=fy, cx=cx, cy=cy, lens=cam_data.lens, shift_x=cam_data.shift_x,
                shift_y=cam_data.shift_y, centre_blender=centre.tolist())


def sun_direction_gltf(elev_deg, azim_deg):
    e, a = math.radians(elev_deg), math.radians(azim_deg)
    return numpy.array([math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)])


def setup_world_and_sun(scene, args):
    world = bpy.data.worlds.new("peer")
    scene.world = world
    world.use_nodes = True
    nt = world.node_tree
    nt.nodes.clear()
    bg = nt.nodes.new("ShaderNodeBackground")
    outn = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(bg.outputs["Background"], outn.inputs["Surface"])
    if args.lighting == "env":
        tex = nt.nodes.new("ShaderNodeTexEnvironment")
        tex.image = bpy.data.images.load(os.path.abspath(args.env))
        tex.image.colorspace_settings.name = "Linear"
        tex.projection = "EQUIRECTANGULAR"
        tex.interpolation = "Linear"
        nt.links.new(tex.outputs["Color"], bg.inputs["Color"])
        bg.inputs["Strength"].default_value = args.env_strength
    else:
        bg.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        bg.inputs["Strength"].default_value = 0.0
    # Importance-sampled map like our env NEE. Cycles bakes the world shader into a
    # res x res/2 table at every render (1024 by default: ~1.5 s here); ours builds its CDF from
    # the map's own 256 x 128 texels, so use the map's width.
    if args.map_resolution > 0:
        world.cycles.sampling_method = "MANUAL"
        world.cycles.sample_map_resolution = args.map_resolution
    else:
        world.cycles.sampling_method = "AUTOMATIC"  # Blender's default
    if args.lighting == "sun" and args.sun > 0:
        light = bpy.data.lights.new("sun", "SUN")
        light.energy = args.sun  # W/m^2 irradiance
        light.angle = math.radians(args.sun_angle)  # angular diameter
        light.cycles.cast_shadow = True
        obj = bpy.data.objects.new("sun", light)
        scene.collection.objects.link(obj)
        d = GLTF_TO_BLENDER @ sun_direction_gltf(args.sun_elevation, args.sun_azimuth)
        # A sun lamp shines along its local -Z, so +Z points at the sun.
        obj.rotation_mode = "QUATERNION"
        obj.rotation_quaternion = Vector(d.tolist()).to_track_quat("Z", "Y")
        obj.location = (0.0, 0.0, 10.0)


def use_matched_materials():
    """Replace each imported Principled BSDF by (1 - F) Lambert + F GGX, F = dielectric Fresnel
    (IOR 1.5, F0 = 0.04) at the shading normal: close to our glTF model (Lambert weighted by
    1 - F plus GGX), unlike Cycles 3.4's Principled (Burley diffuse + specular added on top)."""
    for m in bpy.data.materials:
        if not m.use_nodes:
            continue
        nt = m.node_tree
        p = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
        outn = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial"), None)
        if p is None or outn is None:
            continue
        if p.inputs["Base Color"].links or p.inputs["Roughness"].links:
            log(f"WARNING: material {m.name} is textured; the matched material uses constants")
        base = tuple(p.inputs["Base Color"].default_value)
        rough = p.inputs["Roughness"].default_value
        diff = nt.nodes.new("ShaderNodeBsdfDiffuse")
        diff.inputs["Color"].default_value = base
        diff.inputs["Roughness"].default_value = 0.0  # Lambert
        gloss = nt.nodes.new("ShaderNodeBsdfGlossy")
        gloss.distribution = "GGX"
        gloss.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        gloss.inputs["Roughness"].default_value = rough  # alpha = roughness^2, as ours
        fres = nt.nodes.new("ShaderNodeFresnel")
        fres.inputs["IOR"].default_value = 1.5
        mix = nt.nodes.new("ShaderNodeMixShader")
        nt.links.new(fres.outputs["Fac"], mix.inputs["Fac"])
        nt.links.new(diff.outputs["BSDF"], mix.inputs[1])
        nt.links.new(gloss.outputs["BSDF"], mix.inputs[2])
        nt.links.new(mix.outputs["Shader"], outn.inputs["Surface"])


def cmd_sun_azimuth(cam_yml, offset_deg):
    """Azimuth (ours: from +Z toward +X) of the horizontal direction toward the camera, + offset."""
    c = read_opencv_yaml(cam_yml)
    fwd = c["R"][2]  # camera +z (forward) in world
    az = math.degrees(math.atan2(-fwd[0], -fwd[2])) + offset_deg
    print(f"SUN_AZIMUTH {az % 360.0:.3f}", flush=True)


def setup_cycles(scene, args):
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = args.spp
    cy.use_adaptive_sampling = False
    cy.use_denoising = False
    cy.max_bounces = args.bounces
    cy.diffuse_bounces = cy.glossy_bounces = cy.transmission_bounces = args.bounces
    cy.volume_bounces = 0
    cy.transparent_max_bounces = 8
    cy.caustics_reflective = cy.caustics_refractive = True
    cy.sample_clamp_direct = cy.sample_clamp_indirect = 0.0  # no clamping (ours clamps nothing)
    cy.filter_type = "BOX"
    cy.filter_width = 1.0
    cy.seed = 0
    cy.use_animated_seed = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = args.threads
    scene.render.use_persistent_data = args.persistent
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.display_settings.display_device = "sRGB"
    s = scene.render.image_settings
    s.file_format = "OPEN_EXR"
    s.color_depth = "32"
    s.color_mode = "RGBA"
    s.exr_codec = "ZIP"
    scene.render.use_compositing = False
    scene.render.use_sequencer = False


# ------------------------------------------------------------------------------------------
# Timing: wall time of bpy.ops.render.render(write_still=True), plus the part after Cycles'
# scene sync (first "Sample" status line -> render_post) from the render_stats handler.

class StatsProbe:
    """Timestamps of Cycles' status lines. Blender 3.4 passes None to render_stats handlers, so
    the status text is read from our own stdout (fd 1, redirected to a file during a render):
    at each handler call the file's size tells which "Fra:..." line was just printed."""

    def __init__(self, log_path):
        self.log_path = log_path
        self.marks = []
        bpy.app.handlers.render_stats.append(self.on_stats)

    def on_stats(self, *_):
        try:
            self.marks.append((time.perf_counter(), os.fstat(1).st_size))
        except OSError:
            pass

    def render(self):
        """bpy.ops.render.render(write_still=True); returns (wall s, after-sync s or None, text)."""
        sys.stdout.flush()
        saved = os.dup(1)
        fd = os.open(self.log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.close(fd)
        self.marks = []
        try:
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            t1 = time.perf_counter()
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
        text = open(self.log_path, errors="replace").read()
        t_sample0 = None
        for t, size in self.marks:  # the first status whose last line is "Sample 0/N"
            line = text[:size].rstrip("\r\n").split("Fra:")[-1]
            if re.search(r"\| Sample 0/\d+", line):
                t_sample0 = t
                break
        return t1 - t0, (t1 - t_sample0 if t_sample0 is not None else None), text


def blender_render(scene, path, probe):
    scene.render.filepath = path
    wall, after_sync, text = probe.render()
    # Cycles' own clock (10 ms resolution): "Time:" of "Sample 0/N" and of "Finished".
    times = {}
    for m in re.finditer(r"Time:(\d+):(\d+\.\d+)[^\n]*?\| (Sample 0/\d+|Finished|Importance map)\s*$",
                         text, re.M):
        times.setdefault(m.group(3).split("/")[0], int(m.group(1)) * 60 + float(m.group(2)))
    cyc = None
    if "Sample 0" in times and "Finished" in times:
        cyc = times["Finished"] - times["Sample 0"]
    sync = times.get("Sample 0")
    return dict(wall=wall, after_sync=after_sync, cycles_clock_after_sync=cyc,
                cycles_clock_before_sampling=sync)


def run_ours(args_file, out_dir, timeout, spp=None, seed=None):
    argv = [line.rstrip("\n") for line in open(args_file) if line.strip()]
    if spp is not None:
        argv[argv.index("--spp") + 1] = str(spp)
    if seed is not None:
        argv += ["--seed", str(seed)]
    argv += ["--out", out_dir]
    t0 = time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"our renderer failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    m = re.search(r"frame (\d+): ([0-9.]+) s", p.stdout)
    if not m:
        raise SystemExit(f"no 'frame N: X s' line in:\n{p.stdout}")
    exr = os.path.join(out_dir, f"{int(m.group(1)):06d}.exr")
    return dict(frame=float(m.group(2)), process_wall=wall, exr=exr)


# ------------------------------------------------------------------------------------------
# Image comparison (everything in Blender's bottom-up row order).

def load_rgba(path, tmp_dir):
    """Float RGBA (h, w, 4) of an EXR; our multi-channel EXRs are cut to RGBA with oiiotool."""
    plain = os.path.join(tmp_dir, "rgba_" + os.path.basename(path))
    subprocess.run(["oiiotool", path, "--ch", "R,G,B,A", "-d", "float", "-o", plain], check=True)
    img = bpy.data.images.load(plain, check_existing=False)
    img.colorspace_settings.name = "Linear"
    w, h = img.size
    px = numpy.empty(w * h * 4, numpy.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, 4)


def srgb(x):
    x = numpy.clip(x, 0.0, 1.0)
    return numpy.where(x <= 0.0031308, 12.92 * x, 1.055 * numpy.power(x, 1 / 2.4) - 0.055)


def save_png(rgb, path):
    h, w, _ = rgb.shape
    img = bpy.data.images.new("png", w, h, alpha=False, float_buffer=False)
    rgba = numpy.concatenate([rgb, numpy.ones((h, w, 1))], -1)
    img.pixels.foreach_set(rgba.astype(numpy.float32).ravel())
    img.filepath_raw = path
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def compare(ours, theirs, sil, out_dir):
    """IoU of alphas at 0.5; body-region colour statistics; side-by-side PNG."""
    a_ours = ours[..., 3] >= 0.5
    a_bl = sil[..., 3] >= 0.5
    inter = numpy.logical_and(a_ours, a_bl).sum()
    union = numpy.logical_or(a_ours, a_bl).sum()
    res = dict(iou=float(inter / max(union, 1)), ours_px=int(a_ours.sum()), blender_px=int(a_bl.sum()))

    def centroid(m):
        ys, xs = numpy.nonzero(m)
        h = m.shape[0]
        return [float(xs.mean() + 0.5), float(h - (ys.mean() + 0.5))]  # OpenCV pixel coords

    def alpha_centroid(a):  # coverage-weighted: sub-pixel, insensitive to the threshold
        h, w = a.shape
        ys, xs = numpy.mgrid[0:h, 0:w]
        return [float((a * (xs + 0.5)).sum() / a.sum()), float((a * (h - (ys + 0.5))).sum() / a.sum())]

    if a_ours.any() and a_bl.any():
        res["centroid_ours"] = centroid(a_ours)
        res["centroid_blender"] = centroid(a_bl)
        res["alpha_centroid_ours"] = alpha_centroid(ours[..., 3])
        res["alpha_centroid_blender"] = alpha_centroid(sil[..., 3])
        res["alpha_sum"] = [float(ours[..., 3].sum()), float(sil[..., 3].sum())]
        # Diagnostics for a wrong conversion: IoU against flipped Blender masks.
        res["iou_if_blender_flipped_x"] = float(numpy.logical_and(a_ours, a_bl[:, ::-1]).sum() /
                                                max(numpy.logical_or(a_ours, a_bl[:, ::-1]).sum(), 1))
        res["iou_if_blender_flipped_y"] = float(numpy.logical_and(a_ours, a_bl[::-1]).sum() /
                                                max(numpy.logical_or(a_ours, a_bl[::-1]).sum(), 1))
    # Interior of the body in both (no edge pixels): alpha ~ 1 in ours and in Blender.
    body = (ours[..., 3] > 0.999) & (sil[..., 3] > 0.999)
    bg = (ours[..., 3] < 0.001) & (sil[..., 3] < 0.001)
    h, w = body.shape
    xs = numpy.arange(w)[None, :].repeat(h, 0)
    if body.any():
        xm = xs[body].mean()

        def stats(mask):
            return dict(ours=ours[..., :3][mask].mean(0).round(4).tolist(),
                        blender=theirs[..., :3][mask].mean(0).round(4).tolist(),
                        ratio=(theirs[..., :3][mask].mean(0) /
                               numpy.maximum(ours[..., :3][mask].mean(0), 1e-9)).round(3).tolist(),
                        pixels=int(mask.sum()))
        res["body"] = stats(body)
        res["body_left_half"] = stats(body & (xs < xm))
        res["body_right_half"] = stats(body & (xs >= xm))
        res["background"] = stats(bg) if bg.any() else None
    side = numpy.concatenate([srgb(ours[..., :3]), numpy.ones((h, 4, 3)), srgb(theirs[..., :3])], 1)
    path = os.path.join(out_dir, "side_by_side.png")
    save_png(side, path)  # rows bottom-up, as Blender images are
    res["side_by_side"] = path
    diff = numpy.abs(ours[..., :3] - theirs[..., :3]).mean(-1, keepdims=True) * 4.0
    save_png(numpy.repeat(srgb(diff), 3, -1), os.path.join(out_dir, "abs_diff_x4.png"))
    return res


# ------------------------------------------------------------------------------------------

def setup_scene(a):
    """The posed body, camera, lighting and Cycles settings of `a`; returns (scene, camera, tmp)."""
    os.makedirs(a.out, exist_ok=True)
    tmp = os.path.join(a.out, "tmp")
    os.makedirs(tmp, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.import_scene.gltf(filepath=os.path.abspath(a.glb))
    for o in list(scene.objects):
        if o.type in ("CAMERA", "LIGHT"):
            bpy.data.objects.remove(o)
    cam = setup_camera(scene, a.camera, a.width, a.height)
    setup_world_and_sun(scene, a)
    setup_cycles(scene, a)
    if a.material == "matched":
        use_matched_materials()
    log("camera", json.dumps({k: (round(v, 6) if isinstance(v, float) else v) for k, v in cam.items()}))
    return scene, cam, tmp


def cmd_run(a):
    scene, cam, tmp = setup_scene(a)
    probe = StatsProbe(os.path.join(tmp, "blender_stdout.txt"))

    t0 = time.perf_counter()
    warm = blender_render(scene, os.path.join(a.out, "blender_warmup.exr"), probe)
    log(f"Cycles warm-up render: {warm['wall']:.3f} s (first call, incl. kernel/BVH setup)")
    rows = []
    for i in range(a.reps):
        o = run_ours(a.ours_args, os.path.join(a.out, "ours"), a.timeout)
        b = blender_render(scene, os.path.join(a.out, "blender.exr"), probe)
        rows.append(dict(rep=i + 1, ours=o["frame"], ours_process=o["process_wall"], blender=b["wall"],
                         blender_after_sync=b["after_sync"],
                         blender_cycles_clock=b["cycles_clock_after_sync"],
                         blender_sync=b["cycles_clock_before_sampling"]))
        log(f"pair {i + 1}/{a.reps}: ours {o['frame']:.3f} s, Cycles {b['wall']:.3f} s")
    ours = load_rgba(o["exr"], tmp)
    if a.spp < 16:  # a 1-spp alpha is a jittered point sample: use 16 spp for the IoU
        ours[..., 3] = load_rgba(run_ours(a.ours_args, os.path.join(a.out, "ours_16spp"),
                                          a.timeout, 16)["exr"], tmp)[..., 3]

    # Silhouette: same scene with a transparent film, alpha = camera-ray coverage (box 1 px).
    scene.render.film_transparent = True
    scene.cycles.samples = max(16, a.spp)
    sil = blender_render(scene, os.path.join(a.out, "blender_silhouette.exr"), probe)
    scene.render.film_transparent = False
    scene.cycles.samples = a.spp
    cmp = compare(ours, load_rgba(os.path.join(a.out, "blender.exr"), tmp),
                  load_rgba(os.path.join(a.out, "blender_silhouette.exr"), tmp), a.out)

    def med(k):
        v = [r[k] for r in rows if r[k] is not None]
        return statistics.median(v) if v else None

    summary = dict(settings=dict(spp=a.spp, bounces=a.bounces, threads=a.threads, width=a.width,
                                 height=a.height, reps=a.reps, lighting=a.lighting, material=a.material,
                                 persistent_data=a.persistent, map_resolution=a.map_resolution,
                                 blender=bpy.app.version_string),
                   camera=cam, warmup=warm["wall"], rows=rows,
                   median=dict(ours=med("ours"), ours_process=med("ours_process"),
                               blender=med("blender"), blender_after_sync=med("blender_after_sync"),
                               blender_cycles_clock=med("blender_cycles_clock"),
                               blender_sync=med("blender_sync")),
                   compare=cmp, elapsed=time.perf_counter() - t0)
    m = summary["median"]
    m["ratio_blender_over_ours"] = m["blender"] / m["ours"]
    if m["blender_after_sync"]:
        m["ratio_after_sync_over_ours"] = m["blender_after_sync"] / m["ours"]
    # Per-pair ratios are robust to load that drifts over the run (both members see it).
    m["pair_ratio_median"] = statistics.median(r["blender"] / r["ours"] for r in rows)
    if all(r["blender_after_sync"] for r in rows):
        m["pair_ratio_after_sync_median"] = statistics.median(
            r["blender_after_sync"] / r["ours"] for r in rows)
    summary["loadavg_end"] = open("/proc/loadavg").read().split()[:3]
    with open(os.path.join(a.out, "results.json"), "w") as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(a.out, "report.txt"), "w") as f:
        f.write(format_report(summary))
    log("results ->", os.path.join(a.out, "results.json"))


# ------------------------------------------------------------------------------------------
# Equal quality: at equal spp the two renderers need not be equally noisy, so the speed ratio at
# equal settings could hide a noisier image. Each renderer's error is measured against its own
# converged reference (a high-spp render with another seed: the same seed would reuse the first
# samples and hide the error), as a relative RMSE over the body's interior. Monte Carlo error²
# falls as 1 / time, so error² × time is each renderer's cost of a given quality, and
# (error² × time of Cycles) / (error² × time of ours) is how many times longer Cycles takes to
# reach the error ours reaches (the speed ratio at equal quality).

def rel_rmse(img, ref, mask):
    d = (img[..., :3] - ref[..., :3])[mask]
    return float(numpy.sqrt((d * d).mean()) / max(ref[..., :3][mask].mean(), 1e-12))


def cmd_quality(a):
    scene, cam, tmp = setup_scene(a)
    probe = StatsProbe(os.path.join(tmp, "blender_stdout.txt"))
    levels = [int(x) for x in a.levels.split(",")]
    t0 = time.perf_counter()
    blender_render(scene, os.path.join(a.out, "blender_warmup.exr"), probe)
    # References (seed 1); ours first so its alpha gives the body mask.
    ours_ref = run_ours(a.ours_args, os.path.join(a.out, "ours_ref"), a.timeout, a.ref_spp, 1)
    scene.cycles.samples, scene.cycles.seed = a.ref_spp, 1
    cyc_ref = blender_render(scene, os.path.join(a.out, "blender_ref.exr"), probe)
    log(f"references at {a.ref_spp} spp: ours {ours_ref['frame']:.2f} s, Cycles {cyc_ref['wall']:.2f} s")
    ref_o = load_rgba(ours_ref["exr"], tmp)
    ref_c = load_rgba(os.path.join(a.out, "blender_ref.exr"), tmp)
    body = ref_o[..., 3] > 0.999
    frame = numpy.ones(body.shape, bool)
    scene.cycles.seed = 0
    rows = []
    for spp in levels:
        scene.cycles.samples = spp
        t_o, t_c = [], []
        for _ in range(a.reps):
            o = run_ours(a.ours_args, os.path.join(a.out, f"ours_{spp}"), a.timeout, spp, 0)
            b = blender_render(scene, os.path.join(a.out, f"blender_{spp}.exr"), probe)
            t_o.append(o["frame"])
            t_c.append(b["after_sync"] if b["after_sync"] is not None else b["wall"])
        img_o = load_rgba(o["exr"], tmp)
        img_c = load_rgba(os.path.join(a.out, f"blender_{spp}.exr"), tmp)
        r = dict(spp=spp, ours_s=statistics.median(t_o), cycles_s=statistics.median(t_c))
        r["equal_spp_ratio"] = r["cycles_s"] / r["ours_s"]
        for name, m in (("body", body), ("frame", frame)):
            r[f"ours_err_{name}"] = rel_rmse(img_o, ref_o, m)
            r[f"cycles_err_{name}"] = rel_rmse(img_c, ref_c, m)
            # Timing-free: how many times Cycles' variance is ours at equal spp.
            r[f"variance_ratio_{name}"] = r[f"cycles_err_{name}"] ** 2 / max(r[f"ours_err_{name}"] ** 2,
                                                                        1e-30)
            r[f"equal_quality_ratio_{name}"] = r[f"variance_ratio_{name}"] * r["equal_spp_ratio"]
        rows.append(r)
        log(f"{spp} spp: ours {r['ours_s']:.3f} s err {r['ours_err_body']:.4f}, Cycles "
            f"{r['cycles_s']:.3f} s err {r['cycles_err_body']:.4f}, equal quality "
            f"{r['equal_quality_ratio_body']:.2f}x")
    summary = dict(settings=dict(bounces=a.bounces, threads=a.threads, width=a.width, height=a.height,
                                 reps=a.reps, lighting=a.lighting, material=a.material,
                                 map_resolution=a.map_resolution, ref_spp=a.ref_spp,
                                 blender=bpy.app.version_string),
                   camera=cam, body_pixels=int(body.sum()), rows=rows,
                   loadavg_end=open("/proc/loadavg").read().split()[:3],
                   elapsed=time.perf_counter() - t0)
    with open(os.path.join(a.out, "quality.json"), "w") as f:
        json.dump(summary, f, indent=2)
    st = summary["settings"]
    out = [f"{st['width']}x{st['height']}, {st['bounces']} bounce(s), {st['threads']} threads, "
           f"lighting={st['lighting']}, material={st['material']}, Blender {st['blender']}; error = "
           f"relative RMSE against each renderer's own {st['ref_spp']}-spp reference (seed 1), "
           f"body interior ({summary['body_pixels']} px) and whole frame; times: ours frame, "
           f"Cycles after sync, medians of {st['reps']}",
           "",
           "| spp | ours s | Cycles s | equal-spp ratio | ours error body | Cycles error body "
           "| variance ratio body | equal-quality ratio body | ours error frame | Cycles error frame "
           "| equal-quality ratio frame |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['spp']} | {r['ours_s']:.3f} | {r['cycles_s']:.3f} | {r['equal_spp_ratio']:.2f}x "
                   f"| {r['ours_err_body']:.4f} | {r['cycles_err_body']:.4f} "
                   f"| {r['variance_ratio_body']:.2f} | **{r['equal_quality_ratio_body']:.2f}x** "
                   f"| {r['ours_err_frame']:.4f} | {r['cycles_err_frame']:.4f} "
                   f"| {r['equal_quality_ratio_frame']:.2f}x |")
    out += ["", "variance ratio = (Cycles error / ours error)² at equal spp (no timing in it); "
            "equal-quality ratio = variance ratio × equal-spp time ratio = (error² × time of Cycles) / "
            "(error² × time of ours): how many times longer Cycles takes to reach the same relative "
            "error. The times here are medians of 3 single renders per level; the timed pairs of "
            "the main run are the steadier equal-spp ratio, and variance ratio × that ratio the "
            "steadier equal-quality figure.",
            f"load average at the end: {' '.join(summary['loadavg_end'])} ({os.cpu_count()} cores)"]
    with open(os.path.join(a.out, "quality.txt"), "w") as f:
        f.write("\n".join(out) + "\n")
    log("results ->", os.path.join(a.out, "quality.json"))


def fmt(v, spec=".3f"):
    return "-" if v is None else format(v, spec)


def format_report(s):
    st, m, c = s["settings"], s["median"], s["compare"]
    out = [f"{st['width']}x{st['height']}, {st['spp']} spp, {st['bounces']} bounce(s), "
           f"{st['threads']} threads, lighting={st['lighting']}, Blender {st['blender']}"
           f"{', persistent data' if st['persistent_data'] else ''}, "
           f"world map {st['map_resolution'] or 'automatic'}",
           "",
           "| pair | ours frame s | ours process s | Cycles render() s | Cycles after sync s "
           "| Cycles clock sample0->finished s | Cycles sync s |",
           "|---|---|---|---|---|---|---|"]
    for r in s["rows"]:
        out.append(f"| {r['rep']} | {fmt(r['ours'])} | {fmt(r['ours_process'])} | {fmt(r['blender'])} "
                   f"| {fmt(r['blender_after_sync'])} | {fmt(r['blender_cycles_clock'], '.2f')} "
                   f"| {fmt(r['blender_sync'], '.2f')} |")
    mins = {k: min((r[k] for r in s["rows"] if r[k] is not None), default=None)
            for k in ("ours", "ours_process", "blender", "blender_after_sync", "blender_cycles_clock",
                      "blender_sync")}
    out.append(f"| min | {fmt(mins['ours'])} | {fmt(mins['ours_process'])} | {fmt(mins['blender'])} "
               f"| {fmt(mins['blender_after_sync'])} | {fmt(mins['blender_cycles_clock'], '.2f')} "
               f"| {fmt(mins['blender_sync'], '.2f')} |")
    out.append(f"| median | {fmt(m['ours'])} | {fmt(m['ours_process'])} | {fmt(m['blender'])} "
               f"| {fmt(m['blender_after_sync'])} | {fmt(m['blender_cycles_clock'], '.2f')} "
               f"| {fmt(m['blender_sync'], '.2f')} |")
    out += ["",
            f"ratio Cycles/ours: render() wall {fmt(m['ratio_blender_over_ours'], '.2f')}x, "
            f"after sync {fmt(m.get('ratio_after_sync_over_ours'), '.2f')}x  (median of per-pair "
            f"ratios: {fmt(m.get('pair_ratio_median'), '.2f')}x, "
            f"{fmt(m.get('pair_ratio_after_sync_median'), '.2f')}x)",
            f"load average at the end: {' '.join(s['loadavg_end'])} ({os.cpu_count()} cores)",
            f"Cycles warm-up render (not counted): {fmt(s['warmup'])} s",
            f"silhouette IoU (alpha >= 0.5): {c['iou']:.4f}  (ours {c['ours_px']} px, "
            f"Blender {c['blender_px']} px; centroids ours {fmt_pt(c.get('centroid_ours'))}, "
            f"Blender {fmt_pt(c.get('centroid_blender'))}; IoU vs Blender flipped x/y "
            f"{fmt(c.get('iou_if_blender_flipped_x'))}/{fmt(c.get('iou_if_blender_flipped_y'))})"]
    if c.get("alpha_centroid_ours"):
        d = [c["alpha_centroid_blender"][i] - c["alpha_centroid_ours"][i] for i in range(2)]
        out.append(f"coverage-weighted centroid (OpenCV px): ours {fmt_pt(c['alpha_centroid_ours'])}, "
                   f"Blender {fmt_pt(c['alpha_centroid_blender'])}, Blender - ours "
                   f"({d[0]:+.3f}, {d[1]:+.3f}); coverage sum ours {c['alpha_sum'][0]:.1f}, "
                   f"Blender {c['alpha_sum'][1]:.1f}")
    for k in ("body", "body_left_half", "body_right_half", "background"):
        if c.get(k):
            out.append(f"mean linear RGB {k:<15} ours {fmt_v(c[k]['ours'])}  Cycles "
                       f"{fmt_v(c[k]['blender'])}  Cycles/ours {fmt_v(c[k]['ratio'], '.3f')}  "
                       f"({c[k]['pixels']} px)")
    out.append(f"side by side (ours | Cycles, clamp + sRGB): {c['side_by_side']}")
    return "\n".join(out) + "\n"


def fmt_v(v, spec=".4f"):
    return "(" + ", ".join(format(x, spec) for x in v) + ")"


def fmt_pt(p):
    return "-" if p is None else f"({p[0]:.2f}, {p[1]:.2f})"


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="peer_blender.py")
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("env")
    e.add_argument("out")
    e.add_argument("--width", type=int, default=256)
    e.add_argument("--height", type=int, default=128)
    common = argparse.ArgumentParser(add_help=False)
    r = common
    r.add_argument("--glb", required=True)
    r.add_argument("--camera", required=True)
    r.add_argument("--env", required=True)
    r.add_argument("--env-strength", type=float, default=1.0)
    r.add_argument("--lighting", choices=["env", "sun"], default="env")
    r.add_argument("--sun", type=float, default=3.0)
    r.add_argument("--sun-elevation", type=float, default=50.0)
    r.add_argument("--sun-azimuth", type=float, default=30.0)
    r.add_argument("--sun-angle", type=float, default=2.0)
    r.add_argument("--ours-args", required=True, help="file: our render command, one arg a line")
    r.add_argument("--out", required=True)
    r.add_argument("--spp", type=int, default=16)
    r.add_argument("--bounces", type=int, default=1)
    r.add_argument("--threads", type=int, default=2)
    r.add_argument("--width", type=int, default=320)
    r.add_argument("--height", type=int, default=240)
    r.add_argument("--reps", type=int, default=5)
    r.add_argument("--persistent", action="store_true", help="Blender persistent data (keeps BVH)")
    r.add_argument("--timeout", type=float, default=120.0)
    r.add_argument("--material", choices=["principled", "matched"], default="principled")
    r.add_argument("--map-resolution", type=int, default=256, help="Cycles world importance map (0: automatic)")
    sub.add_parser("run", parents=[common])
    q = sub.add_parser("quality", parents=[common])
    q.add_argument("--levels", default="4,16,64", help="spp of the measured images")
    q.add_argument("--ref-spp", type=int, default=1024, help="spp of each renderer's reference")
    z = sub.add_parser("sun-azimuth")
    z.add_argument("camera")
    z.add_argument("--offset", type=float, default=45.0)
    a = p.parse_args(argv)
    if a.cmd == "env":
        write_env(a.out, a.width, a.height)
    elif a.cmd == "sun-azimuth":
        cmd_sun_azimuth(a.camera, a.offset)
    elif a.cmd == "quality":
        cmd_quality(a)
    else:
        cmd_run(a)


try:
    main()
except SystemExit as ex:
    if ex.code not in (None, 0):
        print(ex.code if isinstance(ex.code, str) else f"exit {ex.code}", file=sys.stderr)
        os._exit(1 if not isinstance(ex.code, int) else ex.code)
except Exception:
    import traceback
    traceback.print_exc()
    os._exit(1)
os._exit(0)
