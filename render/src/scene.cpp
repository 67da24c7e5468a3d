#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include <fmt/format.h>

#include <farm/base/check.h>
#include <farm/render/scene.h>

#include "scene_impl.h"

namespace farm::render {
namespace {

RTCDevice dev(RTCDeviceTy* d) { return reinterpret_cast<RTCDevice>(d); }
RTCScene scn(RTCSceneTy* s) { return reinterpret_cast<RTCScene>(s); }
RTCGeometry geo(RTCGeometryTy* g) { return reinterpret_cast<RTCGeometry>(g); }

bool finite3(Vec3f v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

std::string embree_error(RTCDevice d) {
  switch (rtcGetDeviceError(d)) {
    case RTC_ERROR_NONE:
      return "no error";
    case RTC_ERROR_INVALID_ARGUMENT:
      return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION:
      return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY:
      return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU:
      return "unsupported CPU";
    case RTC_ERROR_CANCELLED:
      return "cancelled";
    default:
      return "unknown error";
  }
}

}  // namespace

Scene::Impl::~Impl() {
  for (MeshData& m : meshes)
    if (m.geometry != nullptr) rtcReleaseGeometry(geo(m.geometry));
  if (scene != nullptr) rtcReleaseScene(scn(scene));
  if (device != nullptr) rtcReleaseDevice(dev(device));
}

Scene::Scene(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Scene::Scene(Scene&&) noexcept = default;
Scene& Scene::operator=(Scene&&) noexcept = default;
Scene::~Scene() = default;

Result<Scene> Scene::create(int threads) {
  auto impl = std::make_unique<Impl>();
  std::string config = threads > 0 ? fmt::format("threads={}", threads) : std::string();
  RTCDevice d = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (d == nullptr) return fail("embree", "cannot create a device (rtcNewDevice failed)");
  impl->device = reinterpret_cast<RTCDeviceTy*>(d);
  RTCScene s = rtcNewScene(d);
  if (s == nullptr) return fail("embree", "cannot create a scene: " + embree_error(d));
  // Dynamic: a two-level BVH in which each dynamic mesh is refitted, not rebuilt.
  rtcSetSceneFlags(s, RTC_SCENE_FLAG_DYNAMIC | RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(s, RTC_BUILD_QUALITY_LOW);
  impl->scene = reinterpret_cast<RTCSceneTy*>(s);
  return Scene(std::move(impl));
}

int Scene::add_material(const Material& m) {
  impl_->materials.push_back(m);
  return static_cast<int>(impl_->materials.size()) - 1;
}

int Scene::add_texture(Image linear_rgb) {
  impl_->textures.push_back(std::move(linear_rgb));
  return static_cast<int>(impl_->textures.size()) - 1;
}

Result<int> Scene::add_mesh(const MeshDesc& d, std::string_view context) {
  const std::string ctx(context);
  if (d.indices.empty() || d.indices.size() % 3 != 0)
    return fail(ctx + ".indices",
                fmt::format("{} indices is not a positive multiple of 3", d.indices.size()));
  if (d.vertex_count == 0) return fail(ctx + ".vertex_count", "no vertices");
  const std::size_t tris = d.indices.size() / 3;
  for (std::size_t i = 0; i < d.indices.size(); ++i)
    if (d.indices[i] >= d.vertex_count)
      return fail(ctx + fmt::format(".indices[{}]", i),
                  fmt::format("vertex {} >= vertex count {}", d.indices[i], d.vertex_count));
  if (!d.uvs.empty() && d.uvs.size() != d.vertex_count)
    return fail(ctx + ".uvs", fmt::format("{} uvs for {} vertices", d.uvs.size(), d.vertex_count));
  if (!d.triangle_material.empty() && d.triangle_material.size() != tris)
    return fail(ctx + ".triangle_material",
                fmt::format("{} entries for {} triangles", d.triangle_material.size(), tris));
  if (!d.triangle_part.empty() && d.triangle_part.size() != tris)
    return fail(ctx + ".triangle_part",
                fmt::format("{} entries for {} triangles", d.triangle_part.size(), tris));
  if (d.time_steps != 1 && d.time_steps != 2)
    return fail(ctx + ".time_steps", fmt::format("{} is not 1 or 2", d.time_steps));
  if (d.instance_id == 0) return fail(ctx + ".instance_id", "0 is reserved for the background");
  MeshData m;
  m.indices.assign(d.indices.begin(), d.indices.end());
  m.uvs.assign(d.uvs.begin(), d.uvs.end());
  m.triangle_material =
      d.triangle_material.empty()
          ? std::vector<std::uint16_t>(tris, static_cast<std::uint16_t>(d.material))
          : std::vector<std::uint16_t>(d.triangle_material.begin(), d.triangle_material.end());
  m.triangle_part = d.triangle_part.empty()
                        ? std::vector<std::uint8_t>(tris, d.part)
                        : std::vector<std::uint8_t>(d.triangle_part.begin(), d.triangle_part.end());
  for (std::size_t t = 0; t < tris; ++t) {
    if (m.triangle_part[t] > 15)
      return fail(ctx + fmt::format(".triangle_part[{}]", t),
                  fmt::format("part {} > 15", m.triangle_part[t]));
  }
  m.vertex_count = d.vertex_count;
  m.instance_id = d.instance_id;
  m.foreground = d.foreground;
  m.dynamic = d.dynamic;
  m.shading_normals = d.shading_normals;
  m.time_steps = d.time_steps;
  RTCDevice device = dev(impl_->device);
  RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (g == nullptr) return fail(ctx, "embree: cannot create geometry: " + embree_error(device));
  m.geometry = reinterpret_cast<RTCGeometryTy*>(g);
  rtcSetGeometryTimeStepCount(g, static_cast<unsigned>(d.time_steps));
  rtcSetGeometryBuildQuality(g, d.dynamic ? RTC_BUILD_QUALITY_REFIT : RTC_BUILD_QUALITY_HIGH);
  for (int step = 0; step < d.time_steps; ++step) {
    void* p = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, static_cast<unsigned>(step),
                                      RTC_FORMAT_FLOAT3, sizeof(Vec3f), d.vertex_count);
    if (p == nullptr) return fail(ctx, "embree: cannot allocate vertices: " + embree_error(device));
    m.positions[step] = static_cast<Vec3f*>(p);
    std::fill_n(m.positions[step], d.vertex_count, Vec3f(0.0f));
    if (d.shading_normals) m.normals[step].assign(d.vertex_count, Vec3f(0.0f, 1.0f, 0.0f));
  }
  void* ib = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                     3 * sizeof(std::uint32_t), tris);
  if (ib == nullptr) return fail(ctx, "embree: cannot allocate indices: " + embree_error(device));
  std::memcpy(ib, m.indices.data(), m.indices.size() * sizeof(std::uint32_t));
  m.next.assign(d.vertex_count, Vec3f(0.0f));
  const auto id = static_cast<unsigned>(impl_->meshes.size());
  rtcAttachGeometryByID(scn(impl_->scene), g, id);
  impl_->meshes.push_back(std::move(m));
  return static_cast<int>(id);
}

Result<int> Scene::add_ground_plane(float y_m, float half_size_m, Vec2f centre_xz, int material) {
  if (!(half_size_m > 0.0f) || !std::isfinite(half_size_m))
    return fail("ground.half_size_m", fmt::format("{} must be > 0", half_size_m));
  const std::uint32_t idx[6] = {0, 2, 1, 0, 3, 2};  // counter-clockwise seen from +Y
  const Vec2f uv[4] = {{-half_size_m, -half_size_m},
                       {half_size_m, -half_size_m},
                       {half_size_m, half_size_m},
                       {-half_size_m, half_size_m}};
  MeshDesc d;
  d.indices = idx;
  d.vertex_count = 4;
  d.uvs = uv;
  d.material = material;
  d.instance_id = 0xFFFFFFFFu;  // replaced below: the ground is background (instance 0)
  d.foreground = false;
  d.dynamic = false;
  d.shading_normals = false;
  Result<int> id = add_mesh(d, "ground");
  if (!id.ok()) return id;
  MeshData& m = impl_->meshes[*id];
  m.instance_id = 0;
  for (int i = 0; i < 4; ++i)
    m.positions[0][i] = Vec3f(centre_xz.x + uv[i].x, y_m, centre_xz.y + uv[i].y);
  return id;
}

int Scene::add_rect_light(const RectLight& light) {
  Material em;
  em.base_color = Vec3f(0.0f);
  em.emission = light.radiance;
  int mat = add_material(em);
  const std::uint32_t idx[6] = {0, 1, 2, 0, 2, 3};
  MeshDesc d;
  d.indices = idx;
  d.vertex_count = 4;
  d.material = mat;
  d.instance_id = 0xFFFFFFFFu;
  d.foreground = false;
  d.dynamic = false;
  d.shading_normals = false;
  Result<int> id = add_mesh(d, "rect_light");
  FARM_CHECK(id.ok(), id.error().what());
  MeshData& m = impl_->meshes[*id];
  m.instance_id = 0;
  m.positions[0][0] = light.corner;
  m.positions[0][1] = light.corner + light.edge_u;
  m.positions[0][2] = light.corner + light.edge_u + light.edge_v;
  m.positions[0][3] = light.corner + light.edge_v;
  impl_->rect_lights.push_back(light);
  return static_cast<int>(impl_->rect_lights.size()) - 1;
}

void Scene::set_sun(const Sun& sun) { impl_->sun_desc = sun; }

void Scene::set_environment(Environment env) {
  impl_->environment = std::move(env);
  impl_->has_environment = true;
}

std::span<Vec3f> Scene::positions(int mesh, int step) {
  MeshData& m = impl_->meshes.at(mesh);
  FARM_CHECK(step >= 0 && step < m.time_steps, fmt::format("time step {}", step));
  return {m.positions[step], m.vertex_count};
}

std::span<Vec3f> Scene::normals(int mesh, int step) {
  MeshData& m = impl_->meshes.at(mesh);
  FARM_CHECK(step >= 0 && step < m.time_steps, fmt::format("time step {}", step));
  return m.normals[step];
}

std::span<Vec3f> Scene::next_positions(int mesh) { return impl_->meshes.at(mesh).next; }

void Scene::set_has_next_positions(int mesh, bool has) { impl_->meshes.at(mesh).has_next = has; }

Status Scene::commit() {
  Impl& s = *impl_;
  for (std::size_t i = 0; i < s.materials.size(); ++i) {
    const Material& m = s.materials[i];
    const std::string ctx = fmt::format("materials[{}]", i);
    if (!finite3(m.base_color) || glm::any(glm::lessThan(m.base_color, Vec3f(0.0f))) ||
        glm::any(glm::greaterThan(m.base_color, Vec3f(1.0f))))
      return fail(ctx + ".base_color", fmt::format("({}, {}, {}) is outside [0, 1]", m.base_color.x,
                                                   m.base_color.y, m.base_color.z));
    if (!(m.roughness >= 0.0f && m.roughness <= 1.0f))
      return fail(ctx + ".roughness", fmt::format("{} is outside [0, 1]", m.roughness));
    if (!(m.specular >= 0.0f && m.specular <= 1.0f))
      return fail(ctx + ".specular", fmt::format("{} is outside [0, 1]", m.specular));
    if (!(m.metallic >= 0.0f && m.metallic <= 1.0f))
      return fail(ctx + ".metallic", fmt::format("{} is outside [0, 1]", m.metallic));
    if (!finite3(m.emission) || glm::any(glm::lessThan(m.emission, Vec3f(0.0f))))
      return fail(ctx + ".emission", "must be finite and >= 0");
    if (m.texture >= static_cast<int>(s.textures.size()))
      return fail(ctx + ".texture", fmt::format("texture {} does not exist", m.texture));
    if (m.texture >= 0 && (s.textures[m.texture].channels < 3 || s.textures[m.texture].empty()))
      return fail(ctx + ".texture", "a texture needs >= 3 channels and pixels");
  }
  // The sun.
  const Sun& sun = s.sun_desc;
  s.sun = SunData{};
  if (glm::any(glm::greaterThan(sun.irradiance, Vec3f(0.0f)))) {
    if (!finite3(sun.irradiance) || glm::any(glm::lessThan(sun.irradiance, Vec3f(0.0f))))
      return fail("sun.irradiance", "must be finite and >= 0");
    if (!(sun.angular_diameter_deg > 0.0f && sun.angular_diameter_deg <= 30.0f))
      return fail("sun.angular_diameter_deg",
                  fmt::format("{} is outside (0, 30]", sun.angular_diameter_deg));
    const float len = glm::length(sun.direction);
    if (!(len > 0.5f && len < 2.0f))
      return fail("sun.direction", fmt::format("length {} is not ~1", len));
    const float radius = static_cast<float>(deg_to_rad(sun.angular_diameter_deg) / 2.0);
    s.sun.on = true;
    s.sun.direction = sun.direction / len;
    s.sun.cos_max = std::cos(radius);
    const float solid_angle = 2.0f * static_cast<float>(kPi) * (1.0f - s.sun.cos_max);
    s.sun.pdf = 1.0f / solid_angle;
    const float sin_r = std::sin(radius);
    s.sun.radiance = sun.irradiance / (static_cast<float>(kPi) * sin_r * sin_r);
    const Vec3f n = s.sun.direction;
    const Vec3f a = std::abs(n.x) > 0.9f ? Vec3f(0, 1, 0) : Vec3f(1, 0, 0);
    s.sun.frame_t = glm::normalize(glm::cross(a, n));
    s.sun.frame_b = glm::cross(n, s.sun.frame_t);
  }
  // Geometry: refit what changed, first build otherwise.
  RTCScene scene = scn(s.scene);
  bool first = !s.committed;
  s.lo = Vec3f(std::numeric_limits<float>::max());
  s.hi = Vec3f(-std::numeric_limits<float>::max());
  for (std::size_t i = 0; i < s.meshes.size(); ++i) {
    MeshData& m = s.meshes[i];
    for (int step = 0; step < m.time_steps; ++step) {
      for (std::uint32_t v = 0; v < m.vertex_count; ++v) {
        if (!finite3(m.positions[step][v]))
          return fail(fmt::format("meshes[{}].positions[{}]", i, v),
                      fmt::format("vertex at time step {} is not finite", step));
        if (step == 0) {
          s.lo = glm::min(s.lo, m.positions[0][v]);
          s.hi = glm::max(s.hi, m.positions[0][v]);
        }
      }
    }
    if (!m.has_next) std::copy_n(m.positions[0], m.vertex_count, m.next.begin());
    if (m.built && !m.dynamic) continue;
    RTCGeometry g = geo(m.geometry);
    for (int step = 0; step < m.time_steps; ++step)
      rtcUpdateGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, static_cast<unsigned>(step));
    rtcCommitGeometry(g);
    if (m.built) {
      ++s.stats.refits;
    } else {
      first = true;
    }
    m.built = true;
  }
  rtcCommitScene(scene);
  if (first) ++s.stats.rebuilds;
  RTCDevice d = dev(s.device);
  if (rtcGetDeviceError(d) != RTC_ERROR_NONE)
    return fail("embree", "scene commit failed: " + embree_error(d));
  s.committed = true;
  return Ok{};
}

Hit Scene::intersect(Vec3f origin, Vec3f direction, float t_min, float t_max, float time) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = origin.x;
  rh.ray.org_y = origin.y;
  rh.ray.org_z = origin.z;
  rh.ray.dir_x = direction.x;
  rh.ray.dir_y = direction.y;
  rh.ray.dir_z = direction.z;
  rh.ray.tnear = t_min;
  rh.ray.tfar = t_max;
  rh.ray.time = time;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scn(impl_->scene), &ctx, &rh);
  Hit h;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return h;
  const MeshData& m = impl_->meshes[rh.hit.geomID];
  h.hit = true;
  h.distance = rh.ray.tfar;
  h.mesh = static_cast<int>(rh.hit.geomID);
  h.triangle = rh.hit.primID;
  h.u = rh.hit.u;
  h.v = rh.hit.v;
  h.ng = Vec3f(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);
  h.instance_id = m.instance_id;
  h.part = m.triangle_part[rh.hit.primID];
  return h;
}

bool Scene::occluded(Vec3f origin, Vec3f direction, float t_min, float t_max, float time) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay r;
  r.org_x = origin.x;
  r.org_y = origin.y;
  r.org_z = origin.z;
  r.dir_x = direction.x;
  r.dir_y = direction.y;
  r.dir_z = direction.z;
  r.tnear = t_min;
  r.tfar = t_max;
  r.time = time;
  r.mask = 0xFFFFFFFFu;
  r.id = 0;
  r.flags = 0;
  rtcOccluded1(scn(impl_->scene), &ctx, &r);
  return r.tfar < 0.0f;  // Embree sets tfar to -inf on a hit
}

void intersect_packet(const Scene::Impl& s, int n, const bool* valid, const Vec3f* origin,
                      const Vec3f* direction, const float* time, Hit* hits) {
  FARM_CHECK(n >= 0 && n <= kPacket, fmt::format("packet of {} rays", n));
  static_assert(kPacket == 16);
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(64) RTCRayHit16 rh;
  alignas(64) int lanes[16];
  for (int i = 0; i < 16; ++i) {
    const bool on = i < n && valid[i];
    lanes[i] = on ? -1 : 0;
    const Vec3f o = on ? origin[i] : Vec3f(0.0f);
    const Vec3f d = on ? direction[i] : Vec3f(0.0f, 0.0f, 1.0f);
    rh.ray.org_x[i] = o.x;
    rh.ray.org_y[i] = o.y;
    rh.ray.org_z[i] = o.z;
    rh.ray.dir_x[i] = d.x;
    rh.ray.dir_y[i] = d.y;
    rh.ray.dir_z[i] = d.z;
    rh.ray.tnear[i] = 0.0f;
    rh.ray.tfar[i] = std::numeric_limits<float>::infinity();
    rh.ray.time[i] = on ? time[i] : 0.0f;
    rh.ray.mask[i] = 0xFFFFFFFFu;
    rh.ray.id[i] = static_cast<unsigned>(i);
    rh.ray.flags[i] = 0;
    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }
  rtcIntersect16(lanes, scn(s.scene), &ctx, &rh);
  for (int i = 0; i < n; ++i) {
    Hit& h = hits[i];
    h = Hit{};
    if (!valid[i] || rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) continue;
    const MeshData& m = s.meshes[rh.hit.geomID[i]];
    h.hit = true;
    h.distance = rh.ray.tfar[i];
    h.mesh = static_cast<int>(rh.hit.geomID[i]);
    h.triangle = rh.hit.primID[i];
    h.u = rh.hit.u[i];
    h.v = rh.hit.v[i];
    h.ng = Vec3f(rh.hit.Ng_x[i], rh.hit.Ng_y[i], rh.hit.Ng_z[i]);
    h.instance_id = m.instance_id;
    h.part = m.triangle_part[rh.hit.primID[i]];
  }
}

int Scene::mesh_count() const { return static_cast<int>(impl_->meshes.size()); }
SceneStats Scene::stats() const { return impl_->stats; }
void Scene::bounds(Vec3f& lo, Vec3f& hi) const {
  lo = impl_->lo;
  hi = impl_->hi;
}

}  // namespace farm::render
