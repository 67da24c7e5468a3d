#include <farm/sim/action.h>

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include <farm/base/check.h>
#include <farm/base/math.h>

namespace farm::sim {
namespace {

constexpr std::array<std::string_view, kRootChannelCount> kRootNames{
    "root.forward", "root.lateral",   "root.up",      "root.yaw",
    "root.tilt",    "root.obliquity", "root.rotation"};

bool is_relative_root(int channel) {
  return channel == kDofCount + static_cast<int>(RootChannel::kForward) ||
         channel == kDofCount + static_cast<int>(RootChannel::kLateral) ||
         channel == kDofCount + static_cast<int>(RootChannel::kYaw);
}

// Limits of a channel: the DOF's range of motion, unbounded for root channels except up ≥ 0.
void channel_limits(int c, double& lo, double& hi) {
  if (c < kDofCount) {
    lo = dofs()[c].min_deg;
    hi = dofs()[c].max_deg;
  } else if (c == kDofCount + static_cast<int>(RootChannel::kUp)) {
    lo = 0.0;
    hi = 1e9;
  } else if (c >= kDofCount + static_cast<int>(RootChannel::kTilt)) {
    hi = kPelvisLimitsDeg[c - kDofCount - static_cast<int>(RootChannel::kTilt)];
    lo = -hi;
  } else {
    lo = -1e18;
    hi = 1e18;
  }
}

Segment make_segment(SegmentKind kind, const Piece& p, double begin, double end) {
  Segment s;
  s.kind = kind;
  s.begin_s = begin;
  s.end_s = end;
  s.piece = p;
  return s;
}

// Quadratic (constant-deceleration) piece from (value, rate) to rate 0 over d: the Hermite with
// these end conditions is exactly that parabola, hence monotone with a known end value.
Piece brake_piece(double t0, double d, double value, double rate) {
  Piece p;
  p.kind = PieceKind::kHermite;
  p.t0 = t0;
  p.t1 = t0 + d;
  p.start = value;
  p.amplitude = rate * d / 2;
  p.rate0 = rate;
  p.rate1 = 0.0;
  return p;
}

// Time needed to stop a channel moving at `rate` without leaving [lo, hi], capped at cap.
double brake_time(double value, double rate, double lo, double hi, double cap) {
  if (rate == 0.0) return 0.0;
  double room = rate > 0 ? hi - value : value - lo;
  room = std::max(0.0, room);
  return std::min(cap, 2.0 * room / std::abs(rate));
}

// Appends the segments of `piece` to `out`, shifting values of relative root channels so they
// continue from out's end.
void append(Channel& out, Channel piece) {
  if (out.segments.empty()) {
    out = std::move(piece);
    return;
  }
  for (Segment& s : piece.segments) out.segments.push_back(std::move(s));
}

struct Side {
  Sample left;
  Sample right;
};

// Collects the pieces of `ch` overlapping [a, b]; fails (returns false) on a blend segment.
bool pieces_in(const Channel& ch, double a, double b, std::vector<Piece>& out) {
  for (const Segment& s : ch.segments) {
    if (s.end_s <= a || s.begin_s >= b) continue;
    if (s.kind == SegmentKind::kBlend) return false;
    out.push_back(s.piece);
  }
  return !out.empty();
}

// Largest half window h ≤ want such that [t − h, t] on the left and [t, t + h] on the right hold
// no blend segment and stay inside both channels.
double blend_half_window(const Channel& left, const Channel& right, double t, double want) {
  double h = std::min({want, t - left.begin_s(), right.end_s() - t});
  for (const Segment& s : left.segments)
    if (s.kind == SegmentKind::kBlend && s.end_s > t - h) h = std::min(h, t - s.end_s);
  for (const Segment& s : right.segments)
    if (s.kind == SegmentKind::kBlend && s.begin_s < t + h) h = std::min(h, s.begin_s - t);
  return std::max(0.0, h);
}

// Replaces the junction at t of left|right by a blend over [t − h, t + h].
void blend_into(Channel& left, Channel& right, double t, double h) {
  auto parts = std::make_shared<BlendParts>();
  pieces_in(left, t - h, t, parts->from);
  pieces_in(right, t, t + h, parts->to);
  std::vector<Segment> kept;
  for (Segment& s : left.segments) {
    if (s.begin_s >= t - h) continue;
    s.end_s = std::min(s.end_s, t - h);
    kept.push_back(std::move(s));
  }
  left.segments = std::move(kept);
  Segment blend;
  blend.kind = SegmentKind::kBlend;
  blend.begin_s = t - h;
  blend.end_s = t + h;
  blend.blend = std::move(parts);
  blend.unit = "blend";
  left.segments.push_back(std::move(blend));
  std::vector<Segment> rest;
  for (Segment& s : right.segments) {
    if (s.end_s <= t + h) continue;
    s.begin_s = std::max(s.begin_s, t + h);
    rest.push_back(std::move(s));
  }
  right.segments = std::move(rest);
}

}  // namespace

std::string_view root_channel_name(int i) { return kRootNames[i]; }

bool is_angle_channel(int channel) {
  return channel < kDofCount || channel == kDofCount + static_cast<int>(RootChannel::kYaw) ||
         channel >= kDofCount + static_cast<int>(RootChannel::kTilt);
}

int find_root_channel(std::string_view name) {
  for (int i = 0; i < kRootChannelCount; ++i)
    if (kRootNames[i] == name) return i;
  return -1;
}

const Channel& Action::channel(int i) const {
  return i < kDofCount ? dofs[i] : root[i - kDofCount];
}
Channel& Action::channel(int i) { return i < kDofCount ? dofs[i] : root[i - kDofCount]; }

std::string_view channel_name(int i) {
  return i < kDofCount ? dofs()[i].name : root_channel_name(i - kDofCount);
}

std::string_view junction_strategy_name(JunctionStrategy s) {
  return s == JunctionStrategy::kBlend ? "blend" : "transition";
}

bool parse_junction_strategy(std::string_view name, JunctionStrategy& out) {
  if (name == "blend") {
    out = JunctionStrategy::kBlend;
    return true;
  }
  if (name == "transition") {
    out = JunctionStrategy::kTransition;
    return true;
  }
  return false;
}

Status check_duration(double duration_s, std::string_view context) {
  if (duration_s > 0 && duration_s <= kMaxDurationS) return Ok{};
  return fail(std::string(context),
              fmt::format("duration {} s is outside (0, {}] s", duration_s, kMaxDurationS));
}

int max_frames(double fps) { return static_cast<int>(std::floor(kMaxDurationS * fps + 1e-9)) + 1; }

Status check_limits(const Action& action, std::string_view context) {
  for (int d = 0; d < kDofCount; ++d) {
    double lo = 0, hi = 0;
    action.dofs[d].range(0.0, action.duration_s, lo, hi);
    const DofInfo& info = dofs()[d];
    constexpr double kEps = 1e-9;
    if (lo < info.min_deg - kEps)
      return fail(std::string(context), fmt::format("{} reaches {:.3f} deg, below its limit {} deg",
                                                    info.name, lo, info.min_deg));
    if (hi > info.max_deg + kEps)
      return fail(std::string(context), fmt::format("{} reaches {:.3f} deg, above its limit {} deg",
                                                    info.name, hi, info.max_deg));
  }
  for (int i = 0; i < 3; ++i) {
    const int c = kDofCount + static_cast<int>(RootChannel::kTilt) + i;
    double lo = 0, hi = 0;
    action.channel(c).range(0.0, action.duration_s, lo, hi);
    const double lim = kPelvisLimitsDeg[static_cast<std::size_t>(i)];
    if (lo < -lim - 1e-9 || hi > lim + 1e-9)
      return fail(std::string(context),
                  fmt::format("{} reaches [{:.3f}, {:.3f}] deg, outside its limit ±{} deg",
                              channel_name(c), lo, hi, lim));
  }
  return Ok{};
}

Result<Action> splice(std::span<const Cut> cuts, const SpliceOptions& opt, std::string name) {
  if (cuts.empty()) return fail("splice", "no cuts given");
  Action out;
  out.name = std::move(name);
  double cursor = 0.0;
  for (std::size_t i = 0; i < cuts.size(); ++i) {
    const Cut& cut = cuts[i];
    std::string ctx = fmt::format("splice.cuts[{}]", i);
    if (cut.source == nullptr) return fail(ctx, "no source action");
    const Action& src = *cut.source;
    constexpr double kTimeEps = 1e-9;
    if (!(cut.begin_s >= -kTimeEps && cut.end_s <= src.duration_s + kTimeEps &&
          cut.end_s > cut.begin_s))
      return fail(ctx, fmt::format("cut [{}, {}] s is empty or outside '{}' [0, {}] s", cut.begin_s,
                                   cut.end_s, src.name, src.duration_s));

    double dt = cursor - cut.begin_s;
    std::array<Channel, kChannelCount> piece;
    for (int c = 0; c < kChannelCount; ++c) {
      piece[c] = src.channel(c).window(cut.begin_s, cut.end_s).shifted(dt);
      if (i > 0 && is_relative_root(c)) {
        double offset = out.channel(c).segments.back().eval(cursor).value -
                        piece[c].segments.front().eval(cursor).value;
        piece[c] = piece[c].mapped(1.0, 0.0, 1.0, offset);
      }
    }
    std::vector<Label> labels;
    for (const Label& l : src.labels) {
      double b = std::max(l.begin_s, cut.begin_s);
      double e = std::min(l.end_s, cut.end_s);
      if (e > b) labels.push_back({l.action, b + dt, e + dt});
    }

    if (i > 0) {
      Junction junction;
      junction.time_s = cursor;
      std::array<Side, kChannelCount> side;
      for (int c = 0; c < kChannelCount; ++c) {
        side[c].left = out.channel(c).segments.back().eval(cursor);
        side[c].right = piece[c].segments.front().eval(cursor);
        if (std::abs(side[c].left.value - side[c].right.value) > opt.value_tolerance ||
            std::abs(side[c].left.rate - side[c].right.rate) > opt.rate_tolerance)
          junction.repaired.push_back(c);
      }
      if (!junction.repaired.empty() && opt.strategy == JunctionStrategy::kTransition) {
        // Each channel: brake (quadratic, inside its limits) → actionlet → accelerate.
        constexpr double kRampCap = 0.2;
        double mid = 0.2;
        for (int c = 0; c < kDofCount; ++c)
          mid = std::max(mid, kPi * std::abs(side[c].right.value - side[c].left.value) /
                                  (2.0 * opt.max_rate_deg_s));
        double d = opt.transition_s > 0 ? opt.transition_s : 2 * kRampCap + mid;
        if (opt.transition_s > 0 && opt.transition_s < 2 * kRampCap + 0.05)
          return fail(ctx, fmt::format("transition_s {} is shorter than the 0.45 s minimum",
                                       opt.transition_s));
        for (int c = 0; c < kChannelCount; ++c) {
          piece[c] = piece[c].shifted(d);
          double lo = 0, hi = 0;
          channel_limits(c, lo, hi);
          Sample a = side[c].left;
          Sample b = side[c].right;
          Channel& ch = out.channel(c);
          double t0 = cursor;
          double ta = brake_time(a.value, a.rate, lo, hi, kRampCap);
          // Accelerating into b backwards in time is braking from b with the rate reversed.
          double tb = brake_time(b.value, -b.rate, lo, hi, kRampCap);
          Piece pa = brake_piece(t0, ta, a.value, a.rate);
          double va = a.value + a.rate * ta / 2;
          double vb = b.value - b.rate * tb / 2;
          if (ta > 0)
            ch.segments.push_back(make_segment(SegmentKind::kTransition, pa, t0, t0 + ta));
          Piece core;
          core.t0 = t0 + ta;
          core.t1 = t0 + d - tb;
          core.start = va;
          core.amplitude = vb - va;
          core.kind = core.amplitude == 0.0 ? PieceKind::kHold : PieceKind::kProfile;
          ch.segments.push_back(make_segment(
              core.kind == PieceKind::kHold ? SegmentKind::kSilence : SegmentKind::kTransition,
              core, core.t0, core.t1));
          if (tb > 0) {
            Piece pb;
            pb.kind = PieceKind::kHermite;
            pb.t0 = t0 + d - tb;
            pb.t1 = t0 + d;
            pb.start = vb;
            pb.amplitude = b.value - vb;
            pb.rate0 = 0.0;
            pb.rate1 = b.rate;
            ch.segments.push_back(make_segment(SegmentKind::kTransition, pb, pb.t0, pb.t1));
          }
          for (Segment& s : ch.segments)
            if (s.kind == SegmentKind::kTransition && s.unit.empty()) s.unit = "transition";
        }
        for (Label& l : labels) l.begin_s += d, l.end_s += d;
        out.labels.push_back({"transition", cursor, cursor + d});
        junction.inserted_s = d;
        cursor += d;
      } else if (!junction.repaired.empty()) {
        for (int c : junction.repaired) {
          double lo = 0, hi = 0;
          channel_limits(c, lo, hi);
          double h = blend_half_window(out.channel(c), piece[c], cursor, opt.blend_window_s / 2);
          if (h <= 1e-3)
            return fail(ctx, fmt::format("no room to blend {} at t={:.3f} s (use the transition "
                                         "strategy)",
                                         channel_name(c), cursor));
          // Narrow the window until the cross-fade stays inside the range of motion.
          for (;;) {
            Channel l = out.channel(c);
            Channel r = piece[c];
            blend_into(l, r, cursor, h);
            double vlo = 0, vhi = 0;
            l.range(cursor - h, cursor + h, vlo, vhi);
            if ((vlo >= lo - 1e-9 && vhi <= hi + 1e-9) || h < 0.01) {
              out.channel(c) = std::move(l);
              piece[c] = std::move(r);
              break;
            }
            h *= 0.5;
          }
        }
      }
      out.junctions.push_back(std::move(junction));
    }
    for (int c = 0; c < kChannelCount; ++c) append(out.channel(c), std::move(piece[c]));
    for (Label& l : labels) out.labels.push_back(std::move(l));
    cursor += cut.end_s - cut.begin_s;
  }
  out.duration_s = cursor;
  // A channel that ended with an empty right side after blending keeps its segments contiguous.
  Status limits = check_limits(out, "splice");
  if (!limits.ok()) return limits.error();
  return out;
}

Result<Action> insert(const Action& target, const Action& source, double t_begin, double t_end,
                      double t_target, const SpliceOptions& options) {
  if (!(t_target >= 0 && t_target <= target.duration_s))
    return fail("insert", fmt::format("t_target {} s is outside '{}' [0, {}] s", t_target,
                                      target.name, target.duration_s));
  std::vector<Cut> cuts;
  if (t_target > 0) cuts.push_back({&target, 0.0, t_target});
  cuts.push_back({&source, t_begin, t_end});
  if (t_target < target.duration_s) cuts.push_back({&target, t_target, target.duration_s});
  return splice(cuts, options, target.name + "+" + source.name);
}

Result<Action> sequence(std::span<const Action> actions, const SpliceOptions& options) {
  std::vector<Cut> cuts;
  std::string name;
  for (const Action& a : actions) {
    cuts.push_back({&a, 0.0, a.duration_s});
    name += name.empty() ? "" : ",";
    name += a.name;
  }
  return splice(cuts, options, name);
}

}  // namespace farm::sim
