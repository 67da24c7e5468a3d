#include <farm/render/renderer.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <farm/base/check.h>
#include <farm/base/rng.h>

#include "fast_math.h"
#include "lanes.h"
#include "sampler.h"
#include "scene_impl.h"

namespace farm::render {
namespace {

constexpr int kTile = 16;
constexpr float kPiF = static_cast<float>(kPi);
constexpr float kInf = std::numeric_limits<float>::infinity();

float luminance(Vec3f c) { return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z; }
float max3(Vec3f c) { return std::max(c.x, std::max(c.y, c.z)); }

// An orthonormal basis around unit n (Duff et al. 2017, branchless).
void basis(Vec3f n, Vec3f& t, Vec3f& b) {
  const float sign = std::copysign(1.0f, n.z);
  const float a = -1.0f / (sign + n.z);
  const float c = n.x * n.y * a;
  t = Vec3f(1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x);
  b = Vec3f(c, sign + n.y * n.y * a, -n.y);
}

// Offset a ray origin off the surface along the geometric normal, scaled with the coordinates.
Vec3f offset(Vec3f p, Vec3f ng_toward) {
  const float scale = 1e-4f * std::max(1.0f, max3(glm::abs(p)));
  return p + ng_toward * scale;
}

float power_heuristic(float a, float b) {
  const float a2 = a * a, b2 = b * b;
  return a2 + b2 > 0.0f ? a2 / (a2 + b2) : 0.0f;
}

Vec3f bilinear(const Image& img, float u, float v, bool wrap) {
  const float x = u * static_cast<float>(img.width) - 0.5f;
  const float y = v * static_cast<float>(img.height) - 0.5f;
  const int ix0 = fast::floor_int(x), iy0 = fast::floor_int(y);
  const float tx = x - static_cast<float>(ix0), ty = y - static_cast<float>(iy0);
  // One modulo a coordinate: the second texel is the first's neighbour.
  auto wrapped = [](int i, int n) {
    const int r = i % n;
    return r < 0 ? r + n : r;
  };
  int x0, x1, y0, y1;
  if (wrap) {
    x0 = wrapped(ix0, img.width);
    x1 = x0 + 1 == img.width ? 0 : x0 + 1;
    y0 = wrapped(iy0, img.height);
    y1 = y0 + 1 == img.height ? 0 : y0 + 1;
  } else {
    x0 = std::clamp(ix0, 0, img.width - 1);
    x1 = std::clamp(ix0 + 1, 0, img.width - 1);
    y0 = std::clamp(iy0, 0, img.height - 1);
    y1 = std::clamp(iy0 + 1, 0, img.height - 1);
  }
  auto px = [&](int xx, int yy) {
    const float* p = &img.pixels[img.index(xx, yy)];
    return Vec3f(p[0], p[1], p[2]);
  };
  return (px(x0, y0) * (1 - tx) + px(x1, y0) * tx) * (1 - ty) +
         (px(x0, y1) * (1 - tx) + px(x1, y1) * tx) * ty;
}

// ---- BSDF: glTF metallic-roughness (Lambert + GGX, height-correlated Smith, Schlick) --------

struct Bsdf {
  Vec3f n, t, b;  // shading frame
  Vec3f diffuse;  // (1 − metallic) · base
  Vec3f f0;
  float grazing;  // Fresnel rise toward grazing, mix(specular, 1, metallic)
  float alpha;
  float p_spec;  // probability of sampling the specular lobe
  // Terms of bsdf_eval() that depend on the outgoing direction only, computed once per vertex
  // by set_wo() with the same operations bsdf_eval() would repeat for every light and the BSDF
  // sample.
  Vec3f wo{0.0f};          // local outgoing direction
  float a2 = 0.0f;         // alpha²
  float g1_wo = 0.0f;      // smith_g1(wo.z, a2)
  float v_wo = 0.0f;       // sqrt(wo.z² (1 − a2) + a2), the wo factor of the Smith visibility
  float four_wo_z = 1.0f;  // 4 wo.z
};

Vec3f to_local(const Bsdf& s, Vec3f w) {
  return {glm::dot(w, s.t), glm::dot(w, s.b), glm::dot(w, s.n)};
}
Vec3f to_world(const Bsdf& s, Vec3f l) { return s.t * l.x + s.b * l.y + s.n * l.z; }

// std::max(x, 0) and std::clamp(x, 0, 1), lane-wise with the same NaN behaviour.
template <class F>
F max0(F x) {
  return x < F{} ? F{} : x;
}
template <class F>
F clamp01(F x) {
  const F one = F{} + 1.0f;
  return x < F{} ? F{} : (one < x ? one : x);
}

// Schlick's rise of the Fresnel term toward 1 at grazing, grazing · (1 − cos)⁵; `grazing` is 0
// for a pure Lambertian. For F = float or F4 (lanes.h).
template <class F>
F schlick_rise(F cos_t, float grazing) {
  const F m = clamp01(1.0f - cos_t);
  const F m2 = m * m;
  return grazing * m2 * m2 * m;
}

// Schlick's Fresnel.
Vec3f schlick(Vec3f f0, float cos_t, float grazing) {
  return f0 + (Vec3f(1.0f) - f0) * schlick_rise(cos_t, grazing);
}

float smith_g1(float nv, float a2) {
  return 2.0f * nv / (nv + std::sqrt(a2 + (1.0f - a2) * nv * nv));
}

Bsdf make_bsdf(Vec3f ns, Vec3f base, const Material& m, float nv) {
  const float roughness = m.roughness, metallic = m.metallic;
  Bsdf s;
  s.n = ns;
  basis(ns, s.t, s.b);
  s.diffuse = base * (1.0f - metallic);
  s.f0 = glm::mix(Vec3f(0.04f * m.specular), base, metallic);
  s.grazing = metallic + (1.0f - metallic) * m.specular;
  const float r = std::max(roughness, 0.03f);
  s.alpha = r * r;
  const float fs = luminance(schlick(s.f0, nv, s.grazing));
  const float fd = luminance(s.diffuse) * (1.0f - fs);
  s.p_spec = fs + fd > 0.0f ? std::clamp(fs / (fs + fd), 0.05f, 0.95f) : 0.5f;
  if (fs == 0.0f) s.p_spec = 0.0f;  // no specular lobe at all
  s.a2 = s.alpha * s.alpha;
  return s;
}

void set_wo(Bsdf& s, Vec3f wo) {
  s.wo = wo;
  if (wo.z <= 0.0f) return;  // bsdf_eval() and bsdf_sample() return before reading the rest
  s.g1_wo = smith_g1(wo.z, s.a2);
  s.v_wo = std::sqrt(wo.z * wo.z * (1.0f - s.a2) + s.a2);
  s.four_wo_z = 4.0f * wo.z;
}

constexpr float kInvPiF = 1.0f / kPiF;

// f · cos and the sampling density of wi = (wx, wy, wz) given s.wo, for wi.z > 0 < wo.z: the one
// GGX + Lambert evaluation, for F = float (bsdf_eval()) and F = F4 (bsdf_eval_lanes()); each lane
// rounds as a lone float would, so the two agree bit for bit.
template <class F>
void bsdf_eval_core(const Bsdf& s, F wx, F wy, F wz, F (&f_cos)[3], F& pdf) {
  const Vec3f wo = s.wo;
  const float a2 = s.a2;
  const F vx = wo.x + wx, vy = wo.y + wy, vz = wo.z + wz;
  const F inv_len = 1.0f / sqrt_lanes(vx * vx + vy * vy + vz * vz);
  const F hx = vx * inv_len, hy = vy * inv_len, hz = vz * inv_len;
  const F vh = max0(wo.x * hx + wo.y * hy + wo.z * hz);
  // Schlick's Fresnel; GGX D = a2 / (π dd²); height-correlated Smith visibility
  // V = G2 / (4 NL NV) = 0.5 / (NL · v_wo + NV · √(NL² (1 − a2) + a2)).
  const F rise = schlick_rise(vh, s.grazing);
  const F dd = hz * hz * (a2 - 1.0f) + 1.0f;
  const F d = a2 / (kPiF * dd * dd);
  const F gl = wo.z * sqrt_lanes(wz * wz * (1.0f - a2) + a2);
  const F v = 0.5f / (wz * s.v_wo + gl);
  const F dv = d * v;
  for (int c = 0; c < 3; ++c) {
    const F f = s.f0[c] + (1.0f - s.f0[c]) * rise;
    const F spec = f * dv;
    const F diff = (1.0f - f) * s.diffuse[c] * kInvPiF;
    f_cos[c] = (spec + diff) * wz;
  }
  const F pdf_spec = s.g1_wo * d / s.four_wo_z;
  const F pdf_diff = wz / kPiF;
  pdf = s.p_spec * pdf_spec + (1.0f - s.p_spec) * pdf_diff;
}

// f · cos and the sampling density (solid angle) of wi given s.wo (local, z = normal).
void bsdf_eval(const Bsdf& s, Vec3f wi, Vec3f& f_cos, float& pdf) {
  f_cos = Vec3f(0.0f);
  pdf = 0.0f;
  if (s.wo.z <= 0.0f || wi.z <= 0.0f) return;
  float f[3];
  bsdf_eval_core(s, wi.x, wi.y, wi.z, f, pdf);
  f_cos = Vec3f(f[0], f[1], f[2]);
}

// bsdf_eval() of four directions at once (the lights' samples and the BSDF's own), bit for bit.
void bsdf_eval_lanes(const Bsdf& s, const Vec3f (&wi)[4], Vec3f (&f_cos)[4], float (&pdf)[4]) {
  const F4 wx{wi[0].x, wi[1].x, wi[2].x, wi[3].x};
  const F4 wy{wi[0].y, wi[1].y, wi[2].y, wi[3].y};
  const F4 wz{wi[0].z, wi[1].z, wi[2].z, wi[3].z};
  F4 f[3], p;
  bsdf_eval_core(s, wx, wy, wz, f, p);
  for (int k = 0; k < 4; ++k) {
    const bool zero = s.wo.z <= 0.0f || wi[k].z <= 0.0f;
    f_cos[k] = zero ? Vec3f(0.0f) : Vec3f(f[0][k], f[1][k], f[2][k]);
    pdf[k] = zero ? 0.0f : p[k];
  }
}

// Samples wi; false if the sample is below the surface. The lobe is chosen by u.x, which is then
// rescaled to [0, 1) within the chosen lobe's share: each lobe's samples keep the 2D
// stratification of the pixel's (u.x, u.y) net. (A separate lobe dimension would hand each lobe
// a random subset of the net's points, and its directions would converge at the plain Monte
// Carlo rate.)
bool bsdf_sample(const Bsdf& s, Vec3f wo, Vec2f u, Vec3f& wi) {
  if (wo.z <= 0.0f) return false;
  const bool specular = u.x < s.p_spec;
  u.x = specular ? u.x / s.p_spec : (u.x - s.p_spec) / (1.0f - s.p_spec);
  u.x = std::min(u.x, 0x1.fffffep-1f);  // rounding can reach 1
  if (specular) {
    // Visible-normal sampling (Heitz 2018).
    const float a = s.alpha;
    const Vec3f vh = glm::normalize(Vec3f(a * wo.x, a * wo.y, wo.z));
    const float lensq = vh.x * vh.x + vh.y * vh.y;
    const Vec3f t1 = lensq > 0.0f ? Vec3f(-vh.y, vh.x, 0.0f) / std::sqrt(lensq) : Vec3f(1, 0, 0);
    const Vec3f t2 = glm::cross(vh, t1);
    const float r = std::sqrt(u.x);
    float sin_phi, cos_phi;
    fast::sincos_turns(u.y, sin_phi, cos_phi);
    const float p1 = r * cos_phi;
    float p2 = r * sin_phi;
    const float sh = 0.5f * (1.0f + vh.z);
    p2 = (1.0f - sh) * std::sqrt(std::max(0.0f, 1.0f - p1 * p1)) + sh * p2;
    const Vec3f nh = t1 * p1 + t2 * p2 + vh * std::sqrt(std::max(0.0f, 1.0f - p1 * p1 - p2 * p2));
    const Vec3f m = glm::normalize(Vec3f(a * nh.x, a * nh.y, std::max(1e-6f, nh.z)));
    wi = 2.0f * glm::dot(wo, m) * m - wo;
  } else {
    const float r = std::sqrt(u.x);
    float sin_phi, cos_phi;
    fast::sincos_turns(u.y, sin_phi, cos_phi);
    wi = Vec3f(r * cos_phi, r * sin_phi, std::sqrt(std::max(0.0f, 1.0f - u.x)));
  }
  return wi.z > 0.0f;
}

// ---- Shading points ---------------------------------------------------------------------------

struct Surface {
  Vec3f p;   // hit position
  Vec3f ng;  // unit geometric normal, facing the incoming ray
  Vec3f ns;  // unit shading normal, same hemisphere as ng
  const Material* material;
  Vec3f base;  // base colour × texture
  bool front;  // the ray hit the side ng (as wound) points to
  const MeshData* mesh;
};

Surface shade_point(const Scene::Impl& s, const Hit& h, Vec3f org, Vec3f dir, float time) {
  Surface out;
  const MeshData& m = s.meshes[h.mesh];
  out.mesh = &m;
  const std::uint32_t* tri = &m.indices[3 * h.triangle];
  const float b0 = 1.0f - h.u - h.v, b1 = h.u, b2 = h.v;
  out.p = org + dir * h.distance;
  Vec3f ng = glm::normalize(h.ng);
  out.front = glm::dot(ng, dir) < 0.0f;
  if (!out.front) ng = -ng;
  out.ng = ng;
  Vec3f ns = ng;
  if (m.shading_normals) {
    Vec3f n0 = m.normals[0][tri[0]] * b0 + m.normals[0][tri[1]] * b1 + m.normals[0][tri[2]] * b2;
    if (m.time_steps == 2 && time > 0.0f) {
      const Vec3f n1 =
          m.normals[1][tri[0]] * b0 + m.normals[1][tri[1]] * b1 + m.normals[1][tri[2]] * b2;
      n0 = glm::mix(n0, n1, time);
    }
    const float len = glm::length(n0);
    if (len > 1e-12f) {
      ns = n0 / len;
      if (glm::dot(ns, ng) < 0.0f) ns = -ns;
    }
  }
  out.ns = ns;
  out.material = &s.materials[m.triangle_material[h.triangle]];
  out.base = out.material->base_color;
  if (out.material->texture >= 0 && !m.uvs.empty()) {
    const Vec2f uv = m.uvs[tri[0]] * b0 + m.uvs[tri[1]] * b1 + m.uvs[tri[2]] * b2;
    const float k = out.material->uv_scale;
    out.base *= bilinear(s.textures[out.material->texture], uv.x * k, uv.y * k, true);
  }
  return out;
}

// Uniform direction in the sun's cone.
Vec3f sample_sun(const SunData& sun, Vec2f u) {
  const float cos_t = 1.0f - u.x * (1.0f - sun.cos_max);
  const float sin_t = std::sqrt(std::max(0.0f, 1.0f - cos_t * cos_t));
  float sin_phi, cos_phi;
  fast::sincos_turns(u.y, sin_phi, cos_phi);
  return glm::normalize(sun.frame_t * (sin_t * cos_phi) + sun.frame_b * (sin_t * sin_phi) +
                        sun.direction * cos_t);
}

struct PixelContext {
  const Scene::Impl* scene;
  const Scene* scene_api;
  const RenderSettings* settings;
  RenderStats* stats;
};

// Radiance along a camera ray (org, dir) after its first hit `h`, times `throughput` = 1.
Vec3f trace(const PixelContext& c, Sampler& smp, Vec3f org, Vec3f dir, float time, Hit h) {
  const Scene::Impl& s = *c.scene;
  const RenderSettings& st = *c.settings;
  Vec3f radiance(0.0f), beta(1.0f);
  float prev_bsdf_pdf = 0.0f;  // density of the BSDF sample that led here (0: camera ray)
  for (int depth = 0;; ++depth) {
    if (!h.hit) {
      // Escaped: the environment and the sun, weighted against their light sampling.
      if (depth > 0) {
        Vec3f le(0.0f);
        if (s.has_environment) {
          float pdf_env = 0.0f;
          const Vec3f e = s.environment.eval_pdf(dir, pdf_env);
          le += e * power_heuristic(prev_bsdf_pdf, pdf_env);
        }
        if (s.sun.on && glm::dot(dir, s.sun.direction) >= s.sun.cos_max)
          le += s.sun.radiance * power_heuristic(prev_bsdf_pdf, s.sun.pdf);
        Vec3f add = beta * le;
        if (st.indirect_clamp > 0.0f && depth > 1 && max3(add) > st.indirect_clamp)
          add *= st.indirect_clamp / max3(add);
        radiance += add;
      }
      break;
    }
    const Surface sp = shade_point(s, h, org, dir, time);
    const Material& mat = *sp.material;
    // Emission (rect lights), one-sided.
    if (sp.front && max3(mat.emission) > 0.0f) {
      float w = 1.0f;
      if (depth > 0) {
        const Vec3f e0 = sp.mesh->positions[0][sp.mesh->indices[0]];
        const Vec3f e1 = sp.mesh->positions[0][sp.mesh->indices[1]];
        const Vec3f e2 = sp.mesh->positions[0][sp.mesh->indices[2]];
        const Vec3f cr = glm::cross(e1 - e0, e2 - e0);
        const float area = glm::length(cr);
        const float cos_l = std::abs(glm::dot(sp.ng, dir));
        const float pdf_light = h.distance * h.distance / std::max(area * cos_l, 1e-12f);
        w = power_heuristic(prev_bsdf_pdf, pdf_light);
      }
      radiance += beta * mat.emission * w;
    }
    if (max3(mat.emission) > 0.0f && max3(sp.base) == 0.0f) break;  // a pure emitter
    const Vec3f wo_w = -dir;
    const float nv = glm::dot(sp.ns, wo_w);
    Bsdf bsdf = make_bsdf(sp.ns, sp.base, mat, std::max(nv, 1e-4f));
    const Vec3f wo = to_local(bsdf, wo_w);
    set_wo(bsdf, wo);
    const Vec3f p_off = offset(sp.p, sp.ng);
    // At the last vertex no BSDF ray follows, so light sampling carries the whole direct light
    // (weight 1); before it, light and BSDF sampling share it by the power heuristic.
    const bool last = depth >= st.max_bounces;
    auto mis = [last](float p_light, float p_bsdf) {
      return last ? 1.0f : power_heuristic(p_light, p_bsdf);
    };
    // The vertex's draws, in their fixed order: sun, sky, one per rect light, then the BSDF
    // sample (lobe and direction from one pair) and Russian roulette. The rect lights read theirs
    // from a copy of the sampler, so that the BSDF sample can be drawn before them.
    const Vec2f u_sun = smp.next2();
    const Vec2f u_env = smp.next2();
    Sampler rect_smp = smp;
    smp.skip(s.rect_lights.size());
    const Vec2f u_dir = smp.next2();
    const float u_rr = smp.next1();
    // The directions of the sun's and the sky's samples and of the BSDF's own (if a bounce
    // follows), evaluated together: lanes 0, 1, 2 (z = 0 marks an unused lane).
    Vec3f lanes_wi[4] = {};
    Vec3f sun_wi(0.0f), wi(0.0f), wi_w(0.0f);
    EnvSample es;
    bool sun_ok = false, env_ok = false, bsdf_ok = false;
    if (s.sun.on) {
      sun_wi = sample_sun(s.sun, u_sun);
      sun_ok = glm::dot(sun_wi, sp.ng) > 0.0f;
      if (sun_ok) lanes_wi[0] = to_local(bsdf, sun_wi);
    }
    if (s.has_environment) {
      es = s.environment.sample(u_env.x, u_env.y);
      env_ok = es.pdf > 0.0f && glm::dot(es.direction, sp.ng) > 0.0f;
      if (env_ok) lanes_wi[1] = to_local(bsdf, es.direction);
    }
    if (!last && bsdf_sample(bsdf, wo, u_dir, wi)) {
      wi_w = to_world(bsdf, wi);
      bsdf_ok = glm::dot(wi_w, sp.ng) > 0.0f;
      if (bsdf_ok) lanes_wi[2] = wi;
    }
    Vec3f lanes_f[4] = {Vec3f(0.0f), Vec3f(0.0f), Vec3f(0.0f), Vec3f(0.0f)};
    float lanes_pdf[4] = {};
    if (sun_ok || env_ok || bsdf_ok) bsdf_eval_lanes(bsdf, lanes_wi, lanes_f, lanes_pdf);
    Vec3f direct(0.0f);
    // Next-event estimation: the sun.
    if (sun_ok && max3(lanes_f[0]) > 0.0f) {
      ++c.stats->shadow_rays;
      if (!c.scene_api->occluded(p_off, sun_wi, 0.0f, kInf, time))
        direct += lanes_f[0] * s.sun.radiance * (mis(s.sun.pdf, lanes_pdf[0]) / s.sun.pdf);
    }
    // The environment.
    if (env_ok && max3(lanes_f[1]) > 0.0f && max3(es.radiance) > 0.0f) {
      ++c.stats->shadow_rays;
      if (!c.scene_api->occluded(p_off, es.direction, 0.0f, kInf, time))
        direct += lanes_f[1] * es.radiance * (mis(es.pdf, lanes_pdf[1]) / es.pdf);
    }
    // Rect lights, each sampled by area.
    for (const RectLight& l : s.rect_lights) {
      const Vec2f u = rect_smp.next2();
      const Vec3f q = l.corner + l.edge_u * u.x + l.edge_v * u.y;
      const Vec3f cr = glm::cross(l.edge_u, l.edge_v);
      const float area = glm::length(cr);
      Vec3f d = q - p_off;
      const float dist2 = glm::dot(d, d);
      if (!(area > 0.0f) || !(dist2 > 0.0f)) continue;
      const float dist = std::sqrt(dist2);
      d /= dist;
      const float cos_l = -glm::dot(d, cr / area);
      if (cos_l <= 0.0f || glm::dot(d, sp.ng) <= 0.0f) continue;
      Vec3f f;
      float pdf_b;
      bsdf_eval(bsdf, to_local(bsdf, d), f, pdf_b);
      if (max3(f) <= 0.0f) continue;
      const float pdf_l = dist2 / (area * cos_l);
      ++c.stats->shadow_rays;
      if (!c.scene_api->occluded(p_off, d, 0.0f, dist * (1.0f - 1e-3f), time))
        direct += f * l.radiance * (mis(pdf_l, pdf_b) / pdf_l);
    }
    Vec3f add = beta * direct;
    if (st.indirect_clamp > 0.0f && depth > 0 && max3(add) > st.indirect_clamp)
      add *= st.indirect_clamp / max3(add);
    radiance += add;
    // Continue the path.
    if (!bsdf_ok) break;  // the last vertex, or a sample below the surface
    const Vec3f f = lanes_f[2];
    const float pdf_b = lanes_pdf[2];
    if (!(pdf_b > 0.0f) || max3(f) <= 0.0f) break;
    beta *= f / pdf_b;
    if (depth >= 2) {
      const float q = std::min(0.95f, max3(beta));
      if (u_rr >= q) break;
      beta /= q;
    }
    prev_bsdf_pdf = pdf_b;
    org = p_off;
    dir = wi_w;
    ++c.stats->bounce_rays;
    h = c.scene_api->intersect(org, dir, 0.0f, kInf, time);
  }
  return radiance;
}

Vec3f background(const RenderSettings& st, const Scene::Impl& s, Vec3f dir, Vec2f pixel, int width,
                 int height) {
  switch (st.background.kind) {
    case BackgroundKind::kColor:
      return st.background.color;
    case BackgroundKind::kImage:
      return bilinear(*st.background.image, pixel.x / static_cast<float>(width),
                      pixel.y / static_cast<float>(height), false);
    case BackgroundKind::kEnvironment:
    default:
      return s.has_environment ? s.environment.eval(dir) : Vec3f(0.0f);
  }
}

// Camera-space ray through continuous image point (x, y): normalised undistorted coordinates
// from the corner table (bilinear inside the pixel).
bool normalised(const FrameBuffers& fb, const camera::Intrinsics& in, float x, float y, Vec2f& xy) {
  if (in.distortion.is_zero()) {
    xy = Vec2f(static_cast<float>((x - in.cx_px) / in.fx_px),
               static_cast<float>((y - in.cy_px) / in.fy_px));
    return true;
  }
  const int w1 = in.width_px + 1;
  const int ix = std::clamp(static_cast<int>(x), 0, in.width_px - 1);
  const int iy = std::clamp(static_cast<int>(y), 0, in.height_px - 1);
  const float tx = x - static_cast<float>(ix), ty = y - static_cast<float>(iy);
  auto at = [&](int i, int j) {
    const float* p = &fb.undistort_lut[2 * (static_cast<std::size_t>(j) * w1 + i)];
    return Vec2f(p[0], p[1]);
  };
  const Vec2f a = at(ix, iy), b = at(ix + 1, iy), c = at(ix, iy + 1), d = at(ix + 1, iy + 1);
  xy = (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty;
  return std::isfinite(xy.x) && std::isfinite(xy.y);
}

struct CameraFrame {
  Vec3f center;
  glm::mat3 world_from_camera;  // columns = camera axes in world
};

CameraFrame camera_frame(const camera::Camera& cam) {
  CameraFrame f;
  f.center = Vec3f(cam.pose.center_world());
  f.world_from_camera = glm::mat3(glm::transpose(cam.pose.camera_from_world_R));
  return f;
}

}  // namespace

void FrameBuffers::allocate(int width, int height) {
  rgba = Image(width, height, 4);
  depth = Image(width, height, 1);
  normal = Image(width, height, 3);
  part = Image(width, height, 1);
  instance = Image(width, height, 1);
  flow = Image(width, height, 2);
  undistort_lut.assign(static_cast<std::size_t>(width + 1) * (height + 1) * 2, 0.0f);
  const int tiles = ((width + kTile - 1) / kTile) * ((height + kTile - 1) / kTile);
  tile_stats.assign(static_cast<std::size_t>(tiles), RenderStats{});
}

Status RenderJob::validate() const {
  if (scene == nullptr) return fail("render", "no scene");
  if (camera == nullptr) return fail("render", "no camera");
  if (settings == nullptr) return fail("render", "no settings");
  if (out == nullptr) return fail("render", "no frame buffers");
  if (!scene->impl().committed) return fail("render", "the scene is not committed");
  if (Status st = camera->intrinsics.validate("camera"); !st.ok()) return st;
  if (next_camera != nullptr)
    if (Status st = next_camera->intrinsics.validate("next_camera"); !st.ok()) return st;
  const RenderSettings& s = *settings;
  if (s.samples_per_pixel < 1 || s.samples_per_pixel > 65536)
    return fail("render.spp", fmt::format("{} is outside [1, 65536]", s.samples_per_pixel));
  if (s.max_bounces < 0 || s.max_bounces > 64)
    return fail("render.bounces", fmt::format("{} is outside [0, 64]", s.max_bounces));
  if (!(s.aperture_radius_m >= 0.0f) || !std::isfinite(s.aperture_radius_m))
    return fail("render.aperture_radius_m", fmt::format("{} must be >= 0", s.aperture_radius_m));
  if (s.aperture_radius_m > 0.0f &&
      !(s.focus_distance_m > 0.0f && std::isfinite(s.focus_distance_m)))
    return fail("render.focus_distance_m",
                fmt::format("{} must be > 0 with an aperture", s.focus_distance_m));
  if (!(s.indirect_clamp >= 0.0f))
    return fail("render.indirect_clamp", fmt::format("{} must be >= 0", s.indirect_clamp));
  if (s.background.kind == BackgroundKind::kImage &&
      (s.background.image == nullptr || s.background.image->empty() ||
       s.background.image->channels < 3))
    return fail("render.background", "a backplate image needs pixels and >= 3 channels");
  const int w = camera->intrinsics.width_px, h = camera->intrinsics.height_px;
  if (out->rgba.width != w || out->rgba.height != h || out->depth.width != w ||
      out->flow.height != h ||
      out->undistort_lut.size() != static_cast<std::size_t>(w + 1) * (h + 1) * 2)
    return fail("render.frame", fmt::format("buffers are {}x{}, the camera {}x{} (call allocate)",
                                            out->rgba.width, out->rgba.height, w, h));
  return Ok{};
}

void RenderJob::run() const {
  const Scene::Impl& s = scene->impl();
  const RenderSettings& st = *settings;
  const camera::Intrinsics& in = camera->intrinsics;
  const int width = in.width_px, height = in.height_px;
  FrameBuffers& fb = *out;
  // Undistortion table at the pixel corners.
  if (!in.distortion.is_zero()) {
    tbb::parallel_for(0, height + 1, [&](int j) {
      for (int i = 0; i <= width; ++i) {
        const camera::Vec2 d((i - in.cx_px) / in.fx_px, (j - in.cy_px) / in.fy_px);
        std::optional<camera::Vec2> u = in.distortion.undistort(d);
        float* p = &fb.undistort_lut[2 * (static_cast<std::size_t>(j) * (width + 1) + i)];
        p[0] = u ? static_cast<float>(u->x) : std::numeric_limits<float>::quiet_NaN();
        p[1] = u ? static_cast<float>(u->y) : std::numeric_limits<float>::quiet_NaN();
      }
    });
  }
  const CameraFrame cf = camera_frame(*camera);
  const Vec3f cam_z = cf.world_from_camera[2];
  const glm::mat3 camera_from_world = glm::transpose(cf.world_from_camera);
  const camera::Camera& next = next_camera != nullptr ? *next_camera : *camera;
  const int tiles_x = (width + kTile - 1) / kTile;
  const int tiles = tiles_x * ((height + kTile - 1) / kTile);
  const float inv_spp = 1.0f / static_cast<float>(st.samples_per_pixel);

  tbb::parallel_for(
      tbb::blocked_range<int>(0, tiles, 1),
      [&](const tbb::blocked_range<int>& r) {
        for (int tile = r.begin(); tile != r.end(); ++tile) {
          RenderStats& ts = fb.tile_stats[tile];
          ts = RenderStats{};
          PixelContext ctx{&s, scene, &st, &ts};
          const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
          const int tw = std::min(x0 + kTile, width) - x0, th = std::min(y0 + kTile, height) - y0;
          const int tile_pixels = tw * th;
          // Per-pixel accumulators of the tile. Camera rays go to Embree kPacket at a time, in
          // (pixel, sample) order: one pixel's samples at high spp, a row of pixels at 1 spp, so
          // the packets are coherent; then each path is traced in that same order, so a pixel
          // sums its samples in sample order exactly as one ray at a time would.
          Vec3f sum[kTile * kTile];
          float covered[kTile * kTile];
          std::fill_n(sum, tile_pixels, Vec3f(0.0f));
          std::fill_n(covered, tile_pixels, 0.0f);
          struct Item {
            int pixel;  // in the tile
            Sampler smp;
            Vec2f pix;
          };
          std::optional<Item> items[kPacket];
          bool valid[kPacket];
          Vec3f org[kPacket], dir[kPacket];
          float time[kPacket];
          Hit hits[kPacket];
          int n = 0;
          auto flush = [&] {
            intersect_packet(s, n, valid, org, dir, time, hits);
            for (int i = 0; i < n; ++i) {
              if (!valid[i]) continue;
              Item& it = *items[i];
              ++ts.camera_rays;
              if (!hits[i].hit) {
                sum[it.pixel] += background(st, s, dir[i], it.pix, width, height);
                continue;
              }
              if (s.meshes[hits[i].mesh].foreground) covered[it.pixel] += 1.0f;
              sum[it.pixel] += trace(ctx, it.smp, org[i], dir[i], time[i], hits[i]);
            }
            n = 0;
          };
          for (int p = 0; p < tile_pixels; ++p) {
            const int x = x0 + p % tw, y = y0 + p / tw;
            const std::uint64_t pixel_seed =
                mix64(st.seed ^ mix64(static_cast<std::uint64_t>(y) * width + x));
            for (int k = 0; k < st.samples_per_pixel; ++k) {
              Item& it = items[n].emplace(
                  Item{p, Sampler(pixel_seed, static_cast<std::uint32_t>(k)), Vec2f(0.0f)});
              const Vec2f jitter = it.smp.next2();
              const Vec2f lens = it.smp.next2();
              const float u_time = it.smp.next1();
              time[n] = st.motion_blur ? u_time : 0.0f;
              it.pix = Vec2f(static_cast<float>(x) + jitter.x, static_cast<float>(y) + jitter.y);
              Vec2f xy;
              valid[n] = normalised(fb, in, it.pix.x, it.pix.y, xy);  // false beyond the fold
              if (valid[n]) {
                Vec3f d_cam(xy.x, xy.y, 1.0f);
                Vec3f o_cam(0.0f);
                if (st.aperture_radius_m > 0.0f) {
                  // Concentric-free polar disc sampling (uniform by area).
                  const float rr = st.aperture_radius_m * std::sqrt(lens.x);
                  float sin_phi, cos_phi;
                  fast::sincos_turns(lens.y, sin_phi, cos_phi);
                  o_cam = Vec3f(rr * cos_phi, rr * sin_phi, 0.0f);
                  d_cam = d_cam * st.focus_distance_m - o_cam;
                }
                dir[n] = glm::normalize(cf.world_from_camera * d_cam);
                org[n] = cf.center + cf.world_from_camera * o_cam;
              }
              if (++n == kPacket) flush();
            }
          }
          if (n > 0) flush();
          for (int p = 0; p < tile_pixels; ++p) {
            const int x = x0 + p % tw, y = y0 + p / tw;
            float* px = &fb.rgba.pixels[fb.rgba.index(x, y)];
            px[0] = sum[p].x * inv_spp;
            px[1] = sum[p].y * inv_spp;
            px[2] = sum[p].z * inv_spp;
            px[3] = covered[p] * inv_spp;
          }

          // AOVs: the pixel-centre rays at time 0, kPacket pixels to a packet.
          for (int p0 = 0; p0 < tile_pixels; p0 += kPacket) {
            const int m = std::min(kPacket, tile_pixels - p0);
            for (int i = 0; i < m; ++i) {
              const int x = x0 + (p0 + i) % tw, y = y0 + (p0 + i) / tw;
              const Vec2f centre(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f);
              Vec2f xy;
              valid[i] = normalised(fb, in, centre.x, centre.y, xy);
              if (valid[i]) dir[i] = glm::normalize(cf.world_from_camera * Vec3f(xy.x, xy.y, 1.0f));
              org[i] = cf.center;
              time[i] = 0.0f;
            }
            intersect_packet(s, m, valid, org, dir, time, hits);
            for (int i = 0; i < m; ++i) {
              const int x = x0 + (p0 + i) % tw, y = y0 + (p0 + i) / tw;
              const Vec2f centre(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f);
              float* z = &fb.depth.pixels[fb.depth.index(x, y)];
              float* nrm = &fb.normal.pixels[fb.normal.index(x, y)];
              float* part = &fb.part.pixels[fb.part.index(x, y)];
              float* inst = &fb.instance.pixels[fb.instance.index(x, y)];
              float* flow = &fb.flow.pixels[fb.flow.index(x, y)];
              z[0] = kInf;
              nrm[0] = nrm[1] = nrm[2] = 0.0f;
              part[0] = inst[0] = 0.0f;
              flow[0] = flow[1] = 0.0f;
              if (!valid[i]) continue;
              ++ts.aov_rays;
              const Hit& h = hits[i];
              if (!h.hit) {
                const Vec3 far = next.pose.center_world() + Vec3(dir[i]) * 1e6;
                const camera::Projected pn = next.project(far);
                if (pn.in_front) {
                  flow[0] = static_cast<float>(pn.pixel.x) - centre.x;
                  flow[1] = static_cast<float>(pn.pixel.y) - centre.y;
                }
                continue;
              }
              const Surface sp = shade_point(s, h, cf.center, dir[i], 0.0f);
              z[0] = h.distance * glm::dot(dir[i], cam_z);
              const Vec3f nc = camera_from_world * sp.ns;
              nrm[0] = nc.x;
              nrm[1] = nc.y;
              nrm[2] = nc.z;
              part[0] = static_cast<float>(h.part);
              inst[0] = static_cast<float>(h.instance_id);
              const MeshData& mesh = *sp.mesh;
              const std::uint32_t* tri = &mesh.indices[3 * h.triangle];
              const float b0 = 1.0f - h.u - h.v;
              const Vec3f p0w = mesh.positions[0][tri[0]] * b0 + mesh.positions[0][tri[1]] * h.u +
                                mesh.positions[0][tri[2]] * h.v;
              const Vec3f p1w =
                  mesh.next[tri[0]] * b0 + mesh.next[tri[1]] * h.u + mesh.next[tri[2]] * h.v;
              const camera::Projected a = camera->project(Vec3(p0w));
              const camera::Projected b = next.project(Vec3(p1w));
              if (a.in_front && b.in_front) {
                flow[0] = static_cast<float>(b.pixel.x - a.pixel.x);
                flow[1] = static_cast<float>(b.pixel.y - a.pixel.y);
              }
            }
          }
        }
      },
      tbb::simple_partitioner());
  fb.stats = RenderStats{};
  for (const RenderStats& t : fb.tile_stats) {
    fb.stats.camera_rays += t.camera_rays;
    fb.stats.shadow_rays += t.shadow_rays;
    fb.stats.bounce_rays += t.bounce_rays;
    fb.stats.aov_rays += t.aov_rays;
  }
}

BaselineRays make_baseline_rays(const Scene& scene, const camera::Camera& camera,
                                const RenderStats& stats, std::uint64_t seed,
                                std::size_t max_rays) {
  const Scene::Impl& s = scene.impl();
  const camera::Intrinsics& in = camera.intrinsics;
  const CameraFrame cf = camera_frame(camera);
  const Vec3f sun = s.sun.on ? s.sun.direction : Vec3f(0.0f, 1.0f, 0.0f);
  const double pixels = static_cast<double>(in.width_px) * in.height_px;
  const double n_cam = static_cast<double>(stats.camera_rays + stats.aov_rays);
  const double per_px = n_cam / pixels;
  const double shadow_per = static_cast<double>(stats.shadow_rays) / std::max(1.0, n_cam);
  const double bounce_per = static_cast<double>(stats.bounce_rays) / std::max(1.0, n_cam);
  const double total = static_cast<double>(stats.total());
  // Keep every `stride`-th pixel when the frame has more rays than max_rays.
  const auto stride = static_cast<std::uint64_t>(
      std::max(1.0, std::ceil(total / static_cast<double>(std::max<std::size_t>(1, max_rays)))));
  BaselineRays r;
  // Camera rays are grouped kPacket at a time in (pixel, sample) order, as the renderer casts
  // them, and each group is followed by its secondary rays.
  BaselineRays secondary;
  int group = 0;
  auto flush = [&] {
    r.origin.insert(r.origin.end(), secondary.origin.begin(), secondary.origin.end());
    r.direction.insert(r.direction.end(), secondary.direction.begin(), secondary.direction.end());
    r.occlusion.insert(r.occlusion.end(), secondary.occlusion.begin(), secondary.occlusion.end());
    secondary = BaselineRays{};
    group = 0;
  };
  double due_cam = 0.0, due_shadow = 0.0, due_bounce = 0.0;
  std::uint64_t pixel = 0;
  for (int y = 0; y < in.height_px; ++y)
    for (int x = 0; x < in.width_px; ++x, ++pixel) {
      if (pixel % stride != 0) continue;
      due_cam += per_px;
      const std::uint64_t pixel_seed =
          mix64(seed ^ mix64(static_cast<std::uint64_t>(y) * in.width_px + x));
      for (std::uint32_t k = 0; due_cam >= 1.0; ++k, due_cam -= 1.0) {
        Sampler smp(pixel_seed, k);
        const Vec2f j = smp.next2();
        const Vec3f d_cam(static_cast<float>((x + static_cast<double>(j.x) - in.cx_px) / in.fx_px),
                          static_cast<float>((y + static_cast<double>(j.y) - in.cy_px) / in.fy_px),
                          1.0f);
        const Vec3f dir = glm::normalize(cf.world_from_camera * d_cam);
        r.origin.push_back(cf.center);
        r.direction.push_back(dir);
        r.occlusion.push_back(2);
        const Hit h = scene.intersect(cf.center, dir, 0.0f, kInf, 0.0f);
        // Misses spawn their share from a point in the air, so the proportions hold exactly.
        const Vec3f p = cf.center + dir * (h.hit ? h.distance : 10.0f);
        Vec3f n = h.hit ? glm::normalize(h.ng) : Vec3f(0, 1, 0);
        if (h.hit && glm::dot(n, dir) > 0.0f) n = -n;
        const Vec3f o = offset(p, n);
        due_shadow += shadow_per;
        due_bounce += bounce_per;
        for (; due_shadow >= 1.0; due_shadow -= 1.0) {
          secondary.origin.push_back(o);
          secondary.direction.push_back(sun);
          secondary.occlusion.push_back(1);
        }
        for (; due_bounce >= 1.0; due_bounce -= 1.0) {
          const Vec2f u = smp.next2();
          Vec3f t, b;
          basis(n, t, b);
          const float rr = std::sqrt(u.x), phi = 2.0f * kPiF * u.y;
          secondary.origin.push_back(o);
          secondary.direction.push_back(t * (rr * std::cos(phi)) + b * (rr * std::sin(phi)) +
                                        n * std::sqrt(std::max(0.0f, 1.0f - u.x)));
          secondary.occlusion.push_back(0);
        }
        if (++group == kPacket) flush();
      }
    }
  flush();
  return r;
}

std::uint64_t cast_baseline(const Scene& scene, const BaselineRays& rays) {
  constexpr std::size_t kChunk = 4096;
  const std::size_t n = rays.origin.size();
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  std::vector<std::uint64_t> hits(chunks, 0);
  const Scene::Impl& s = scene.impl();
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, chunks, 1),
      [&](const tbb::blocked_range<std::size_t>& range) {
        bool valid[kPacket];
        float time[kPacket];
        Hit packet[kPacket];
        std::fill_n(valid, kPacket, true);
        std::fill_n(time, kPacket, 0.0f);
        for (std::size_t c = range.begin(); c != range.end(); ++c) {
          std::uint64_t h = 0;
          const std::size_t end = std::min(n, (c + 1) * kChunk);
          for (std::size_t i = c * kChunk; i < end;) {
            if (rays.occlusion[i] == 2) {
              // A run of camera rays: one packet, as the renderer casts them.
              std::size_t j = i;
              while (j < end && j - i < static_cast<std::size_t>(kPacket) && rays.occlusion[j] == 2)
                ++j;
              const int m = static_cast<int>(j - i);
              intersect_packet(s, m, valid, &rays.origin[i], &rays.direction[i], time, packet);
              for (int k = 0; k < m; ++k) h += packet[k].hit;
              i = j;
              continue;
            }
            h += rays.occlusion[i]
                     ? scene.occluded(rays.origin[i], rays.direction[i], 0.0f, kInf, 0.0f)
                     : scene.intersect(rays.origin[i], rays.direction[i], 0.0f, kInf, 0.0f).hit;
            ++i;
          }
          hits[c] = h;
        }
      },
      tbb::simple_partitioner());
  std::uint64_t total = 0;
  for (std::uint64_t h : hits) total += h;
  return total;
}

}  // namespace farm::render
