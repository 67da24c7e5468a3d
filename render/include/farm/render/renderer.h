#pragma once
/// \file
/// The integrator and the film: unidirectional path tracing with next-event estimation of the
/// sun, the environment and the rect lights, combined with BSDF sampling by multiple importance
/// sampling (power heuristic), Russian roulette after the third vertex, and the ground-truth
/// AOVs. Every pixel's samples come from an Owen-scrambled Sobol' (0, 2)-sequence addressed by
/// (settings.seed, pixel, sample, dimension), so a pixel's value depends on nothing else: the
/// same bytes for any thread count or tile order, and any pixel can be replayed alone.
#include <cstdint>
#include <span>
#include <vector>

#include <farm/base/result.h>
#include <farm/camera/camera.h>
#include <farm/render/image.h>
#include <farm/render/scene.h>

namespace farm::render {

/// What camera rays that escape the scene see (bounce rays always see the environment).
enum class BackgroundKind : std::uint8_t {
  kEnvironment = 0,  ///< the lighting environment (sky or HDR map), as Blender shows it
  kColor = 1,        ///< a constant linear colour
  kImage = 2,        ///< a backplate image stretched over the frame (linear RGB)
};

struct Background {
  BackgroundKind kind = BackgroundKind::kEnvironment;
  Vec3f color{0.0f};
  const Image* image = nullptr;  ///< kImage: not owned, ≥ 3 channels, must outlive rendering
};

struct RenderSettings {
  int samples_per_pixel = 16;  ///< [1, 65536]
  /// Indirect bounces after the first hit: 0 = direct lighting only (Blender's "Max Bounces"
  /// = 0), 1 = one indirect bounce, … [0, 64].
  int max_bounces = 1;
  std::uint64_t seed = 0;  ///< the frame's pixel-stream seed: hash_mix(corpus, clip, kPixels, f)
  /// Motion blur: the fraction of the shutter interval sampled (ray time uniform in [0, 1]
  /// maps onto the scene's time steps); 0 = off (time 0). Needs meshes with time_steps = 2.
  bool motion_blur = false;
  float aperture_radius_m = 0.0f;  ///< thin lens; 0 = pinhole
  float focus_distance_m = 0.0f;   ///< along the optical axis; > 0 when aperture_radius_m > 0
  /// Per-sample radiance clamp on indirect contributions (fireflies); 0 = off.
  float indirect_clamp = 0.0f;
  Background background;
};

/// Ray counts of one frame (summed in tile order, so deterministic).
struct RenderStats {
  std::uint64_t camera_rays = 0;
  std::uint64_t shadow_rays = 0;
  std::uint64_t bounce_rays = 0;
  std::uint64_t aov_rays = 0;  ///< the un-jittered pixel-centre rays of the AOVs
  [[nodiscard]] std::uint64_t total() const {
    return camera_rays + shadow_rays + bounce_rays + aov_rays;
  }
};

/// The frame's outputs, allocated once by allocate() and reused every frame.
///   rgba     4 ch: linear radiance (the background included, not premultiplied) and A = the
///                  fraction of camera samples whose first hit is foreground geometry
///   depth    1 ch: Z, metres along the optical axis (camera z) of the pixel-centre ray's first
///                  hit; +∞ for the background
///   normal   3 ch: the shading normal at that hit in OpenCV camera coordinates, unit, facing the
///                  camera; 0 for the background
///   part     1 ch: body-part id (0 = background or unlabelled)
///   instance 1 ch: instance id of that hit (0 = background)
///   flow     2 ch: forward optical flow in pixels, next-frame projection of the same surface
///                  point (next_positions, next camera) minus this frame's; for the background,
///                  of the direction at infinity
/// AOVs come from the un-jittered ray through the pixel centre at shutter time 0 (pinhole even
/// with depth of field), so labels are exact for that pixel rather than filtered.
struct FrameBuffers {
  Image rgba, depth, normal, part, instance, flow;
  RenderStats stats;
  /// Sizes every buffer (and the scratch below) for width × height.
  void allocate(int width, int height);
  /// Scratch of RenderJob::run(): the undistorted normalised image coordinates at the pixel
  /// corners ((width + 1) × (height + 1) × 2), and per-tile ray counts.
  std::vector<float> undistort_lut;
  std::vector<RenderStats> tile_stats;
};

/// One frame. validate() checks pointers, the camera (intrinsics), the settings and that the
/// buffers match the camera's resolution; run() (after validate()) renders with TBB over 16 × 16
/// tiles, allocates nothing, and is deterministic. The scene must be committed.
struct RenderJob {
  const Scene* scene = nullptr;
  const camera::Camera* camera = nullptr;
  /// The next frame's camera for the flow AOV; nullptr = the same camera.
  const camera::Camera* next_camera = nullptr;
  const RenderSettings* settings = nullptr;
  FrameBuffers* out = nullptr;
  [[nodiscard]] Status validate() const;
  void run() const;
};

/// The Embree-only baseline: rays like the renderer's (the same camera, the same proportions of
/// camera, shadow and bounce rays as `stats`: jittered camera rays, then from their first hits
/// shadow rays toward the sun and cosine-distributed bounce rays), generated once and stored so
/// that casting them does nothing but Embree queries. At most `max_rays` are kept (a subset of
/// the pixels when the frame has more), so the figure to compare is rays per second.
struct BaselineRays {
  std::vector<Vec3f> origin, direction;
  /// 1: any-hit shadow query, 0: closest hit, 2: a camera ray (closest hit), cast with the
  /// camera rays next to it as one coherent packet of up to 16, as the renderer casts its own.
  std::vector<std::uint8_t> occlusion;
};
BaselineRays make_baseline_rays(const Scene& scene, const camera::Camera& camera,
                                const RenderStats& stats, std::uint64_t seed,
                                std::size_t max_rays = 2'000'000);
/// Casts every ray (TBB over fixed chunks); returns the number of hits (to keep the work live).
std::uint64_t cast_baseline(const Scene& scene, const BaselineRays& rays);

}  // namespace farm::render
