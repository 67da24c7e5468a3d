#pragma once
// Shared by `actionfarm render` and the farm: one clip's scene (body, ground, props, sky or
// environment map, sun, background) rendered frame by frame into a sink, and the labels of a
// frame as JSON.
#include <array>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <farm/camera/camera.h>
#include <farm/pipeline/render_bridge.h>
#include <farm/pipeline/render_command.h>
#include <farm/render/image_io.h>
#include <farm/render/renderer.h>
#include <farm/sim/clip.h>
#include <farm/skin/mesh.h>
#include <farm/skin/retarget.h>

namespace farm::pipeline {

// One rendered frame as the sink sees it. The sink runs while the next frame renders (the scene
// is already posed for that one), so everything that needs this frame's scene is computed before.
struct FrameResult {
  int frame;
  const render::FrameBuffers& buffers;
  const camera::Camera& camera;
  const skin::GroundTruth& truth;
  const std::vector<Visibility>& visibility;
  // COCO visibility of the five face points (truth.coco[0..4]): 0 out of frame, 1 hidden,
  // 2 the camera ray reaches within 3 cm of the point on the surface.
  const std::array<int, 5>& face_visibility;
  double seconds;            // render time of the frame
  std::uint64_t pixel_seed;  // RenderSettings::seed of the frame
};
using FrameSink = std::function<Status(const FrameResult&)>;

struct PreparedInfo {
  std::string environment;
  std::string background;
  float sun_irradiance = 0.0f;
};

// Builds the scene from `a` (lighting, background, ground, props, body colours, blur, lens) for
// `clip` on `mesh` (posed through `map`), renders frames a.first_frame … with `cams` (one per clip
// frame) and hands each to `sink`, in frame order, on one thread at a time. Two stages in a TBB
// pipeline: posing + skinning + rendering of frame k+1 overlap the sink (encoding, labels, files)
// of frame k; two frame buffers. Frame k's pixel seed is hash_mix(a.seed, a.clip_index,
// Stream::kPixels, k).
Status render_prepared(const RenderArgs& a, const sim::Clip& clip, const skin::SkinnedMesh& mesh,
                       const skin::RetargetMap& map, std::span<const camera::Camera> cams,
                       const FrameSink& sink, PreparedInfo* info);

// The camera of a frame as the labels store it: K (3×3, rows), dist (k1, k2, p1, p2, k3), R and t
// (camera_from_world), width, height.
nlohmann::json camera_json(const camera::Camera& c);

// Writes the frame's files next to `stem` (a path without extension): `stem.exr` (all AOVs) when
// `exr`, `stem.png` (tone-mapped) and `stem_part.png` when `png`.
Status write_frame_files(const render::FrameBuffers& fb, const std::string& stem, bool exr,
                         bool png, const std::string& tonemap, double exposure_ev,
                         const render::Metadata& meta);

// One frame's labels: frame, camera, joints_2d, joints_3d_world, joints_3d_camera, visibility.
nlohmann::json frame_labels(const FrameResult& f);

}  // namespace farm::pipeline
