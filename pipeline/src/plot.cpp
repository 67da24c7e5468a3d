#include <farm/pipeline/plot.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <mutex>
#include <span>
#include <string_view>
#include <system_error>

#include <fmt/format.h>
#include <mgl2/mgl.h>

#include <farm/base/io.h>
#include <farm/base/math.h>
#include <farm/sim/skeleton.h>

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;

constexpr int kMaxImagePx = 8192;
constexpr std::array<std::string_view, 4> kDefaultDofs{"l_hip.flexion", "l_knee.flexion",
                                                       "r_hip.flexion", "r_knee.flexion"};
// One colour per plotted DOF (MathGL colour ids), reused cyclically.
constexpr std::array<const char*, 6> kCurveColours{"b", "r", "G", "m", "c", "H"};
constexpr const char* kLeftColour = "{x1F5FD0}";
constexpr const char* kRightColour = "{xD02F1F}";
constexpr const char* kMidColour = "{x202020}";
constexpr const char* kGroundColour = "{x8C6D46}";
constexpr const char* kBoundaryPen = "{x8A8A8A}|2";
// Axis labels: a little smaller than MathGL's default label size, pushed clear of the ticks.
constexpr const char* kXLabelOpt = "size -0.8; value 0.05";
constexpr const char* kYLabelOpt = "size -0.8; value 0.25";
constexpr std::array<const char*, 2> kLabelBands{"{xE6EEFA}", "{xFAF0DC}"};
constexpr const char* kRepairBand = "{xF4CCCC}";
constexpr const char* kSilenceBand = "{xE4EEDC}";

// Sheet: strip margins (px; caption above the box, tick labels and axis label below and left),
// text size, and the band under the ground line for two lines of figure labels.
constexpr double kStripLeftPx = 70.0;
constexpr double kStripRightPx = 24.0;
constexpr double kStripTopPx = 30.0;
constexpr double kStripBottomPx = 54.0;
constexpr double kSheetTextPx = 9.0;
constexpr double kLabelLinePx = 16.0;
constexpr double kLabelBandPx = 40.0;

// MathGL parses TeX-like markup in every string ('_' subscripts, '^', '@', '#', '\').
std::string mgl_text(std::string_view s) {
  std::string out;
  out.reserve(s.size() + 8);
  for (char c : s) {
    if (c == '_' || c == '^' || c == '@' || c == '#' || c == '\\' || c == '{' || c == '}' ||
        c == '%' || c == '&' || c == '$')
      out.push_back('\\');
    out.push_back(c);
  }
  return out;
}

// MathGL prints its warnings unless told not to, and draws with its own thread pool; plots are
// small, and the farm's threads belong to TBB, so MathGL draws on the calling thread.
void quiet_mathgl() {
  static std::once_flag once;
  std::call_once(once, [] {
    mglGraph::SuppressWarn(true);
    mgl_set_num_thr(1);
  });
}

std::uint32_t crc32(std::span<const unsigned char> bytes) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (unsigned char b : bytes) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return c ^ 0xFFFFFFFFu;
}

void put_be32(std::string& out, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<char>((v >> s) & 0xFFu));
}

// A PNG tEXt chunk (keyword, NUL, Latin-1 text), CRC over type and data.
std::string text_chunk(std::string_view keyword, std::string_view text) {
  std::string body = "tEXt";
  body.append(keyword);
  body.push_back('\0');
  body.append(text);
  std::string chunk;
  put_be32(chunk, static_cast<std::uint32_t>(body.size() - 4));
  chunk += body;
  put_be32(chunk, crc32({reinterpret_cast<const unsigned char*>(body.data()), body.size()}));
  return chunk;
}

std::string describe(const sim::Clip& clip) {
  return fmt::format("clip={} seed={} fps={} frames={} height_m={} mutated={}", clip.name,
                     clip.seed, clip.fps, clip.frames, clip.height_m, clip.mutated);
}

// MathGL's warnings as one line (": first; second"), or "" when there are none.
std::string mathgl_message(mglGraph& gr) {
  const char* mess = gr.Message();
  std::string out;
  for (const char* p = mess; p != nullptr && *p != '\0'; ++p) {
    if (*p == '\n') {
      if (!out.empty() && out.back() != ' ') out += "; ";
    } else {
      out.push_back(*p);
    }
  }
  while (!out.empty() && (out.back() == ' ' || out.back() == ';')) out.pop_back();
  return out.empty() ? out : ": " + out;
}

Status check_target(const fs::path& png) {
  fs::path dir = png.parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (!fs::exists(dir, ec))
    return fail(png.string(), fmt::format("directory '{}' does not exist", dir.string()));
  if (!fs::is_directory(dir, ec))
    return fail(png.string(), fmt::format("'{}' is not a directory", dir.string()));
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    return fail(png.string(), fmt::format("directory '{}' is not writable", dir.string()));
  return Ok{};
}

// MathGL writes the image under a temporary name beside the target; the bytes are read back,
// checked, given tEXt metadata and written atomically (temporary, fsync, rename) under `png`.
// Nothing is left behind on failure.
Status write_png(mglGraph& gr, const fs::path& png, const std::string& description) {
  static std::atomic<unsigned> counter{0};
  const std::string target = png.string();
  fs::path tmp = png;
  tmp += fmt::format(".tmp-{}-{}.png", ::getpid(), counter.fetch_add(1));
  gr.WritePNG(tmp.c_str(), "", false);
  std::error_code ec;
  auto remove_tmp = [&] { fs::remove(tmp, ec); };
  if (!fs::is_regular_file(tmp, ec) || fs::file_size(tmp, ec) == 0 || ec) {
    remove_tmp();
    return fail(target, "MathGL wrote no PNG" + mathgl_message(gr));
  }
  Result<std::string> bytes = read_file(tmp);
  remove_tmp();
  if (!bytes.ok()) return fail(target, "cannot read back MathGL output: " + bytes.error().what());
  static constexpr std::string_view kSignature = "\x89PNG\r\n\x1a\n";
  // Signature (8) + IHDR chunk (4 length + 4 type + 13 data + 4 CRC).
  constexpr std::size_t kIhdrEnd = 8 + 25;
  if (bytes->size() < kIhdrEnd || bytes->compare(0, 8, kSignature) != 0 ||
      bytes->compare(12, 4, "IHDR") != 0)
    return fail(target, "MathGL output is not a PNG");
  std::string out = bytes->substr(0, kIhdrEnd);
  out += text_chunk("Software", "actionfarm (farm::pipeline plot, MathGL " MGL_VER_STRING ")");
  out += text_chunk("Description", description);
  out.append(*bytes, kIhdrEnd);
  return write_file_atomic(png, out);
}

Status check_clip(const sim::Clip& clip, const fs::path& png) {
  const std::string ctx = png.string();
  if (clip.frames < 1) return fail(ctx, fmt::format("clip '{}' has no frames", clip.name));
  if (!(clip.fps > 0) || !std::isfinite(clip.fps))
    return fail(ctx, fmt::format("clip '{}': fps = {} must be > 0", clip.name, clip.fps));
  const std::size_t n = static_cast<std::size_t>(clip.frames) * sim::kDofCount;
  if (clip.angles_deg.size() != n || clip.rates_deg_s.size() != n ||
      clip.root.size() != static_cast<std::size_t>(clip.frames))
    return fail(ctx,
                fmt::format("clip '{}': {} frames but {} angles, {} rates, {} root states "
                            "(expected {} × 22 and {})",
                            clip.name, clip.frames, clip.angles_deg.size(), clip.rates_deg_s.size(),
                            clip.root.size(), clip.frames, clip.frames));
  for (int k = 0; k < clip.frames; ++k) {
    for (int d = 0; d < sim::kDofCount; ++d) {
      const std::size_t i = static_cast<std::size_t>(k) * sim::kDofCount + d;
      if (!std::isfinite(clip.angles_deg[i]) || !std::isfinite(clip.rates_deg_s[i]))
        return fail(
            ctx, fmt::format("clip '{}' frame {}: {} is not finite (angle {}, rate {})", clip.name,
                             k, sim::dofs()[d].name, clip.angles_deg[i], clip.rates_deg_s[i]));
    }
    const sim::RootState& r = clip.root[k];
    if (!std::isfinite(r.position_m.x) || !std::isfinite(r.position_m.y) ||
        !std::isfinite(r.position_m.z) || !std::isfinite(r.yaw_deg))
      return fail(ctx, fmt::format("clip '{}' frame {}: root is not finite", clip.name, k));
  }
  return Ok{};
}

Status check_size(int width_px, int height_px, const fs::path& png) {
  if (width_px < 200 || height_px < 150 || width_px > kMaxImagePx || height_px > kMaxImagePx)
    return fail(png.string(), fmt::format("image size {} × {} px is outside 200×150 .. {}×{}",
                                          width_px, height_px, kMaxImagePx, kMaxImagePx));
  return Ok{};
}

struct Range {
  double lo = 0.0;
  double hi = 0.0;
};

// Data range with a margin; a flat signal gets a ±1 window so the axis still has ticks.
Range padded(double lo, double hi, double margin = 0.08) {
  if (!(hi - lo > 1e-9)) return {lo - 1.0, hi + 1.0};
  double pad = (hi - lo) * margin;
  return {lo - pad, hi + pad};
}

double frame_time_s(const sim::Clip& clip, int frame) { return frame / clip.fps; }

const sim::FrameLabel* label_of(const sim::Clip& clip, int frame) {
  for (const sim::FrameLabel& l : clip.labels)
    if (frame >= l.begin_frame && frame < l.end_frame) return &l;
  return nullptr;
}

std::mutex& mathgl_mutex() {
  static std::mutex m;
  return m;
}

// A plot box in pixels, origin top-left.
struct PixelBox {
  double left = 0.0;
  double top = 0.0;
  double right = 0.0;
  double bottom = 0.0;
  [[nodiscard]] double width() const { return right - left; }
  [[nodiscard]] double height() const { return bottom - top; }
};

// Puts the axes box of the following drawing on `box` and sets the font so that capitals are
// `text_px` tall. MathGL's InPlot() shrinks its region by the plot factor (1.55 in 2D) about the
// centre, and scales text with the smaller side of that region (capital height ≈ 0.03125 of it at
// 10 pt); both were measured on MathGL 8.0.
void place_box(mglGraph& gr, const PixelBox& box, int width_px, int height_px, double text_px) {
  constexpr double kPlotFactor = 1.55;
  constexpr double kCapPerRegionAt10Pt = 0.03125;
  const double cx = 0.5 * (box.left + box.right) / width_px;
  const double cy = 1.0 - 0.5 * (box.top + box.bottom) / height_px;
  const double hx = 0.5 * box.width() / width_px * kPlotFactor;
  const double hy = 0.5 * box.height() / height_px * kPlotFactor;
  gr.InPlot(cx - hx, cx + hx, cy - hy, cy + hy, false);
  const double region_px = kPlotFactor * std::max(1.0, std::min(box.width(), box.height()));
  gr.SetFontSizePT(10.0 * text_px / (kCapPerRegionAt10Pt * region_px));
}

// A line of text centred in `box` (the title line of an image).
void header(mglGraph& gr, const PixelBox& box, int width_px, int height_px, double text_px,
            const std::string& text) {
  place_box(gr, box, width_px, height_px, text_px);
  gr.SetRanges(0.0, 1.0, 0.0, 1.0, -1.0, 1.0);
  gr.Puts(mglPoint(0.5, 0.3, 0.0), mgl_text(text).c_str(), ":C", -1);
}

// Band [t0, t1] × [y.lo, y.hi] behind everything else of the panel.
void band(mglGraph& gr, double t0, double t1, Range y, const char* colour) {
  gr.Face(mglPoint(t0, y.lo, -0.9), mglPoint(t1, y.lo, -0.9), mglPoint(t0, y.hi, -0.9),
          mglPoint(t1, y.hi, -0.9), colour);
}

// Legend in one row just above the top-right corner of the current box (Legend(1, 1) puts its
// top-right corner inside the box's; shift it up by `lift_px`).
void legend_above(mglGraph& gr, const PixelBox& box, double lift_px) {
  gr.Legend(1.0, 1.0 + lift_px / std::max(1.0, box.height()), "-", "size -1.2");
}

struct CurvePanel {
  int dof = 0;
  const char* colour = "b";
  bool velocity = false;
  const sim::Clip* compare = nullptr;
  std::string compare_label;
};

void draw_curve_panel(mglGraph& gr, const sim::Clip& clip, const CurvePanel& p, const mglData& t,
                      double t_end, const PixelBox& box, double text_px) {
  const int d = p.dof;
  const std::string_view dof_name = sim::dofs()[d].name;
  const std::vector<double>& src = p.velocity ? clip.rates_deg_s : clip.angles_deg;
  mglData y(clip.frames);
  mglData z(clip.frames);
  z.Fill(0.5, 0.5);  // in front of the bands and grid
  double lo = src[d], hi = src[d];
  for (int k = 0; k < clip.frames; ++k) {
    double v = src[static_cast<std::size_t>(k) * sim::kDofCount + d];
    y.a[k] = v;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  mglData yc(clip.frames), zc(clip.frames);
  zc.Fill(0.6, 0.6);
  if (p.compare != nullptr) {
    const std::vector<double>& c = p.velocity ? p.compare->rates_deg_s : p.compare->angles_deg;
    for (int k = 0; k < clip.frames; ++k) {
      const double v = c[static_cast<std::size_t>(k) * sim::kDofCount + d];
      yc.a[k] = v;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  if (p.velocity) {
    lo = std::min(lo, 0.0);
    hi = std::max(hi, 0.0);
  }
  const Range yr = padded(lo, hi);
  gr.SetRanges(0.0, t_end, yr.lo, yr.hi, -1.0, 1.0);
  gr.SetOrigin(0.0, yr.lo, -0.5);  // grid and axes in front of the bands (z = -0.9)
  gr.SetTicks('x', 0.0);
  gr.SetTicks('y', 0.0);

  // Action labels as alternating bands, named in the angle panel.
  for (std::size_t i = 0; i < clip.labels.size(); ++i) {
    const sim::FrameLabel& l = clip.labels[i];
    double t0 = std::clamp(frame_time_s(clip, l.begin_frame), 0.0, t_end);
    double t1 = std::clamp(frame_time_s(clip, l.end_frame), 0.0, t_end);
    band(gr, t0, t1, yr, kLabelBands[i % kLabelBands.size()]);
    if (!p.velocity) {
      // Neighbouring names alternate between two lines so that short spans do not collide.
      const double down_px = (i % 2 == 0 ? 1.6 : 3.0) * text_px;
      gr.Puts(mglPoint(t0 + 0.005 * t_end, yr.hi - down_px / box.height() * (yr.hi - yr.lo), 0.6),
              mgl_text(l.action).c_str(), ":L{x404040}", -0.9);
    }
  }
  // Repaired spans (transitions, blends) of this DOF.
  std::vector<double> bounds;
  bool repaired = false, silent = false;
  for (const sim::SegmentRecord& s : clip.segments) {
    if (s.channel != dof_name) continue;
    if (s.kind == "transition" || s.kind == "blend") {
      band(gr, std::max(0.0, s.begin_s), std::min(t_end, s.end_s), yr, kRepairBand);
      repaired = true;
    } else if (s.kind == "silence") {
      band(gr, std::max(0.0, s.begin_s), std::min(t_end, s.end_s), yr, kSilenceBand);
      silent = true;
    }
    bounds.push_back(s.begin_s);
    bounds.push_back(s.end_s);
  }
  std::sort(bounds.begin(), bounds.end());
  bounds.erase(std::unique(bounds.begin(), bounds.end(),
                           [](double a, double b) { return std::abs(a - b) < 1e-9; }),
               bounds.end());

  gr.Grid("xy", "{xD8D8D8}");
  gr.Box("k", false);
  gr.Axis(p.velocity ? "x" : "x_");
  gr.Axis("y");
  for (double b : bounds)
    if (b > 1e-9 && b < t_end - 1e-9)
      gr.Line(mglPoint(b, yr.lo, 0.2), mglPoint(b, yr.hi, 0.2), kBoundaryPen);
  if (p.velocity) {
    gr.Line(mglPoint(0.0, 0.0, 0.1), mglPoint(t_end, 0.0, 0.1), "{xA0A0A0}");
    gr.Label('x', "time (s)", 0, kXLabelOpt);
  }
  gr.Label('y', p.velocity ? "velocity (deg/s)" : "angle (deg)", 0, kYLabelOpt);
  const std::string pen = std::string(p.colour) + "2";
  gr.Plot(t, y, z, pen.c_str());
  if (p.compare != nullptr) gr.Plot(t, yc, zc, "r1");

  gr.ClearLegend();
  gr.AddLegend(fmt::format("{} {}", mgl_text(dof_name), p.velocity ? "velocity" : "angle").c_str(),
               pen.c_str());
  gr.AddLegend("segment boundary", kBoundaryPen);
  if (p.compare != nullptr) gr.AddLegend(mgl_text(p.compare_label).c_str(), "r1");
  if (repaired) gr.AddLegend("transition / blend", (std::string(kRepairBand) + "8").c_str());
  if (silent) gr.AddLegend("silence", (std::string(kSilenceBand) + "8").c_str());
  legend_above(gr, box, 2.8 * text_px);
}

enum class Limb { kLeft, kRight, kMid };

Limb limb_of(int joint) {
  std::string_view name = sim::joints()[joint].name;
  if (name.starts_with("l_")) return Limb::kLeft;
  if (name.starts_with("r_")) return Limb::kRight;
  return Limb::kMid;
}

struct Bone {
  Vec3 a;
  Vec3 b;
  Limb limb;
  bool aid = false;  ///< drawing aid, not a bone of the skeleton (the shoulder line)
};

// World positions of one frame as line segments: joint to parent, end sites (head top, hands,
// toes), the heels, and a thin shoulder line.
struct Figure {
  int frame = 0;
  Vec3 root_m{0.0};
  Vec3 head_top_m{0.0};
  std::vector<Bone> bones;
};

Figure pose_figure(const sim::Clip& clip, int frame) {
  std::array<Vec3, sim::kJointCount> pos;
  std::array<Mat3, sim::kJointCount> rot;
  sim::FkJob job{clip.angles(frame), clip.root[frame], clip.height_m, pos, rot};
  job.run();
  Figure f;
  f.frame = frame;
  f.root_m = clip.root[frame].position_m;
  for (int j = 0; j < sim::kJointCount; ++j) {
    int parent = sim::joints()[j].parent;
    if (parent >= 0) f.bones.push_back({pos[parent], pos[j], limb_of(j)});
  }
  auto site = [&](const sim::FootPoint& p) {
    return pos[p.joint] + rot[p.joint] * (p.offset_per_height * clip.height_m);
  };
  for (const sim::FootPoint& e : sim::end_sites())
    f.bones.push_back({pos[e.joint], site(e), limb_of(e.joint)});
  f.head_top_m = site(sim::end_sites()[0]);
  // Ankle to heel and heel to toe, so that the foot reads as a triangle.
  std::array<Vec3, 4> feet;
  job.foot_positions(feet);
  for (int i = 0; i < 4; i += 2) {
    const int ankle = sim::foot_points()[i].joint;
    f.bones.push_back({pos[ankle], feet[i], limb_of(ankle)});
    f.bones.push_back({feet[i], feet[i + 1], limb_of(ankle)});
  }
  // Both shoulders hang from vl5; a line across them makes the torso readable.
  const int ls = sim::find_joint("l_shoulder");
  const int rs = sim::find_joint("r_shoulder");
  if (ls >= 0 && rs >= 0) f.bones.push_back({pos[ls], pos[rs], Limb::kMid, true});
  return f;
}

// min(frames_shown, clip.frames) figures, evenly spaced, first and last frame included.
std::vector<Figure> evenly_spaced_figures(const sim::Clip& clip, int frames_shown) {
  const int n = std::min(frames_shown, clip.frames);
  std::vector<Figure> figures(n);
  for (int i = 0; i < n; ++i) {
    int k = n == 1 ? 0 : static_cast<int>(std::lround(double(i) * (clip.frames - 1) / (n - 1)));
    figures[i] = pose_figure(clip, k);
  }
  return figures;
}

}  // namespace

Status plot_curves(const sim::Clip& clip, const std::filesystem::path& png,
                   const CurvePlotOptions& options) {
  if (Status s = check_clip(clip, png); !s.ok()) return s;
  if (Status s = check_size(options.width_px, options.height_px, png); !s.ok()) return s;
  std::vector<int> chosen = options.dofs;
  if (chosen.empty())
    for (std::string_view n : kDefaultDofs) chosen.push_back(sim::find_dof(n));
  for (std::size_t i = 0; i < chosen.size(); ++i)
    if (chosen[i] < 0 || chosen[i] >= sim::kDofCount)
      return fail(fmt::format("{}: options.dofs[{}]", png.string(), i),
                  fmt::format("DOF index {} is outside 0..{}", chosen[i], sim::kDofCount - 1));
  if (options.compare != nullptr) {
    if (Status s = check_clip(*options.compare, png); !s.ok()) return s;
    if (options.compare->frames != clip.frames || options.compare->fps != clip.fps)
      return fail(
          png.string() + ": options.compare",
          fmt::format("{} frames at {} fps, the plotted clip {} at {}", options.compare->frames,
                      options.compare->fps, clip.frames, clip.fps));
  }
  const int n = static_cast<int>(chosen.size());
  const int cols = n >= 3 ? 2 : 1;
  const int block_rows = (n + cols - 1) / cols;
  const int w = options.width_px;
  const int h = options.height_px;
  // Layout in units of the capital-letter height.
  const double text_px = std::clamp(std::min(w, h) / 90.0, 6.0, 16.0);
  const double header_px = 3.0 * text_px;
  const double left_px = 7.5 * text_px;
  const double right_px = 1.5 * text_px;
  const double legend_px = 3.0 * text_px;
  const double gap_px = 0.8 * text_px;
  const double bottom_px = 4.6 * text_px;
  const double block_h = (h - header_px) / block_rows;
  const double panel_h = (block_h - 2.0 * legend_px - gap_px - bottom_px) / 2.0;
  const double col_w = static_cast<double>(w) / cols;
  if (panel_h < 2.0 * text_px || col_w - left_px - right_px < 10.0 * text_px)
    return fail(png.string(), fmt::format("{} × {} px is too small for {} DOF panels", w, h, n));
  if (Status s = check_target(png); !s.ok()) return s;

  const double t_end = frame_time_s(clip, std::max(1, clip.frames - 1));
  mglData t(clip.frames);
  for (int k = 0; k < clip.frames; ++k) t.a[k] = frame_time_s(clip, k);

  std::lock_guard<std::mutex> lock(mathgl_mutex());
  quiet_mathgl();
  mglGraph gr(0, w, h);
  gr.Clf('w');
  gr.SetTickRotate(false);
  header(gr, {0.0, 0.0, static_cast<double>(w), header_px}, w, h, 1.3 * text_px,
         !options.title.empty()
             ? options.title
             : fmt::format("{}: {} frames at {} fps ({:.2f} s), seed {}{}", clip.name, clip.frames,
                           clip.fps, t_end, clip.seed, clip.mutated ? ", mutated" : ""));
  for (int i = 0; i < n; ++i) {
    const double x0 = (i % cols) * col_w;
    const double y0 = header_px + (i / cols) * block_h;
    for (int v = 0; v < 2; ++v) {
      const double top = y0 + legend_px + v * (panel_h + gap_px + legend_px);
      const PixelBox box{x0 + left_px, top, x0 + col_w - right_px, top + panel_h};
      place_box(gr, box, w, h, text_px);
      draw_curve_panel(
          gr, clip,
          CurvePanel{chosen[i], options.compare ? "b" : kCurveColours[i % kCurveColours.size()],
                     v == 1, options.compare, options.compare_label},
          t, t_end, box, text_px);
    }
  }
  return write_png(gr, png, describe(clip) + " plot=curves");
}

Status plot_sheet(const sim::Clip& clip, const std::filesystem::path& png, int frames_shown) {
  if (Status s = check_clip(clip, png); !s.ok()) return s;
  if (frames_shown < 1)
    return fail(png.string(), fmt::format("frames_shown = {} must be >= 1", frames_shown));
  if (Status s = check_target(png); !s.ok()) return s;

  const std::vector<Figure> figures = evenly_spaced_figures(clip, frames_shown);
  const int n = static_cast<int>(figures.size());
  const double scale = clip.height_m / sim::kReferenceHeightM;

  // Side view: true world Z when the figures are far enough apart on average, else an offset of
  // `side_offset_m` per figure (stated in the caption and on the axis).
  const double min_spacing_m = 0.25 * clip.height_m;
  double side_offset_m = 0.0;
  if (n > 1) {
    double mean_step =
        (figures.back().root_m.z - figures.front().root_m.z) / static_cast<double>(n - 1);
    if (mean_step < min_spacing_m) side_offset_m = min_spacing_m - mean_step;
  }
  // Front view: figure i centred in slot i around the mean root X (lateral travel stays visible).
  double mean_x = 0.0;
  for (const Figure& f : figures) mean_x += f.root_m.x / n;
  double lateral_lo = 0.0, lateral_hi = 0.0, top_m = clip.height_m;
  for (const Figure& f : figures)
    for (const auto& [a, b, limb, aid] : f.bones)
      for (const Vec3& v : {a, b}) {
        lateral_lo = std::min(lateral_lo, v.x - mean_x);
        lateral_hi = std::max(lateral_hi, v.x - mean_x);
        top_m = std::max(top_m, v.y);
      }
  top_m += 0.05 * clip.height_m;
  const double front_slot_m = lateral_hi - lateral_lo + 0.08 * clip.height_m;

  // Every strip has the same plot box (place_box puts the axes exactly there).
  auto strip_box = [&](int strip) {
    const double top = kSheetHeaderPx + strip * kSheetStripPx;
    return PixelBox{kStripLeftPx, top + kStripTopPx, kSheetWidthPx - kStripRightPx,
                    top + kSheetStripPx - kStripBottomPx};
  };
  const double box_w_px = strip_box(0).width();
  const double box_h_px = strip_box(0).height();
  const double height_m_per_px = top_m / (box_h_px - kLabelBandPx);

  // Horizontal extents of the side and front strips of a row of figures [first, last].
  auto side_extent = [&](int first, int last) {
    Range x{1e300, -1e300};
    for (int i = first; i <= last; ++i)
      for (const auto& [a, b, limb, aid] : figures[i].bones)
        for (const Vec3& v : {a, b}) {
          x.lo = std::min(x.lo, v.z + i * side_offset_m);
          x.hi = std::max(x.hi, v.z + i * side_offset_m);
        }
    return Range{x.lo - 0.06 * scale, x.hi + 0.06 * scale};
  };
  auto front_extent = [&](int first, int last) {
    return Range{(first - 0.5) * front_slot_m, (last + 0.5) * front_slot_m};
  };
  // The most figures per row (up to kSheetFiguresPerRow) that still fit at nearly the scale the
  // strip height allows; wide poses (arms out) get more rows instead of tiny figures.
  int per_row = std::min(n, kSheetFiguresPerRow);
  double m_per_px = height_m_per_px;
  for (; per_row >= 1; --per_row) {
    m_per_px = height_m_per_px;
    for (int first = 0; first < n; first += per_row) {
      const int last = std::min(n, first + per_row) - 1;
      const Range side = side_extent(first, last);
      const Range front = front_extent(first, last);
      m_per_px =
          std::max({m_per_px, (side.hi - side.lo) / box_w_px, (front.hi - front.lo) / box_w_px});
    }
    if (m_per_px <= 1.25 * height_m_per_px || per_row == 1) break;
  }
  const int rows = (n + per_row - 1) / per_row;
  const Range y{-kLabelBandPx * m_per_px, (box_h_px - kLabelBandPx) * m_per_px};

  std::lock_guard<std::mutex> lock(mathgl_mutex());
  quiet_mathgl();
  const int height_px = kSheetHeaderPx + rows * 2 * kSheetStripPx;
  mglGraph gr(0, kSheetWidthPx, height_px);
  gr.Clf('w');
  gr.SetTickRotate(false);
  const PixelBox header_box{0.0, 0.0, static_cast<double>(kSheetWidthPx),
                            static_cast<double>(kSheetHeaderPx)};
  header(gr, header_box, kSheetWidthPx, height_px, 1.3 * kSheetTextPx,
         fmt::format("{}: {} of {} frames at {} fps, body height {:.2f} m, seed {}{}", clip.name, n,
                     clip.frames, clip.fps, clip.height_m, clip.seed,
                     clip.mutated ? ", mutated" : ""));

  const std::string side_caption =
      side_offset_m == 0.0
          ? std::string(
                "side view along +X (the body's right side at heading 0): figures at their "
                "true world Z")
          : fmt::format(
                "side view along +X (the body's right side at heading 0): figure i drawn "
                "at Z + {:.2f} m · i so that all fit",
                side_offset_m);
  const std::string side_axis = side_offset_m == 0.0
                                    ? std::string("world Z (m)")
                                    : fmt::format("world Z + {:.2f} m · i (m)", side_offset_m);
  const std::string front_caption = fmt::format(
      "front view along −Z (the body's front at heading 0, its left on the right): world X, "
      "figure i centred at {:.2f} m · i from the mean root X",
      front_slot_m);

  for (int r = 0; r < rows; ++r) {
    const int first = r * per_row;
    const int last = std::min(n, first + per_row) - 1;
    for (int v = 0; v < 2; ++v) {
      const bool side = v == 0;
      const PixelBox box = strip_box(r * 2 + v);
      place_box(gr, box, kSheetWidthPx, height_px, kSheetTextPx);
      const double x_lo = side ? side_extent(first, last).lo : front_extent(first, last).lo;
      const Range x{x_lo, x_lo + box_w_px * m_per_px};
      gr.SetRanges(x.lo, x.hi, y.lo, y.hi, -1.0, 1.0);
      gr.SetOrigin(x.lo, y.lo, -1.0);
      gr.Box("{xA0A0A0}", false);
      gr.SetTicks('y', 0.5, 4, 0.0);
      gr.Axis("y", "{x808080}");
      gr.Label('y', "height Y (m)", 0, kYLabelOpt);
      if (side) {
        gr.SetTicks('x', 0.0);
        gr.Axis("x", "{x808080}");
        gr.Label('x', mgl_text(side_axis).c_str(), 0, kXLabelOpt);
      }
      gr.Puts(mglPoint(x.lo, y.hi + 0.8 * kLabelLinePx * m_per_px, 0.0),
              mgl_text(side ? side_caption : front_caption).c_str(), ":L{x303030}", -1);
      gr.Line(mglPoint(x.lo, 0.0, 0.0), mglPoint(x.hi, 0.0, 0.0),
              (std::string(kGroundColour) + "2").c_str());
      if (r == 0 && side) {
        gr.ClearLegend();
        gr.AddLegend("left limbs", (std::string(kLeftColour) + "2").c_str());
        gr.AddLegend("right limbs", (std::string(kRightColour) + "2").c_str());
        gr.AddLegend("spine, head, shoulder line", (std::string(kMidColour) + "2").c_str());
        gr.AddLegend("ground y = 0", (std::string(kGroundColour) + "2").c_str());
        legend_above(gr, box, 3.3 * kSheetTextPx);
      }
      for (int i = first; i <= last; ++i) {
        const Figure& f = figures[i];
        const double du = side ? i * side_offset_m : i * front_slot_m - mean_x;
        auto at = [&](const Vec3& p, double depth) {
          return mglPoint((side ? p.z : p.x) + du, p.y, depth);
        };
        for (const auto& [a, b, limb, aid] : f.bones) {
          // Seen from the right, right limbs are nearest; left limbs are drawn behind.
          const double depth = limb == Limb::kRight ? 0.6 : limb == Limb::kMid ? 0.4 : 0.2;
          const char* colour = limb == Limb::kLeft    ? kLeftColour
                               : limb == Limb::kRight ? kRightColour
                                                      : kMidColour;
          gr.Line(at(a, depth), at(b, depth), (std::string(colour) + (aid ? "1" : "2")).c_str());
        }
        gr.Mark(at(f.head_top_m, 0.7), (std::string(kMidColour) + "o").c_str());
        const double u = (side ? f.root_m.z : f.root_m.x) + du;
        const double line_m = kLabelLinePx * m_per_px;
        if (side) {
          // Side-view figures can stand close together: frame numbers only, on two levels.
          gr.Puts(mglPoint(u, -(i % 2 == 0 ? 0.9 : 1.9) * line_m, 0.0),
                  fmt::format("{}", f.frame).c_str(), ":C{x303030}", -0.8);
        } else {
          const sim::FrameLabel* label = label_of(clip, f.frame);
          gr.Puts(mglPoint(u, -0.9 * line_m, 0.0),
                  fmt::format("{} | {:.2f} s", f.frame, frame_time_s(clip, f.frame)).c_str(),
                  ":C{x303030}", -0.8);
          gr.Puts(mglPoint(u, -1.9 * line_m, 0.0),
                  mgl_text(label ? label->action : std::string("(no label)")).c_str(),
                  ":C{x505050}", -0.8);
        }
      }
    }
  }
  return write_png(gr, png,
                   describe(clip) + fmt::format(" plot=sheet frames_shown={} rows={}", n, rows));
}

Status plot_views(const sim::Clip& clip, std::span<const CameraView> views,
                  const std::filesystem::path& png, int frames_shown) {
  if (Status s = check_clip(clip, png); !s.ok()) return s;
  if (views.empty()) return fail(png.string(), "no camera views to draw");
  if (frames_shown < 1)
    return fail(png.string(), fmt::format("frames_shown = {} must be >= 1", frames_shown));
  for (std::size_t v = 0; v < views.size(); ++v)
    if (static_cast<int>(views[v].cameras.size()) != clip.frames)
      return fail(png.string(), fmt::format("view {} has {} cameras for {} frames", v,
                                            views[v].cameras.size(), clip.frames));
  if (Status s = check_target(png); !s.ok()) return s;

  const std::vector<Figure> figures = evenly_spaced_figures(clip, frames_shown);
  const int n = static_cast<int>(figures.size());
  constexpr int kColumns = 4;
  constexpr double kPanelWidthPx = 380.0;
  constexpr double kHeaderPx = 40.0;
  constexpr double kCaptionPx = 34.0;
  constexpr double kPadPx = 16.0;
  const int columns = std::min<int>(kColumns, static_cast<int>(views.size()));
  const int rows = (static_cast<int>(views.size()) + columns - 1) / columns;
  double aspect = 0.0;  // the tallest image decides the panel height
  for (const CameraView& v : views)
    aspect = std::max(aspect, double(v.cameras[0].intrinsics.height_px) /
                                  std::max(1, v.cameras[0].intrinsics.width_px));
  const double panel_h = kPanelWidthPx * aspect;
  const int width_px = static_cast<int>(columns * (kPanelWidthPx + 2 * kPadPx));
  const int height_px = static_cast<int>(kHeaderPx + rows * (panel_h + kCaptionPx + 2 * kPadPx));
  if (Status s = check_size(width_px, height_px, png); !s.ok()) return s;

  std::lock_guard<std::mutex> lock(mathgl_mutex());
  quiet_mathgl();
  mglGraph gr(0, width_px, height_px);
  gr.Clf('w');
  header(gr, PixelBox{0.0, 0.0, double(width_px), kHeaderPx}, width_px, height_px,
         1.3 * kSheetTextPx,
         fmt::format("{}: {} camera views, {} frames each, earliest lightest", clip.name,
                     views.size(), n));
  for (std::size_t v = 0; v < views.size(); ++v) {
    const int col = static_cast<int>(v) % columns;
    const int row = static_cast<int>(v) / columns;
    const camera::Intrinsics& in0 = views[v].cameras[0].intrinsics;
    const double w = in0.width_px, h = in0.height_px;
    const double left = col * (kPanelWidthPx + 2 * kPadPx) + kPadPx;
    const double top = kHeaderPx + row * (panel_h + kCaptionPx + 2 * kPadPx) + kPadPx;
    const PixelBox box{left, top, left + kPanelWidthPx, top + kPanelWidthPx * h / w};
    place_box(gr, box, width_px, height_px, kSheetTextPx);
    // Image coordinates: u to the right, v down (drawn as −v so that the image is upright).
    gr.SetRanges(0.0, w, -h, 0.0, -1.0, 1.0);
    gr.Face(mglPoint(0.0, -h, -0.5), mglPoint(w, -h, -0.5), mglPoint(0.0, 0.0, -0.5),
            mglPoint(w, 0.0, -0.5), "{xF4F4F4}");
    gr.Box("{x707070}", false);
    for (int i = 0; i < n; ++i) {
      const camera::Camera& cam = views[v].cameras[figures[i].frame];
      // Later frames darker.
      const double shade = n == 1 ? 0.0 : 0.65 * (1.0 - double(i) / (n - 1));
      for (const auto& [a, b, limb, aid] : figures[i].bones) {
        camera::Projected pa = cam.project(a);
        camera::Projected pb = cam.project(b);
        if (!pa.in_front || !pb.in_front) continue;
        auto mix = [&](int base) {
          return static_cast<int>(std::lround(base + (255 - base) * shade));
        };
        int r = 0x20, g = 0x20, bl = 0x20;
        if (limb == Limb::kLeft) r = 0x1F, g = 0x5F, bl = 0xD0;
        if (limb == Limb::kRight) r = 0xD0, g = 0x2F, bl = 0x1F;
        const std::string pen =
            fmt::format("{{x{:02X}{:02X}{:02X}}}{}", mix(r), mix(g), mix(bl), aid ? "" : "2");
        gr.Line(mglPoint(pa.pixel.x, -pa.pixel.y, 0.0), mglPoint(pb.pixel.x, -pb.pixel.y, 0.0),
                pen.c_str());
      }
    }
    const PixelBox caption{left, box.bottom + 4.0, left + kPanelWidthPx,
                           box.bottom + 4.0 + kCaptionPx};
    place_box(gr, caption, width_px, height_px, kSheetTextPx);
    gr.SetRanges(0.0, 1.0, 0.0, 1.0, -1.0, 1.0);
    gr.Puts(mglPoint(0.5, 0.5, 0.0), mgl_text(views[v].caption).c_str(), ":C", -1);
  }
  return write_png(gr, png, describe(clip) + "; plot: camera views");
}

Status plot_panels(std::span<const BarPanel> panels, const std::string& title,
                   const std::filesystem::path& png) {
  if (Status s = check_target(png); !s.ok()) return s;
  if (panels.empty()) return fail(png.string(), "no panels");
  for (const BarPanel& p : panels) {
    if (!p.categories.empty() && p.categories.size() != p.values.size())
      return fail(png.string(), fmt::format("panel '{}': {} categories, {} values", p.title,
                                            p.categories.size(), p.values.size()));
    if (p.categories.empty() && (p.bins < 1 || !(p.lo < p.hi)))
      return fail(png.string(),
                  fmt::format("panel '{}': bins {} over [{}, {}]", p.title, p.bins, p.lo, p.hi));
  }
  constexpr int kColumns = 3;
  constexpr double kWidthPx = 1500, kHeaderPx = 50, kPanelHPx = 330, kPad = 60;
  const int rows = (static_cast<int>(panels.size()) + kColumns - 1) / kColumns;
  const int width_px = static_cast<int>(kWidthPx);
  const int height_px = static_cast<int>(kHeaderPx + rows * kPanelHPx);
  std::lock_guard<std::mutex> lock(mathgl_mutex());
  quiet_mathgl();
  mglGraph gr(0, width_px, height_px);
  gr.Clf('w');
  header(gr, PixelBox{0.0, 0.0, kWidthPx, kHeaderPx}, width_px, height_px, 1.3 * kSheetTextPx,
         title);
  const double panel_w = kWidthPx / kColumns;
  for (std::size_t i = 0; i < panels.size(); ++i) {
    const BarPanel& p = panels[i];
    const int col = static_cast<int>(i) % kColumns, row = static_cast<int>(i) / kColumns;
    // Bars: heights per category, or histogram counts.
    std::vector<double> h;
    std::vector<std::string> names = p.categories;
    if (!p.categories.empty()) {
      h = p.values;
    } else {
      h.assign(static_cast<std::size_t>(p.bins), 0.0);
      for (double v : p.values) {
        const int b =
            std::clamp(static_cast<int>((v - p.lo) / (p.hi - p.lo) * p.bins), 0, p.bins - 1);
        h[static_cast<std::size_t>(b)] += 1.0;
      }
    }
    const double top = std::max(1e-9, *std::max_element(h.begin(), h.end())) * 1.1;
    const bool rotate = names.size() > 6;  // long category lists get two lines of names
    const PixelBox box{col * panel_w + kPad, kHeaderPx + row * kPanelHPx + 30,
                       (col + 1) * panel_w - 20,
                       kHeaderPx + (row + 1) * kPanelHPx - (rotate ? 90 : 50)};
    place_box(gr, box, width_px, height_px, kSheetTextPx);
    const double n = static_cast<double>(h.size());
    const double x0 = names.empty() ? p.lo : 0.0, x1 = names.empty() ? p.hi : n;
    gr.SetRanges(x0, x1, 0.0, top, -1.0, 1.0);
    const double step = (x1 - x0) / n;
    for (std::size_t b = 0; b < h.size(); ++b) {
      const double bd = static_cast<double>(b);
      const double a = x0 + bd * step + 0.1 * step, c = x0 + (bd + 1) * step - 0.1 * step;
      if (h[b] > 0)
        gr.Face(mglPoint(a, 0.0, 0.0), mglPoint(c, 0.0, 0.0), mglPoint(a, h[b], 0.0),
                mglPoint(c, h[b], 0.0), "{x4C72B0}");
    }
    gr.Box("{x707070}", false);
    if (names.empty()) {
      gr.Axis("x");
    } else {
      for (std::size_t b = 0; b < names.size(); ++b)
        gr.Puts(mglPoint(x0 + (static_cast<double>(b) + 0.5) * step,
                         (rotate && b % 2 == 1 ? -0.13 : -0.05) * top, 0.0),
                mgl_text(names[b]).c_str(), ":C", -1);  // long lists: names on two staggered lines
    }
    gr.Axis("y");
    gr.Puts(mglPoint(0.5 * (x0 + x1), 1.04 * top, 0.0), mgl_text(p.title).c_str(), ":C", -1);
    if (!p.x_label.empty() && names.empty()) gr.Label('x', mgl_text(p.x_label).c_str(), 0);
  }
  return write_png(gr, png, "plot: " + title);
}

}  // namespace farm::pipeline

namespace farm::pipeline {

Status plot_ranges(const RangePlot& plot, const std::filesystem::path& png) {
  if (Status s = check_target(png); !s.ok()) return s;
  const std::size_t n = plot.categories.size();
  if (n == 0) return fail(png.string(), "no categories");
  if (plot.series.empty()) return fail(png.string(), "no series");
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const RangeSeries& s : plot.series) {
    if (s.lo.size() != n || s.mid.size() != n || s.hi.size() != n)
      return fail(png.string(), fmt::format("series '{}': {}/{}/{} values for {} categories",
                                            s.label, s.lo.size(), s.mid.size(), s.hi.size(), n));
    for (std::size_t i = 0; i < n; ++i)
      for (double v : {s.lo[i], s.mid[i], s.hi[i]})
        if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  }
  if (!(lo <= hi)) lo = 0.0, hi = 1.0;
  const Range y = padded(std::min(lo, 0.0), hi);
  constexpr int kWidthPx = 1400, kHeightPx = 560;
  constexpr double kHeaderPx = 50, kLeftPx = 90, kRightPx = 30, kBottomPx = 90, kTopPx = 40;
  std::lock_guard<std::mutex> lock(mathgl_mutex());
  quiet_mathgl();
  mglGraph gr(0, kWidthPx, kHeightPx);
  gr.Clf('w');
  header(gr, PixelBox{0.0, 0.0, double(kWidthPx), kHeaderPx}, kWidthPx, kHeightPx,
         1.3 * kSheetTextPx, plot.title);
  const PixelBox box{kLeftPx, kHeaderPx + kTopPx, kWidthPx - kRightPx, kHeightPx - kBottomPx};
  place_box(gr, box, kWidthPx, kHeightPx, kSheetTextPx);
  const double x1 = static_cast<double>(n);
  gr.SetRanges(0.0, x1, y.lo, y.hi, -1.0, 1.0);
  // Category bands alternate so that each action's pair reads as one group.
  for (std::size_t i = 0; i < n; i += 2)
    band(gr, static_cast<double>(i), static_cast<double>(i) + 1.0, y, "{xF2F2F2}");
  const double m = static_cast<double>(plot.series.size());
  const double slot = 0.8 / m;
  for (std::size_t k = 0; k < plot.series.size(); ++k) {
    const RangeSeries& s = plot.series[k];
    // Legend: a coloured bar by name in the free band above the box.
    const double lx = x1 * (0.70 + 0.15 * static_cast<double>(k));
    const double ly = y.hi + (y.hi - y.lo) * 0.04;
    gr.Face(mglPoint(lx, ly, 0.0), mglPoint(lx + 0.02 * x1, ly, 0.0),
            mglPoint(lx, ly + (y.hi - y.lo) * 0.035, 0.0),
            mglPoint(lx + 0.02 * x1, ly + (y.hi - y.lo) * 0.035, 0.0), s.colour.c_str());
    gr.Puts(mglPoint(lx + 0.025 * x1, ly + (y.hi - y.lo) * 0.017, 0.0), mgl_text(s.label).c_str(),
            ":L", -1);
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::isfinite(s.lo[i]) || !std::isfinite(s.hi[i])) continue;
      const double a = static_cast<double>(i) + 0.1 + slot * static_cast<double>(k) + 0.1 * slot;
      const double b = a + 0.8 * slot;
      double l = s.lo[i], h = s.hi[i];
      if (h - l < 0.004 * (y.hi - y.lo)) {  // a zero-width range still shows
        const double c = 0.5 * (l + h);
        l = c - 0.002 * (y.hi - y.lo);
        h = c + 0.002 * (y.hi - y.lo);
      }
      gr.Face(mglPoint(a, l, 0.0), mglPoint(b, l, 0.0), mglPoint(a, h, 0.0), mglPoint(b, h, 0.0),
              s.colour.c_str());
      if (std::isfinite(s.mid[i]))
        gr.Line(mglPoint(a - 0.02 * slot, s.mid[i], 0.2), mglPoint(b + 0.02 * slot, s.mid[i], 0.2),
                "k3");
    }
  }
  gr.Box("{x707070}", false);
  gr.Axis("y");
  if (!plot.y_label.empty()) gr.Label('y', mgl_text(plot.y_label).c_str(), 0, kYLabelOpt);
  const bool stagger = n > 8;
  for (std::size_t i = 0; i < n; ++i)
    gr.Puts(mglPoint(static_cast<double>(i) + 0.5,
                     y.lo - (y.hi - y.lo) * (stagger && i % 2 == 1 ? 0.13 : 0.06), 0.0),
            mgl_text(plot.categories[i]).c_str(), ":C", -1);
  return write_png(gr, png, "plot: " + plot.title);
}

Status plot_matrix(const std::string& title, std::span<const std::string> rows,
                   std::span<const std::string> cols, std::span<const int> counts,
                   const std::filesystem::path& png) {
  if (Status s = check_target(png); !s.ok()) return s;
  if (rows.empty() || cols.empty()) return fail(png.string(), "no rows or columns");
  if (counts.size() != rows.size() * cols.size())
    return fail(png.string(), fmt::format("{} counts for {} × {} cells", counts.size(), rows.size(),
                                          cols.size()));
  const double nr = static_cast<double>(rows.size()), nc = static_cast<double>(cols.size());
  constexpr double kCellPx = 64, kHeaderPx = 50, kLeftPx = 150, kBottomPx = 110, kPadPx = 30;
  const int width_px = static_cast<int>(std::max(700.0, kLeftPx + nc * kCellPx + kPadPx));
  const int height_px = static_cast<int>(kHeaderPx + nr * kCellPx + kBottomPx);
  std::lock_guard<std::mutex> lock(mathgl_mutex());
  quiet_mathgl();
  mglGraph gr(0, width_px, height_px);
  gr.Clf('w');
  header(gr, PixelBox{0.0, 0.0, double(width_px), kHeaderPx}, width_px, height_px,
         1.3 * kSheetTextPx, title);
  const PixelBox box{kLeftPx, kHeaderPx, kLeftPx + nc * kCellPx, kHeaderPx + nr * kCellPx};
  place_box(gr, box, width_px, height_px, kSheetTextPx);
  gr.SetRanges(0.0, nc, 0.0, nr, -1.0, 1.0);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    int total = 0;
    for (std::size_t c = 0; c < cols.size(); ++c) total += counts[r * cols.size() + c];
    const double y0 = nr - static_cast<double>(r) - 1.0;  // first row on top
    for (std::size_t c = 0; c < cols.size(); ++c) {
      const int v = counts[r * cols.size() + c];
      const double share = total > 0 ? double(v) / total : 0.0;
      // White to a deep blue by the share of the row.
      auto ch = [&](int full) { return static_cast<int>(std::lround(255 + (full - 255) * share)); };
      const std::string fill = fmt::format("{{x{:02X}{:02X}{:02X}}}", ch(0x21), ch(0x5B), ch(0xA8));
      const double x0 = static_cast<double>(c);
      gr.Face(mglPoint(x0, y0, 0.0), mglPoint(x0 + 1.0, y0, 0.0), mglPoint(x0, y0 + 1.0, 0.0),
              mglPoint(x0 + 1.0, y0 + 1.0, 0.0), fill.c_str());
      gr.Puts(mglPoint(x0 + 0.5, y0 + 0.5, 0.5), fmt::format("{}", v).c_str(),
              share > 0.5 ? "w:C" : "k:C", -1);
    }
    gr.Puts(mglPoint(-0.08, y0 + 0.5, 0.0), mgl_text(rows[r]).c_str(), ":R", -1);
  }
  for (std::size_t c = 0; c < cols.size(); ++c)
    gr.Puts(
        mglPoint(static_cast<double>(c) + 0.5, cols.size() > 6 && c % 2 == 1 ? -0.55 : -0.25, 0.0),
        mgl_text(cols[c]).c_str(), ":C", -1);
  gr.Puts(mglPoint(0.5 * nc, -0.95, 0.0), "predicted", ":C", -1);
  gr.Box("{x707070}", false);
  return write_png(gr, png, "plot: " + title);
}

}  // namespace farm::pipeline
