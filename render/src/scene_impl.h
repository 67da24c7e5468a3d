#pragma once
// The scene's internals, shared by scene.cpp (the only file that includes embree3/) and the
// integrator. Embree handles are kept as opaque pointers so that this header needs no vendor
// include.
#include <cstdint>
#include <vector>

#include <farm/render/scene.h>

struct RTCDeviceTy;
struct RTCSceneTy;
struct RTCGeometryTy;

namespace farm::render {

struct MeshData {
  std::vector<std::uint32_t> indices;
  std::vector<Vec2f> uvs;
  std::vector<std::uint16_t> triangle_material;  // always filled (one per triangle)
  std::vector<std::uint8_t> triangle_part;       // always filled
  std::uint32_t vertex_count = 0;
  std::uint32_t instance_id = 0;
  bool foreground = true;
  bool dynamic = true;
  bool shading_normals = true;
  bool has_next = false;
  int time_steps = 1;
  Vec3f* positions[2] = {nullptr, nullptr};  // Embree-allocated vertex buffers per time step
  std::vector<Vec3f> normals[2];
  std::vector<Vec3f> next;
  RTCGeometryTy* geometry = nullptr;
  bool built = false;
};

struct SunData {
  bool on = false;
  Vec3f direction{0.0f, 1.0f, 0.0f};
  float cos_max = 1.0f;  // cos of the angular radius
  float pdf = 0.0f;      // 1 / solid angle of the disc (uniform cone sampling)
  Vec3f radiance{0.0f};  // irradiance / (π sin² radius)
  Vec3f frame_t{1.0f, 0.0f, 0.0f}, frame_b{0.0f, 0.0f, 1.0f};
};

struct Scene::Impl {
  RTCDeviceTy* device = nullptr;
  RTCSceneTy* scene = nullptr;
  std::vector<MeshData> meshes;
  std::vector<Material> materials;
  std::vector<Image> textures;
  std::vector<RectLight> rect_lights;
  Sun sun_desc;
  SunData sun;
  Environment environment = Environment::uniform(Vec3f(0.0f));
  bool has_environment = false;
  SceneStats stats;
  bool committed = false;
  Vec3f lo{0.0f}, hi{0.0f};
  ~Impl();
};

/// Closest hits of up to kPacket rays cast together as one Embree packet (rtcIntersect16), as
/// coherent rays (camera rays of neighbouring samples); hits[i] is what Scene::intersect()
/// returns for ray i. Rays with !valid[i] are not cast (hits[i].hit = false). n ≤ kPacket.
inline constexpr int kPacket = 16;
void intersect_packet(const Scene::Impl& s, int n, const bool* valid, const Vec3f* origin,
                      const Vec3f* direction, const float* time, Hit* hits);

}  // namespace farm::render
