// Segmentation of captured DOFs into actionlets and silences, the Eq. 1 fit, re-synthesis and the
// captured action units (farm/sim/mocap.h; the rules are in sim/README.md, "Motion capture").

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <initializer_list>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/sim/action.h>
#include <farm/sim/mocap.h>
#include <farm/sim/profile.h>
#include <farm/sim/skeleton.h>

namespace farm::sim {
namespace {

using ojson = nlohmann::ordered_json;
using Vec2 = glm::dvec2;

// Winter's correction for a 2nd-order Butterworth run twice: (2^(1/2) − 1)^(1/4).
constexpr double kDualPassCorrection = 0.802;
// Shape parameters are searched in this range (the paper's T lies well inside it).
constexpr double kTMin = 0.05;
constexpr double kTMax = 0.95;
// Nelder–Mead iterations of one actionlet fit and its convergence threshold (normalised units).
constexpr int kSimplexIterations = 400;
constexpr double kSimplexTolerance = 1e-7;
// How far (fraction of its nominal length) an actionlet may end before a reversal or start after
// one; the rest of the piece is a silence at the reversal's value.
constexpr double kInward = 0.45;

// ---------------------------------------------------------------------------------------------
// Series helpers.

std::vector<double> central_rate(std::span<const double> x, double fps) {
  const int n = static_cast<int>(x.size());
  std::vector<double> v(x.size(), 0.0);
  if (n < 2) return v;
  for (int k = 0; k < n; ++k) {
    const int a = std::max(0, k - 1), b = std::min(n - 1, k + 1);
    v[static_cast<std::size_t>(k)] =
        (x[static_cast<std::size_t>(b)] - x[static_cast<std::size_t>(a)]) * fps / (b - a);
  }
  return v;
}

// Linear interpolation of x at fractional frame f.
double at_frame(std::span<const double> x, double f) {
  const int n = static_cast<int>(x.size());
  if (f <= 0) return x[0];
  if (f >= n - 1) return x[static_cast<std::size_t>(n - 1)];
  const int k = static_cast<int>(std::floor(f));
  const double w = f - k;
  return (1 - w) * x[static_cast<std::size_t>(k)] + w * x[static_cast<std::size_t>(k + 1)];
}

// ---------------------------------------------------------------------------------------------
// Nelder–Mead on the unit cube (values outside are clamped, with a penalty that keeps the simplex
// inside), for the ≤ 3 free parameters of one actionlet.

template <class F>
std::vector<double> minimise(F&& f, std::vector<double> x0, double step) {
  const std::size_t n = x0.size();
  auto eval = [&](const std::vector<double>& x) {
    std::vector<double> c(x);
    double penalty = 0;
    for (double& v : c) {
      const double clamped = std::clamp(v, 0.0, 1.0);
      penalty += (v - clamped) * (v - clamped);
      v = clamped;
    }
    return f(c) * (1.0 + 1e3 * penalty) + 1e3 * penalty;
  };
  std::vector<std::vector<double>> p(n + 1, x0);
  for (std::size_t i = 0; i < n; ++i) p[i + 1][i] += x0[i] + step <= 1.0 ? step : -step;
  std::vector<double> fv(n + 1);
  for (std::size_t i = 0; i <= n; ++i) fv[i] = eval(p[i]);
  for (int it = 0; it < kSimplexIterations; ++it) {
    std::vector<std::size_t> idx(n + 1);
    for (std::size_t i = 0; i <= n; ++i) idx[i] = i;
    std::sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return fv[a] < fv[b]; });
    const std::size_t best = idx.front(), worst = idx.back(), second = idx[n - 1];
    double spread = 0;
    for (std::size_t i = 0; i <= n; ++i)
      for (std::size_t d = 0; d < n; ++d) spread = std::max(spread, std::abs(p[i][d] - p[best][d]));
    if (spread < kSimplexTolerance) break;
    std::vector<double> centre(n, 0.0);
    for (std::size_t i = 0; i <= n; ++i)
      if (i != worst)
        for (std::size_t d = 0; d < n; ++d) centre[d] += p[i][d] / static_cast<double>(n);
    auto along = [&](double t) {
      std::vector<double> x(n);
      for (std::size_t d = 0; d < n; ++d) x[d] = centre[d] + t * (p[worst][d] - centre[d]);
      return x;
    };
    std::vector<double> r = along(-1.0);
    const double fr = eval(r);
    if (fr < fv[best]) {
      std::vector<double> e = along(-2.0);
      const double fe = eval(e);
      if (fe < fr) {
        p[worst] = e;
        fv[worst] = fe;
      } else {
        p[worst] = r;
        fv[worst] = fr;
      }
    } else if (fr < fv[second]) {
      p[worst] = r;
      fv[worst] = fr;
    } else {
      std::vector<double> c = along(fr < fv[worst] ? -0.5 : 0.5);
      const double fc = eval(c);
      if (fc < std::min(fr, fv[worst])) {
        p[worst] = c;
        fv[worst] = fc;
      } else {
        for (std::size_t i = 0; i <= n; ++i) {
          if (i == best) continue;
          for (std::size_t d = 0; d < n; ++d) p[i][d] = p[best][d] + 0.5 * (p[i][d] - p[best][d]);
          fv[i] = eval(p[i]);
        }
      }
    }
  }
  std::size_t best = 0;
  for (std::size_t i = 1; i <= n; ++i)
    if (fv[i] < fv[best]) best = i;
  std::vector<double> x = p[best];
  for (double& v : x) v = std::clamp(v, 0.0, 1.0);
  return x;
}

// ---------------------------------------------------------------------------------------------
// Segmentation of one series.

// An end of an actionlet, free within [lo, hi] frames: around its nominal frame next to a rest
// (where the filter blurs the start of the motion), inward from a reversal or the clip's edge
// (the gap becomes a silence at the reversal's value: a plateau before turning back).
struct End {
  double frame = 0.0;  // nominal (fractional) frame
  double lo = 0.0;
  double hi = 0.0;
  double value = 0.0;  // angle at this end (a silence's held value, or the data at a reversal)
  [[nodiscard]] bool free() const { return hi > lo; }
};

struct Planned {
  End a, b;
};

// Fits T (and the free ends) of an actionlet from a.value to b.value to the data's velocity.
CapturedSegment fit_actionlet(std::span<const double> x, double fps, const Planned& p) {
  const double h = 1.0 / fps;
  const int n = static_cast<int>(x.size());
  const double amplitude = p.b.value - p.a.value;
  const int k_lo = std::max(1, static_cast<int>(std::ceil(p.a.lo)));
  const int k_hi = std::min(n - 2, static_cast<int>(std::floor(p.b.hi)));
  struct Params {
    double t0, t1, T;
  };
  auto unpack = [&](const std::vector<double>& u) {
    Params q{p.a.frame, p.b.frame, 0.5};
    std::size_t i = 0;
    q.T = kTMin + (kTMax - kTMin) * u[i++];
    if (p.a.free()) q.t0 = p.a.lo + (p.a.hi - p.a.lo) * u[i++];
    if (p.b.free()) q.t1 = p.b.lo + (p.b.hi - p.b.lo) * u[i++];
    return q;
  };
  auto model = [&](const Params& q, double f) {
    const double u = std::clamp((f - q.t0) / (q.t1 - q.t0), 0.0, 1.0);
    return p.a.value + amplitude * profile_displacement(Shape::kHalfSine, q.T, u);
  };
  // Sum of squared differences of central-difference velocities (model and data alike, so the
  // sampling does not bias T), deg²/s².
  auto cost = [&](const Params& q, int* count) {
    double sum = 0;
    int m = 0;
    if (!(q.t1 - q.t0 >= 2.0)) return std::numeric_limits<double>::max() / 4;
    for (int k = k_lo; k <= k_hi; ++k) {
      const double vm = (model(q, k + 1) - model(q, k - 1)) * 0.5 * fps;
      const double vd =
          (x[static_cast<std::size_t>(k + 1)] - x[static_cast<std::size_t>(k - 1)]) * 0.5 * fps;
      sum += (vm - vd) * (vm - vd);
      ++m;
    }
    if (count != nullptr) *count = m;
    return sum;
  };
  std::vector<double> u0;
  // Start from the best T of a coarse grid at the nominal ends.
  double best_T = 0.5, best_cost = std::numeric_limits<double>::max();
  for (double T = 0.1; T < 0.95; T += 0.05) {
    const double c = cost(Params{p.a.frame, p.b.frame, T}, nullptr);
    if (c < best_cost) {
      best_cost = c;
      best_T = T;
    }
  }
  u0.push_back((best_T - kTMin) / (kTMax - kTMin));
  if (p.a.free()) u0.push_back((p.a.frame - p.a.lo) / (p.a.hi - p.a.lo));
  if (p.b.free()) u0.push_back((p.b.frame - p.b.lo) / (p.b.hi - p.b.lo));
  const std::vector<double> u =
      minimise([&](const std::vector<double>& v) { return cost(unpack(v), nullptr); }, u0, 0.1);
  Params q = unpack(u);
  if (!(q.t1 - q.t0 >= 2.0)) q = Params{p.a.frame, p.b.frame, best_T};
  int count = 0;
  const double c = cost(q, &count);
  CapturedSegment s;
  s.actionlet = true;
  s.begin_s = q.t0 * h;
  s.end_s = q.t1 * h;
  s.start_deg = p.a.value;
  s.amplitude_deg = amplitude;
  s.T = q.T;
  s.fit_rms_deg_s = count > 0 ? std::sqrt(c / count) : 0.0;
  return s;
}

std::vector<CapturedSegment> segment_series(std::span<const double> x, double fps,
                                            const SegmentOptions& opt) {
  const int n = static_cast<int>(x.size());
  const double h = 1.0 / fps;
  const double end_s = (n - 1) * h;
  const std::vector<double> s = lowpass_zero_phase(x, fps, opt.cutoff_hz);
  const std::vector<double> vs = central_rate(s, fps);
  const std::vector<double> vr = central_rate(x, fps);

  // Rest frames: runs of smoothed speed under the rest rate lasting at least min_silence_s.
  std::vector<char> hold(x.size(), 0);
  for (int k = 0; k < n;) {
    if (std::abs(vs[static_cast<std::size_t>(k)]) >= opt.rest_rate_deg_s) {
      ++k;
      continue;
    }
    int e = k;
    while (e + 1 < n && std::abs(vs[static_cast<std::size_t>(e + 1)]) < opt.rest_rate_deg_s) ++e;
    if ((e - k) * h >= opt.min_silence_s)
      for (int i = k; i <= e; ++i) hold[static_cast<std::size_t>(i)] = 1;
    k = e + 1;
  }
  // A motion between rests (or an edge) that never travels the dead band is part of the rest.
  for (int k = 0; k < n;) {
    if (hold[static_cast<std::size_t>(k)]) {
      ++k;
      continue;
    }
    int e = k;
    while (e + 1 < n && !hold[static_cast<std::size_t>(e + 1)]) ++e;
    const auto [lo, hi] = std::minmax_element(s.begin() + k, s.begin() + e + 1);
    const double before = k > 0 ? s[static_cast<std::size_t>(k - 1)] : *lo;
    const double after = e + 1 < n ? s[static_cast<std::size_t>(e + 1)] : *lo;
    const double swing = std::max({*hi, before, after}) - std::min({*lo, before, after});
    if (swing < opt.dead_band_deg)
      for (int i = k; i <= e; ++i) hold[static_cast<std::size_t>(i)] = 1;
    k = e + 1;
  }

  // Rest spans with their held value (mean of the data over the span).
  struct Span {
    int a, b;
    double value;
  };
  std::vector<Span> rests;
  for (int k = 0; k < n;) {
    if (!hold[static_cast<std::size_t>(k)]) {
      ++k;
      continue;
    }
    int e = k;
    while (e + 1 < n && hold[static_cast<std::size_t>(e + 1)]) ++e;
    double mean = 0;
    for (int i = k; i <= e; ++i) mean += x[static_cast<std::size_t>(i)];
    rests.push_back({k, e, mean / (e - k + 1)});
    k = e + 1;
  }

  // The filter spreads a start over about half a period of the cutoff; free ends move that far.
  const double free_frames = std::max(2.0, 0.5 * fps / opt.cutoff_hz);
  const int refine = std::max(1, static_cast<int>(std::lround(fps / (8.0 * opt.cutoff_hz))));

  std::vector<Planned> plan;
  std::size_t r = 0;
  for (int k = 0; k < n;) {
    if (hold[static_cast<std::size_t>(k)]) {
      ++k;
      continue;
    }
    int e = k;
    while (e + 1 < n && !hold[static_cast<std::size_t>(e + 1)]) ++e;
    while (r < rests.size() && rests[r].b < k) ++r;
    // Ends of this motion: the rest before (free), the clip start (fixed), likewise after.
    End a, b;
    if (k > 0) {
      const Span& before = rests[r - 1];
      a = {static_cast<double>(k), std::max(before.a + 1.0, k - free_frames),
           std::min<double>(e, k + free_frames), before.value};
    } else {
      a = {0.0, 0.0, 0.0, x[0]};
    }
    if (e < n - 1) {
      const Span& after = rests[r];
      b = {static_cast<double>(e), std::max<double>(k, e - free_frames),
           std::min(after.b - 1.0, e + free_frames), after.value};
    } else {
      b = {static_cast<double>(n - 1), n - 1.0, n - 1.0, x[static_cast<std::size_t>(n - 1)]};
    }
    // Reversals by more than the dead band (hysteresis on the smoothed curve).
    // Until the first direction is known, the lowest and highest values so far are the
    // candidates: a dip of less than the dead band followed by a rise of more than it is a
    // reversal at the bottom of the dip, not part of one long rise.
    std::vector<int> turns;
    int dir = 0, cand = k, lo = k, hi = k;
    for (int i = k + 1; i <= e; ++i) {
      const double v = s[static_cast<std::size_t>(i)];
      if (dir == 0) {
        if (v < s[static_cast<std::size_t>(lo)]) lo = i;
        if (v > s[static_cast<std::size_t>(hi)]) hi = i;
        if (v - s[static_cast<std::size_t>(lo)] >= opt.dead_band_deg) {
          if (lo != k) turns.push_back(lo);
          dir = 1;
          cand = i;
        } else if (s[static_cast<std::size_t>(hi)] - v >= opt.dead_band_deg) {
          if (hi != k) turns.push_back(hi);
          dir = -1;
          cand = i;
        }
        continue;
      }
      const double c = s[static_cast<std::size_t>(cand)];
      if (dir * (v - c) >= 0) {
        cand = i;
      } else if (dir * (c - v) >= opt.dead_band_deg) {
        turns.push_back(cand);
        dir = -dir;
        cand = i;
      }
    }
    // Each reversal moves to the zero crossing of the raw velocity nearest to it (sub-frame).
    std::vector<End> cuts;
    cuts.push_back(a);
    for (int t : turns) {
      double best = t, dist = std::numeric_limits<double>::max();
      for (int i = std::max(k, t - refine); i < std::min(e, t + refine); ++i) {
        const double v0 = vr[static_cast<std::size_t>(i)], v1 = vr[static_cast<std::size_t>(i + 1)];
        if (v0 == 0 || (v0 > 0) != (v1 > 0)) {
          const double f = v0 == v1 ? i : i + v0 / (v0 - v1);
          if (std::abs(f - t) < dist) {
            dist = std::abs(f - t);
            best = f;
          }
        }
      }
      best = std::max(best, cuts.back().frame + 1.0);
      cuts.push_back({best, best, best, at_frame(x, best)});
    }
    if (b.frame <= cuts.back().frame + 1.0 && !turns.empty()) cuts.pop_back();
    cuts.push_back(b);
    for (std::size_t i = 0; i + 1 < cuts.size(); ++i) {
      Planned p{cuts[i], cuts[i + 1]};
      // Ends at a reversal or at the clip's edge may move inward by up to kInward of the piece.
      const double inward = kInward * (p.b.frame - p.a.frame);
      if (!p.a.free()) p.a.hi = p.a.frame + inward;
      if (!p.b.free()) p.b.lo = p.b.frame - inward;
      plan.push_back(p);
    }
    k = e + 1;
  }

  // Fit, then make the pieces contiguous: silences fill the gaps at the held values.
  std::vector<CapturedSegment> out;
  double t = 0.0;
  double value = rests.empty() || rests.front().a > 0 ? x[0] : rests.front().value;
  auto silence_to = [&](double until) {
    if (until - t <= 1e-9) return;
    CapturedSegment q;
    q.begin_s = t;
    q.end_s = until;
    q.start_deg = value;
    out.push_back(q);
    t = until;
  };
  for (const Planned& p : plan) {
    CapturedSegment q = fit_actionlet(x, fps, p);
    q.begin_s = std::max(q.begin_s, t);
    if (q.end_s - q.begin_s < h) q.end_s = q.begin_s + h;
    if (std::abs(q.amplitude_deg) < 1e-9) continue;
    silence_to(q.begin_s);
    q.start_deg = value;
    q.amplitude_deg = p.b.value - value;
    out.push_back(q);
    value += q.amplitude_deg;
    t = q.end_s;
  }
  if (t > end_s - 1e-9 && !out.empty()) {
    // The last actionlet may overrun the clip by its minimum length; pull it back.
    out.back().end_s = end_s;
    if (out.back().end_s - out.back().begin_s < 1e-6) out.pop_back();
  }
  if (out.empty() || out.back().end_s < end_s - 1e-9) {
    t = out.empty() ? 0.0 : out.back().end_s;
    silence_to(end_s);
  }
  return out;
}

Channel channel_of(const std::vector<CapturedSegment>& segs) {
  Channel ch;
  ch.rest = segs.empty() ? 0.0 : segs.front().start_deg;
  for (const CapturedSegment& c : segs) {
    Segment s;
    s.kind = c.actionlet ? SegmentKind::kActionlet : SegmentKind::kSilence;
    s.begin_s = c.begin_s;
    s.end_s = c.end_s;
    s.unit = "captured";
    s.piece.kind = c.actionlet ? PieceKind::kProfile : PieceKind::kHold;
    s.piece.t0 = c.begin_s;
    s.piece.t1 = c.end_s;
    s.piece.start = c.start_deg;
    s.piece.amplitude = c.actionlet ? c.amplitude_deg : 0.0;
    s.piece.T = c.T;
    ch.segments.push_back(std::move(s));
  }
  return ch;
}

// Fills the angle residual of every piece and returns the RMS over the series.
double measure(std::vector<CapturedSegment>& segs, std::span<const double> x, double fps) {
  const Channel ch = channel_of(segs);
  double total = 0;
  for (CapturedSegment& c : segs) {
    double sum = 0;
    int m = 0;
    for (int k = static_cast<int>(std::ceil(c.begin_s * fps - 1e-9));
         k <= static_cast<int>(std::floor(c.end_s * fps + 1e-9)) && k < static_cast<int>(x.size());
         ++k) {
      const double d = ch.eval(k / fps).value - x[static_cast<std::size_t>(k)];
      sum += d * d;
      ++m;
    }
    c.fit_rms_deg = m > 0 ? std::sqrt(sum / m) : 0.0;
  }
  for (std::size_t k = 0; k < x.size(); ++k) {
    const double d = ch.eval(static_cast<double>(k) / fps).value - x[k];
    total += d * d;
  }
  return total;
}

void append_segments(std::vector<SegmentRecord>& out, const std::vector<CapturedSegment>& segs,
                     const std::string& channel, const std::string& action) {
  for (const CapturedSegment& c : segs) {
    SegmentRecord r;
    r.channel = channel;
    r.kind = c.actionlet ? "actionlet" : "silence";
    r.begin_s = c.begin_s;
    r.end_s = c.end_s;
    r.T = c.actionlet ? c.T : 0.0;
    r.shape = c.actionlet ? "half_sine" : "hold";
    r.amplitude = c.amplitude_deg;
    r.unit = "captured";
    r.action = action;
    out.push_back(std::move(r));
  }
}

ChannelDesc channel_desc(int channel, const std::vector<CapturedSegment>& segs) {
  ChannelDesc ch;
  ch.channel = channel;
  ch.start = segs.empty() ? 0.0 : segs.front().start_deg;
  for (const CapturedSegment& c : segs) {
    SegmentDesc s;
    s.kind = c.actionlet ? SegmentKind::kActionlet : SegmentKind::kSilence;
    s.duration_s = c.end_s - c.begin_s;
    s.amplitude = c.actionlet ? c.amplitude_deg : 0.0;
    s.T = c.actionlet ? c.T : 0.5;
    ch.segments.push_back(s);
  }
  return ch;
}

// Segments a series in metres: in centimetres with the degree thresholds read as cm and cm/s
// (dead band `dead_band_cm`), scaled back to metres.
std::vector<CapturedSegment> segment_metres(std::span<const double> x_m, double fps,
                                            const SegmentOptions& opt, double dead_band_cm) {
  std::vector<double> cm(x_m.size());
  for (std::size_t k = 0; k < x_m.size(); ++k) cm[k] = 100.0 * x_m[k];
  SegmentOptions o = opt;
  o.dead_band_deg = dead_band_cm;
  std::vector<CapturedSegment> segs = segment_series(cm, fps, o);
  for (CapturedSegment& c : segs) {
    c.start_deg *= 0.01;
    c.amplitude_deg *= 0.01;
    c.fit_rms_deg_s *= 0.01;
  }
  return segs;
}

// True when a channel's pieces are one hold at 0 (nothing worth storing).
bool trivial(const std::vector<CapturedSegment>& segs) {
  for (const CapturedSegment& c : segs)
    if (c.actionlet || std::abs(c.start_deg) > 1e-12) return false;
  return true;
}

// Horizontal pelvis path of a clip relative to frame 0, turned by −yaw0_deg (x, z per frame).
std::vector<Vec2> horizontal_path(const Clip& c, double yaw0_deg) {
  const double y = deg_to_rad(yaw0_deg);
  std::vector<Vec2> out(static_cast<std::size_t>(c.frames));
  const Vec3 o = c.root.front().position_m;
  for (int k = 0; k < c.frames; ++k) {
    const Vec3 d = c.root[static_cast<std::size_t>(k)].position_m - o;
    // Heading-frame components at yaw0 (forward = (sin, cos), lateral = (cos, −sin)), which are
    // the world z and x of a clip that starts facing yaw 0.
    const double fwd = std::sin(y) * d.x + std::cos(y) * d.z;
    const double lat = std::cos(y) * d.x - std::sin(y) * d.z;
    out[static_cast<std::size_t>(k)] = Vec2(lat, fwd);
  }
  return out;
}

double path_rms(const std::vector<Vec2>& a, const std::vector<Vec2>& b) {
  const std::size_t n = std::min(a.size(), b.size());
  double sum = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const Vec2 d = a[k] - b[k];
    sum += d.x * d.x + d.y * d.y;
  }
  return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
}

}  // namespace

std::vector<double> lowpass_zero_phase(std::span<const double> x, double fps, double cutoff_hz) {
  const int n = static_cast<int>(x.size());
  std::vector<double> out(x.begin(), x.end());
  if (n < 4) return out;
  const double wc = std::tan(kPi * cutoff_hz / fps) / kDualPassCorrection;
  const double k1 = std::sqrt(2.0) * wc, k2 = wc * wc;
  const double a0 = k2 / (1 + k1 + k2), a1 = 2 * a0, a2 = a0;
  const double b1 = 2 * a0 * (1 / k2 - 1), b2 = 1 - (a0 + a1 + a2 + b1);
  const int pad = std::min(n - 1, static_cast<int>(std::lround(3.0 * fps / cutoff_hz)));
  std::vector<double> e(static_cast<std::size_t>(n + 2 * pad));
  for (int i = 0; i < n + 2 * pad; ++i) {
    const int k = i - pad;
    double v;
    if (k < 0)
      v = 2 * x[0] - x[static_cast<std::size_t>(-k)];
    else if (k >= n)
      v = 2 * x[static_cast<std::size_t>(n - 1)] - x[static_cast<std::size_t>(2 * (n - 1) - k)];
    else
      v = x[static_cast<std::size_t>(k)];
    e[static_cast<std::size_t>(i)] = v;
  }
  auto pass = [&](std::vector<double>& v) {
    double x1 = v[0], x2 = v[0], y1 = v[0], y2 = v[0];
    for (double& s : v) {
      const double y = a0 * s + a1 * x1 + a2 * x2 + b1 * y1 + b2 * y2;
      x2 = x1;
      x1 = s;
      y2 = y1;
      y1 = y;
      s = y;
    }
  };
  pass(e);
  std::reverse(e.begin(), e.end());
  pass(e);
  std::reverse(e.begin(), e.end());
  for (int k = 0; k < n; ++k)
    out[static_cast<std::size_t>(k)] = e[static_cast<std::size_t>(k + pad)];
  return out;
}

Channel CaptureFit::channel(int dof) const {
  return channel_of(dofs[static_cast<std::size_t>(dof)]);
}
Channel CaptureFit::yaw_channel() const { return channel_of(yaw); }

const std::vector<CapturedSegment>& CaptureFit::root_segments(RootChannel c) const {
  static const std::vector<CapturedSegment> kNone;
  switch (c) {
    case RootChannel::kForward:
      return forward;
    case RootChannel::kLateral:
      return lateral;
    case RootChannel::kUp:
      return up;
    case RootChannel::kYaw:
      return yaw;
    case RootChannel::kTilt:
      return pelvis[0];
    case RootChannel::kObliquity:
      return pelvis[1];
    case RootChannel::kRotation:
      return pelvis[2];
  }
  return kNone;
}

Channel CaptureFit::root_channel(RootChannel c) const { return channel_of(root_segments(c)); }

int CaptureFit::actionlet_count() const {
  int n = 0;
  for (const auto& d : dofs)
    for (const CapturedSegment& s : d) n += s.actionlet ? 1 : 0;
  return n;
}

Result<CaptureFit> segment_and_fit(const Clip& captured, const SegmentOptions& opt) {
  const std::string ctx = fmt::format("clip '{}'", captured.name);
  if (captured.frames < 2) return fail(ctx, fmt::format("{} frame(s); need ≥ 2", captured.frames));
  if (!(captured.fps > 0)) return fail(ctx, fmt::format("fps = {} must be > 0", captured.fps));
  if (captured.angles_deg.size() != static_cast<std::size_t>(captured.frames) * kDofCount ||
      captured.root.size() != static_cast<std::size_t>(captured.frames))
    return fail(ctx, "angles or root do not match the frame count");
  if (!(opt.cutoff_hz > 0 && opt.cutoff_hz / kDualPassCorrection < 0.5 * captured.fps))
    return fail("segmentation.cutoff_hz",
                fmt::format("{} Hz must be > 0 and its corrected value below the Nyquist rate "
                            "{} Hz",
                            opt.cutoff_hz, 0.5 * captured.fps));
  if (!(opt.dead_band_deg > 0))
    return fail("segmentation.dead_band_deg", fmt::format("{} must be > 0", opt.dead_band_deg));
  if (!(opt.rest_rate_deg_s > 0))
    return fail("segmentation.rest_rate_deg_s", fmt::format("{} must be > 0", opt.rest_rate_deg_s));
  if (!(opt.min_silence_s > 0))
    return fail("segmentation.min_silence_s", fmt::format("{} must be > 0", opt.min_silence_s));
  if (!(opt.up_dead_zone_m >= 0))
    return fail("segmentation.up_dead_zone_m", fmt::format("{} must be ≥ 0", opt.up_dead_zone_m));
  if (!(opt.floor_percentile >= 0 && opt.floor_percentile <= 50))
    return fail("segmentation.floor_percentile",
                fmt::format("{} must be in [0, 50]", opt.floor_percentile));

  CaptureFit fit;
  fit.fps = captured.fps;
  fit.frames = captured.frames;
  const std::size_t n = static_cast<std::size_t>(captured.frames);
  std::vector<double> series(n);
  double total = 0, legs = 0;
  for (int d = 0; d < kDofCount; ++d) {
    for (std::size_t k = 0; k < n; ++k) series[k] = captured.angles_deg[k * kDofCount + d];
    fit.dofs[d] = segment_series(series, captured.fps, opt);
    const double sq = measure(fit.dofs[d], series, captured.fps);
    fit.dof_rms_deg[d] = std::sqrt(sq / static_cast<double>(n));
    total += sq;
    if (d >= 12) legs += sq;
  }
  fit.rms_deg = std::sqrt(total / static_cast<double>(n * kDofCount));
  fit.legs_rms_deg = std::sqrt(legs / static_cast<double>(n * 10));
  for (std::size_t k = 0; k < n; ++k)
    series[k] = captured.root[k].yaw_deg - captured.root[0].yaw_deg;
  fit.yaw = segment_series(series, captured.fps, opt);
  measure(fit.yaw, series, captured.fps);
  for (int p = 0; p < 3; ++p) {
    for (std::size_t k = 0; k < n; ++k) {
      const RootState& r = captured.root[k];
      series[k] = p == 0 ? r.tilt_deg : p == 1 ? r.obliquity_deg : r.rotation_deg;
    }
    fit.pelvis[p] = segment_series(series, captured.fps, opt);
    fit.pelvis_rms_deg[p] =
        std::sqrt(measure(fit.pelvis[p], series, captured.fps) / static_cast<double>(n));
  }
  // Flight height: our model's lowest foot point above the floor, less a dead zone for the noise
  // of a standing foot. The floor is a low percentile, robust to a few frames of a sinking foot.
  std::vector<double> lowest(n);
  for (std::size_t k = 0; k < n; ++k)
    lowest[k] =
        captured.root[k].position_m.y + lowest_foot_height_m(captured.angles(static_cast<int>(k)),
                                                             captured.height_m, captured.root[k]);
  std::vector<double> sorted = lowest;
  const std::size_t q = std::min(
      n - 1, static_cast<std::size_t>(
                 std::floor(opt.floor_percentile / 100.0 * static_cast<double>(n - 1) + 0.5)));
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(q), sorted.end());
  fit.floor_m = sorted[q];
  for (std::size_t k = 0; k < n; ++k) {
    series[k] = std::max(0.0, lowest[k] - fit.floor_m - opt.up_dead_zone_m);
    fit.travel.flight_max_m = std::max(fit.travel.flight_max_m, series[k]);
  }
  fit.up = segment_metres(series, captured.fps, opt, opt.dead_band_deg);
  // A value a hair above the floor would make the root solve think the body flies: such values
  // become 0 (the amplitudes follow, so the pieces stay contiguous).
  {
    double value = 0.0;
    for (CapturedSegment& c : fit.up) {
      c.start_deg = value;
      if (!c.actionlet) continue;
      double end = value + c.amplitude_deg;
      if (end < 1e-3) end = 0.0;
      c.amplitude_deg = end - value;
      if (std::abs(c.amplitude_deg) < 1e-9) {
        c.actionlet = false;
        c.amplitude_deg = 0.0;
      }
      value = end;
    }
  }
  fit.up_rms_m = std::sqrt(measure(fit.up, series, captured.fps) / static_cast<double>(n));
  return fit;
}

Status fit_root_travel(const Clip& captured, CaptureFit& fit, const SegmentOptions& opt) {
  const std::string ctx = fmt::format("clip '{}': root travel", captured.name);
  if (captured.frames != fit.frames || captured.root.size() != static_cast<std::size_t>(fit.frames))
    return fail(ctx,
                fmt::format("the fit has {} frames, the clip {}", fit.frames, captured.frames));
  if (!(opt.travel_dead_band_m > 0))
    return fail("segmentation.travel_dead_band_m",
                fmt::format("{} must be > 0", opt.travel_dead_band_m));
  fit.forward.clear();
  fit.lateral.clear();
  auto compiled = [&]() -> Result<Clip> {
    const Database db = captured_database(fit, "captured", "fit", "", false);
    Result<Action> action = build_action(db, db.actions.front());
    if (!action.ok()) return action.error();
    CompileOptions co;
    co.fps = captured.fps;
    co.height_m = captured.height_m;
    return compile(*action, co);
  };
  const std::size_t n = static_cast<std::size_t>(captured.frames);
  const std::vector<Vec2> want = horizontal_path(captured, captured.root.front().yaw_deg);
  Result<Clip> c = compiled();
  if (!c.ok()) return c.error();
  std::vector<Vec2> got = horizontal_path(*c, 0.0);
  fit.travel.captured_m = glm::length(want.back());
  fit.travel.solved_m = glm::length(got.back());
  fit.travel.solved_rms_m = path_rms(want, got);
  // The root solve adds root.forward/lateral increments along the heading to what the feet give
  // (sim/clip.h), so the difference's increments along the compiled heading are what to add. The
  // solve's starting velocity depends a little on them, hence a few rounds on what remains.
  std::vector<double> fwd(n, 0.0), lat(n, 0.0);
  constexpr int kRounds = 3;
  double best_rms = fit.travel.solved_rms_m;
  std::vector<CapturedSegment> best_forward, best_lateral;
  for (int round = 0; round < kRounds; ++round) {
    double f = 0, l = 0, largest = 0;
    for (std::size_t k = 1; k < n; ++k) {
      const Vec2 d = (want[k] - got[k]) - (want[k - 1] - got[k - 1]);
      const double y = deg_to_rad(0.5 * (c->root[k].yaw_deg + c->root[k - 1].yaw_deg));
      f += std::sin(y) * d.x + std::cos(y) * d.y;
      l += std::cos(y) * d.x - std::sin(y) * d.y;
      fwd[k] += f;
      lat[k] += l;
      largest = std::max({largest, std::abs(fwd[k]), std::abs(lat[k])});
    }
    if (round == 0 && largest < opt.travel_dead_band_m) break;
    const double band_cm = 100.0 * opt.travel_dead_band_m;
    fit.forward = segment_metres(fwd, captured.fps, opt, band_cm);
    fit.lateral = segment_metres(lat, captured.fps, opt, band_cm);
    if (trivial(fit.forward)) fit.forward.clear();
    if (trivial(fit.lateral)) fit.lateral.clear();
    Result<Clip> next = compiled();
    if (!next.ok()) return next.error();
    std::vector<Vec2> next_got = horizontal_path(*next, 0.0);
    const double rms = path_rms(want, next_got);
    // Flight phases carry the stance velocity, so a correction is not always taken 1:1: keep
    // the best round (never worse than the feet alone).
    if (rms >= best_rms) break;
    best_rms = rms;
    best_forward = fit.forward;
    best_lateral = fit.lateral;
    c = std::move(next);
    got = std::move(next_got);
  }
  fit.forward = best_forward;
  fit.lateral = best_lateral;
  fit.travel.compiled_m = glm::length(got.back());
  fit.travel.compiled_rms_m = path_rms(want, got);
  double top = c->root.front().position_m.y;
  for (const RootState& r : c->root) top = std::max(top, r.position_m.y);
  fit.travel.rise_m = top - c->root.front().position_m.y;
  return Ok{};
}

Clip with_segments(const Clip& captured, const CaptureFit& fit) {
  Clip c = captured;
  c.segments.clear();
  for (int d = 0; d < kDofCount; ++d)
    append_segments(c.segments, fit.dofs[d], std::string(dofs()[d].name), captured.name);
  for (int r = 0; r < kRootChannelCount; ++r) {
    const std::vector<CapturedSegment>& segs = fit.root_segments(static_cast<RootChannel>(r));
    if (!segs.empty())
      append_segments(c.segments, segs, std::string(root_channel_name(r)), captured.name);
  }
  return c;
}

Clip resynthesize(const Clip& captured, const CaptureFit& fit) {
  Clip c = with_segments(captured, fit);
  for (int d = 0; d < kDofCount; ++d) {
    const Channel ch = fit.channel(d);
    for (int k = 0; k < c.frames; ++k) {
      const Sample s = ch.eval(k / c.fps);
      c.angles_deg[static_cast<std::size_t>(k) * kDofCount + d] = s.value;
      c.rates_deg_s[static_cast<std::size_t>(k) * kDofCount + d] = s.rate;
    }
  }
  return c;
}

Database captured_database(const CaptureFit& fit, const std::string& action,
                           const std::string& prefix, const std::string& description,
                           bool locomotion) {
  struct Part {
    const char* suffix;
    UnitType type;
    const char* group;
  };
  static constexpr std::array<Part, 6> kParts{{{"l_leg", UnitType::kLimb, "l_leg"},
                                               {"r_leg", UnitType::kLimb, "r_leg"},
                                               {"l_arm", UnitType::kLimb, "l_arm"},
                                               {"r_arm", UnitType::kLimb, "r_arm"},
                                               {"torso", UnitType::kJoint, "torso"},
                                               {"head", UnitType::kJoint, "head"}}};
  Database db;
  ActionDesc a;
  a.name = action;
  a.description = description;
  a.duration_s = (fit.frames - 1) / fit.fps;
  a.locomotion = locomotion;
  for (const Part& p : kParts) {
    UnitDesc u;
    u.name = fmt::format("{}_{}", prefix, p.suffix);
    u.type = p.type;
    for (int d : dof_group(p.group)) u.channels.push_back(channel_desc(d, fit.dofs[d]));
    db.units.push_back(std::move(u));
    a.uses.push_back({db.units.back().name, 0.0, false, 1.0});
  }
  auto group = [&](const char* suffix, std::initializer_list<RootChannel> channels) {
    UnitDesc u;
    u.name = fmt::format("{}_{}", prefix, suffix);
    u.type = UnitType::kGroup;
    for (RootChannel c : channels) {
      const std::vector<CapturedSegment>& segs = fit.root_segments(c);
      // Translation channels that never move are not stored (a walk does not fly).
      if (!is_angle_channel(kDofCount + static_cast<int>(c)) && trivial(segs)) continue;
      if (segs.empty()) continue;
      u.channels.push_back(channel_desc(kDofCount + static_cast<int>(c), segs));
    }
    if (u.channels.empty()) return;
    db.units.push_back(std::move(u));
    a.uses.push_back({db.units.back().name, 0.0, false, 1.0});
  };
  group("heading", {RootChannel::kYaw});
  group("pelvis", {RootChannel::kTilt, RootChannel::kObliquity, RootChannel::kRotation});
  group("travel", {RootChannel::kUp, RootChannel::kForward, RootChannel::kLateral});
  db.actions.push_back(std::move(a));
  return db;
}

std::string database_json(const Database& db, std::string_view description) {
  ojson j;
  j["format"] = "actionfarm.actions";
  j["version"] = kDatabaseVersion;
  j["description"] = std::string(description);
  ojson units = ojson::array();
  for (const UnitDesc& u : db.units) {
    ojson ju;
    ju["name"] = u.name;
    ju["type"] = std::string(unit_type_name(u.type));
    ju["periodic"] = u.periodic;
    ojson chans = ojson::object();
    for (const ChannelDesc& c : u.channels) {
      ojson jc;
      jc["start"] = c.start;
      ojson segs = ojson::array();
      for (const SegmentDesc& s : c.segments) {
        ojson js;
        if (s.kind == SegmentKind::kSilence) {
          js["silence_s"] = s.duration_s;
        } else {
          js["amplitude"] = s.amplitude;
          js["duration_s"] = s.duration_s;
          js["T"] = s.T;
          if (s.shape != Shape::kHalfSine) js["shape"] = std::string(shape_name(s.shape));
        }
        segs.push_back(std::move(js));
      }
      jc["segments"] = std::move(segs);
      chans[std::string(channel_name(c.channel))] = std::move(jc);
    }
    ju["channels"] = std::move(chans);
    units.push_back(std::move(ju));
  }
  j["units"] = std::move(units);
  ojson actions = ojson::array();
  for (const ActionDesc& a : db.actions) {
    ojson ja;
    ja["name"] = a.name;
    ja["description"] = a.description;
    ja["duration_s"] = a.duration_s;
    ja["locomotion"] = a.locomotion;
    if (a.mirror_probability >= 0) ja["mirror_probability"] = a.mirror_probability;
    ojson pose = ojson::object();
    for (int d = 0; d < kDofCount; ++d)
      if (a.pose[d] != 0) pose[std::string(dofs()[d].name)] = a.pose[d];
    ja["pose"] = std::move(pose);
    ojson uses = ojson::array();
    for (const UnitUse& u : a.uses)
      uses.push_back(
          ojson{{"unit", u.unit}, {"at_s", u.at_s}, {"mirror", u.mirror}, {"scale", u.scale}});
    ja["units"] = std::move(uses);
    ojson sync = ojson::array();
    for (const SyncDesc& s : a.sync)
      sync.push_back(ojson{{"follower", s.follower},
                           {"leader", s.leader},
                           {"sh", s.sh},
                           {"phase_s", s.phase_s},
                           {"gain", s.gain},
                           {"offset_deg", s.offset_deg}});
    ja["sync"] = std::move(sync);
    actions.push_back(std::move(ja));
  }
  j["actions"] = std::move(actions);
  return j.dump(1) + "\n";
}

}  // namespace farm::sim
