// Which name map fits a hierarchy, and a map inferred from the hierarchy when none does
// (farm/sim/mocap.h; the rules are in sim/README.md, "Map inference").

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <farm/sim/mocap.h>

namespace farm::sim {
namespace {

// Longest limb chain examined (the segment choice is cubic in it).
constexpr std::size_t kMaxChain = 64;
// A leg reaches this far (× rest height) below the hips, a spine this far above.
constexpr double kLegDrop = 0.25;
constexpr double kSpineRise = 0.15;
// An arm reaches this far (× rest height) sideways from the hips' vertical.
constexpr double kArmReach = 0.08;
// Two children of a spine joint reaching within this (× rest height) of each other in height are
// a symmetric pair (eyes): the spine stops there.
constexpr double kPairTolerance = 0.02;
// Joints closer than this (× rest height) are coincident.
constexpr double kCoincident = 1e-6;

bool is_below(const BvhMotion& m, int joint, int ancestor) {
  for (int p = joint; p >= 0; p = m.joints[static_cast<std::size_t>(p)].parent)
    if (p == ancestor) return true;
  return false;
}

// +1 for a name that says left, −1 right, 0 neither.
int side_hint(std::string_view name) {
  std::string low(name);
  for (char& c : low)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  const bool left = low.find("left") != std::string::npos;
  const bool right = low.find("right") != std::string::npos;
  if (left != right) return left ? 1 : -1;
  auto separator = [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-' ||
           c == ' ';
  };
  if (name.size() >= 2 && separator(name[1])) {
    if (name[0] == 'l' || name[0] == 'L') return 1;
    if (name[0] == 'r' || name[0] == 'R') return -1;
  }
  if (name.size() >= 2) {
    const char s = name[name.size() - 2];
    const char c = name.back();
    if (s == '_' || s == '.' || s == '-' || s == ' ') {
      if (c == 'l' || c == 'L') return 1;
      if (c == 'r' || c == 'R') return -1;
    }
  }
  return 0;
}

class Inference {
 public:
  explicit Inference(const BvhMotion& m) : m_(m), n_(m.joints.size()) {}

  Result<BvhMap> run() {
    if (n_ == 0) return fail(m_.source, "map inference: no joints");
    children_.assign(n_, {});
    for (std::size_t j = 1; j < n_; ++j)
      if (m_.joints[j].parent >= 0)
        children_[static_cast<std::size_t>(m_.joints[j].parent)].push_back(static_cast<int>(j));
    rest_ = bvh_rest_positions(m_);
    min_y_.assign(n_, 0.0);
    max_y_.assign(n_, 0.0);
    for (std::size_t k = n_; k-- > 0;) {
      const Vec3 end = point(static_cast<int>(k));
      min_y_[k] = std::min(rest_[k].y, end.y);
      max_y_[k] = std::max(rest_[k].y, end.y);
      for (int c : children_[k]) {
        min_y_[k] = std::min(min_y_[k], min_y_[static_cast<std::size_t>(c)]);
        max_y_[k] = std::max(max_y_[k], max_y_[static_cast<std::size_t>(c)]);
      }
    }
    height_ = max_y_[0] - min_y_[0];
    if (!(height_ > 0)) return error("the rest pose has no height");

    // Hips: the first joint with more than one child.
    int hips = 0;
    while (children_[static_cast<std::size_t>(hips)].size() == 1)
      hips = children_[static_cast<std::size_t>(hips)][0];
    const std::vector<int>& hc = children_[static_cast<std::size_t>(hips)];
    if (hc.size() < 3)
      return error(
          fmt::format("'{}' (the first joint that branches) has {} children; expected two "
                      "legs and a spine",
                      name(hips), hc.size()));
    const double hips_y = rest_[static_cast<std::size_t>(hips)].y;
    std::vector<int> by_low = hc;
    std::stable_sort(by_low.begin(), by_low.end(), [&](int a, int b) { return low(a) < low(b); });
    for (int i = 0; i < 2; ++i)
      if (low(by_low[static_cast<std::size_t>(i)]) > hips_y - kLegDrop * height_)
        return error(
            fmt::format("'{}' has fewer than two children reaching {:g} × the rest height "
                        "below it (legs)",
                        name(hips), kLegDrop));
    int spine_start = -1;
    for (int c : hc)
      if (c != by_low[0] && c != by_low[1] && (spine_start < 0 || high(c) > high(spine_start)))
        spine_start = c;
    if (high(spine_start) < hips_y + kSpineRise * height_)
      return error(fmt::format("no child of '{}' reaches {:g} × the rest height above it (spine)",
                               name(hips), kSpineRise));

    // Legs: follow the lowest-reaching child; hip, knee and ankle by our segment lengths.
    std::array<Limb, 2> legs;
    for (int i = 0; i < 2; ++i) {
      std::vector<int> chain;
      for (int j = by_low[static_cast<std::size_t>(i)]; j >= 0 && chain.size() < kMaxChain;) {
        chain.push_back(j);
        int next = -1;
        for (int c : children_[static_cast<std::size_t>(j)])
          if (next < 0 || low(c) < low(next)) next = c;
        j = next;
      }
      if (Status s = pick(chain, "l_knee", "l_ankle", -1, legs[i]); !s.ok())
        return error(fmt::format("the leg from '{}': {}", name(chain[0]), s.error().message));
    }

    // Spine: follow the highest-reaching child, up to a symmetric pair (eyes) or a leaf.
    std::vector<int> spine{hips};
    for (int j = spine_start; j >= 0 && spine.size() < kMaxChain;) {
      spine.push_back(j);
      std::vector<int> kids = children_[static_cast<std::size_t>(j)];
      if (kids.empty()) break;
      std::stable_sort(kids.begin(), kids.end(), [&](int a, int b) { return high(a) > high(b); });
      if (kids.size() >= 2 && high(kids[0]) - high(kids[1]) < kPairTolerance * height_) break;
      if (m_.joints[static_cast<std::size_t>(j)].has_end_site && point(j).y >= high(kids[0])) break;
      j = kids[0];
    }

    // Arms: the two subtrees off the spine reaching farthest sideways.
    std::vector<std::pair<double, int>> arms;
    const Vec3 axis = rest_[static_cast<std::size_t>(hips)];
    for (std::size_t s = 1; s < spine.size(); ++s)
      for (int c : children_[static_cast<std::size_t>(spine[s])])
        if (std::find(spine.begin(), spine.end(), c) == spine.end())
          arms.emplace_back(reach(c, axis, true), c);
    std::stable_sort(arms.begin(), arms.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    if (arms.size() < 2 || arms[1].first < kArmReach * height_)
      return error(
          fmt::format("fewer than two joints hanging from the spine ('{}' … '{}') reach "
                      "{:g} × the rest height sideways (arms)",
                      name(spine[1]), name(spine.back()), kArmReach));
    std::array<Limb, 2> hands;
    for (int i = 0; i < 2; ++i) {
      const int start = arms[static_cast<std::size_t>(i)].second;
      const Vec3 from =
          rest_[static_cast<std::size_t>(m_.joints[static_cast<std::size_t>(start)].parent)];
      std::vector<int> chain;
      for (int j = start; j >= 0 && chain.size() < kMaxChain;) {
        chain.push_back(j);
        int next = -1;
        for (int c : children_[static_cast<std::size_t>(j)])
          if (next < 0 || reach(c, from) > reach(next, from)) next = c;
        j = next;
      }
      // The wrist is where the hand branches into fingers, when it does.
      int wrist = -1;
      for (std::size_t k = 2; k < chain.size() && wrist < 0; ++k)
        if (children_[static_cast<std::size_t>(chain[k])].size() >= 2) wrist = static_cast<int>(k);
      if (Status s = pick(chain, "l_elbow", "l_wrist", wrist, hands[i]); !s.ok())
        return error(fmt::format("the arm from '{}': {}", name(chain[0]), s.error().message));
    }

    // vl5: the spine joint the arms hang from (the lower one if they differ).
    const int p0 = m_.joints[static_cast<std::size_t>(arms[0].second)].parent;
    const int p1 = m_.joints[static_cast<std::size_t>(arms[1].second)].parent;
    const int chest = is_below(m_, p1, p0) ? p0 : p1;
    int skull = -1;
    for (std::size_t s = spine.size(); s-- > 1 && skull < 0;)
      if (spine[s] != chest && is_below(m_, spine[s], chest) &&
          !m_.joints[static_cast<std::size_t>(spine[s])].channels.empty())
        skull = spine[s];
    if (skull < 0)
      return error(
          fmt::format("no joint with channels above '{}' (where the arms hang) for the "
                      "head",
                      name(chest)));

    // Sides: left is up × forward, forward from the feet (ankle → tip), +Z without feet.
    Vec3 forward(0.0);
    for (const Limb& l : legs) {
      const Vec3 d = l.tip_point - rest_[static_cast<std::size_t>(l.joints[2])];
      forward += Vec3(d.x, 0.0, d.z);
    }
    forward =
        glm::length(forward) > kCoincident * height_ ? glm::normalize(forward) : Vec3(0, 0, 1);
    const Vec3 left = glm::cross(Vec3(0, 1, 0), forward);
    const bool legs_swapped = swap_sides(legs, left, rest_[static_cast<std::size_t>(hips)]);
    const Vec3 chest_at = rest_[static_cast<std::size_t>(chest)];
    const bool arms_swapped = swap_sides(hands, left, chest_at);
    if (legs_swapped) std::swap(legs[0], legs[1]);
    if (arms_swapped) std::swap(hands[0], hands[1]);

    BvhMap map;
    map.name = "inferred";
    auto set = [&](std::string_view ours, int joint) {
      const int o = find_joint(ours);
      map.joints[static_cast<std::size_t>(o)] = name(joint);
      map.contexts[static_cast<std::size_t>(o)] = fmt::format("inferred map: joints.{}", ours);
    };
    set("sacroiliac", hips);
    set("vl5", chest);
    set("skullbase", skull);
    for (int i = 0; i < 2; ++i) {
      const char* side = i == 0 ? "l" : "r";
      set(fmt::format("{}_hip", side), legs[i].joints[0]);
      set(fmt::format("{}_knee", side), legs[i].joints[1]);
      set(fmt::format("{}_ankle", side), legs[i].joints[2]);
      map.tips[static_cast<std::size_t>(find_joint(fmt::format("{}_ankle", side)))] = legs[i].tip;
      set(fmt::format("{}_shoulder", side), hands[i].joints[0]);
      set(fmt::format("{}_elbow", side), hands[i].joints[1]);
      set(fmt::format("{}_wrist", side), hands[i].joints[2]);
    }
    return map;
  }

 private:
  struct Limb {
    std::array<int, 3> joints{};  // hip, knee, ankle or shoulder, elbow, wrist
    std::string tip;              // "J" or "J/End" past the last one, may be empty
    Vec3 tip_point{0.0};
    int hint = 0;  // sum of the name hints along the limb
  };

  [[nodiscard]] Error error(std::string what) const {
    return fail(m_.source, fmt::format("cannot infer a name map: {}", what));
  }
  [[nodiscard]] std::string name(int j) const {
    return m_.joints[static_cast<std::size_t>(j)].name;
  }
  [[nodiscard]] double low(int j) const { return min_y_[static_cast<std::size_t>(j)]; }
  [[nodiscard]] double high(int j) const { return max_y_[static_cast<std::size_t>(j)]; }
  [[nodiscard]] const Vec3& at(int j) const { return rest_[static_cast<std::size_t>(j)]; }
  // The End Site of j (its position without one).
  [[nodiscard]] Vec3 point(int j) const {
    const BvhJoint& b = m_.joints[static_cast<std::size_t>(j)];
    return rest_[static_cast<std::size_t>(j)] + (b.has_end_site ? b.end_site : Vec3(0.0));
  }
  // Farthest distance of j's subtree from `from` (from the vertical through it when horizontal).
  [[nodiscard]] double reach(int j, const Vec3& from, bool horizontal = false) const {
    double r = 0;
    std::vector<int> stack{j};
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      for (const Vec3& p : {at(k), point(k)})
        r = std::max(r, std::hypot(p.x - from.x, p.z - from.z, horizontal ? 0.0 : p.y - from.y));
      for (int c : children_[static_cast<std::size_t>(k)]) stack.push_back(c);
    }
    return r;
  }
  [[nodiscard]] bool coincident(int a, int b) const {
    return glm::length(at(a) - at(b)) < kCoincident * height_;
  }

  // Three joints of `chain` whose distances best match our segments ending at `mid` and `last`
  // (our joint names); `fixed_last` ≥ 0 fixes the index of the third. Coincident joints on an
  // unbranched stretch: the deepest. The tip is the next joint past the third, or its End Site.
  Status pick(const std::vector<int>& chain, std::string_view mid, std::string_view last,
              int fixed_last, Limb& out) const {
    const double a =
        glm::length(joints()[static_cast<std::size_t>(find_joint(mid))].offset_per_height);
    const double b =
        glm::length(joints()[static_cast<std::size_t>(find_joint(last))].offset_per_height);
    const std::size_t n = chain.size();
    double best = -1;
    std::array<std::size_t, 3> idx{};
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j)
        for (std::size_t k = j + 1; k < n; ++k) {
          if (fixed_last >= 0 && k != static_cast<std::size_t>(fixed_last)) continue;
          const double ea = glm::length(at(chain[j]) - at(chain[i])) / height_ - a;
          const double eb = glm::length(at(chain[k]) - at(chain[j])) / height_ - b;
          const double e = ea * ea + eb * eb;
          if (best < 0 || e < best) {
            best = e;
            idx = {i, j, k};
          }
        }
    if (best < 0) return fail("", fmt::format("{} joint(s), too few for three segments", n));
    for (int s = 0; s < 3; ++s) {
      const std::size_t stop = s < 2 ? idx[static_cast<std::size_t>(s) + 1] : n;
      std::size_t& i = idx[static_cast<std::size_t>(s)];
      // Only along an unbranched chain: a coincident first finger is not the wrist.
      while (i + 1 < stop && children_[static_cast<std::size_t>(chain[i])].size() == 1 &&
             coincident(chain[i], chain[i + 1]))
        ++i;
    }
    for (int s = 0; s < 3; ++s)
      out.joints[static_cast<std::size_t>(s)] = chain[idx[static_cast<std::size_t>(s)]];
    out.tip.clear();
    out.tip_point = at(out.joints[2]);
    for (std::size_t t = idx[2] + 1; t < n && out.tip.empty(); ++t)
      if (!coincident(chain[t], out.joints[2])) {
        out.tip = name(chain[t]);
        out.tip_point = at(chain[t]);
      }
    const BvhJoint& last_joint = m_.joints[static_cast<std::size_t>(out.joints[2])];
    if (out.tip.empty() && last_joint.has_end_site) {
      out.tip = name(out.joints[2]) + "/End";
      out.tip_point = point(out.joints[2]);
    }
    out.hint = 0;
    for (int j : chain) out.hint += side_hint(name(j));
    return Ok{};
  }

  // Whether limb 0 is the right one: by geometry (side of `left` from `centre`), unless the names
  // of both limbs say clearly and oppositely otherwise.
  [[nodiscard]] bool swap_sides(const std::array<Limb, 2>& l, const Vec3& left,
                                const Vec3& centre) const {
    const double s0 = glm::dot(at(l[0].joints[0]) - centre, left);
    const double s1 = glm::dot(at(l[1].joints[0]) - centre, left);
    const bool geometric = s0 < s1;
    if (l[0].hint != 0 && l[1].hint != 0 && (l[0].hint > 0) != (l[1].hint > 0))
      return l[0].hint < 0;
    return geometric;
  }

  const BvhMotion& m_;
  std::size_t n_;
  std::vector<std::vector<int>> children_;
  std::vector<Vec3> rest_;
  std::vector<double> min_y_, max_y_;
  double height_ = 0;
};

}  // namespace

bool bvh_map_fits(const BvhMotion& motion, const BvhMap& map) {
  std::array<int, kJointCount> b{};
  for (int o = 0; o < kJointCount; ++o) {
    b[o] = motion.find(map.joints[o]);
    if (b[o] < 0) return false;
  }
  for (int o = 1; o < kJointCount; ++o) {
    const int p = joints()[o].parent;
    if (b[o] == b[p] || !is_below(motion, b[o], b[p])) return false;
  }
  for (int o = 0; o < kJointCount; ++o) {
    if (map.tips[o].empty()) continue;
    std::string n = map.tips[o];
    const bool end = n.size() > 4 && n.ends_with("/End");
    if (end) n.resize(n.size() - 4);
    const int t = motion.find(n);
    if (t < 0 || !is_below(motion, t, b[o]) || (!end && t == b[o])) return false;
    if (end && !motion.joints[static_cast<std::size_t>(t)].has_end_site) return false;
  }
  return true;
}

Result<BvhMap> infer_bvh_map(const BvhMotion& motion) { return Inference(motion).run(); }

Result<BvhMap> auto_bvh_map(const BvhMotion& motion) {
  for (std::string_view n : builtin_bvh_map_names())
    if (const BvhMap* m = builtin_bvh_map(n); m != nullptr && bvh_map_fits(motion, *m)) return *m;
  return infer_bvh_map(motion);
}

}  // namespace farm::sim
