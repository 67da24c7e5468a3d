#include <farm/pipeline/preview.h>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <farm/base/io.h>
#include <farm/pipeline/video.h>

// OpenCV's headers trip our warnings (-Wconversion, C++20's deprecated enum arithmetic) when
// they are not included as system headers.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wdeprecated-enum-enum-conversion"
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#pragma GCC diagnostic pop

namespace farm::pipeline {
namespace {

using nlohmann::json;

constexpr int kJoints = 15;
constexpr std::array<std::string_view, kJoints> kJointNames = {
    "sacroiliac", "vl5",   "skullbase", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow",
    "r_wrist",    "l_hip", "l_knee",    "l_ankle",    "r_hip",   "r_knee",  "r_ankle"};
constexpr std::array<int, kJoints> kParent = {-1, 0, 1, 1, 3, 4, 1, 6, 7, 0, 9, 10, 0, 12, 13};

enum class Limb { kTrunk, kLeftArm, kRightArm, kLeftLeg, kRightLeg };
constexpr std::array<Limb, kJoints> kLimb = {
    Limb::kTrunk,   Limb::kTrunk,    Limb::kTrunk,    Limb::kLeftArm,  Limb::kLeftArm,
    Limb::kLeftArm, Limb::kRightArm, Limb::kRightArm, Limb::kRightArm, Limb::kLeftLeg,
    Limb::kLeftLeg, Limb::kLeftLeg,  Limb::kRightLeg, Limb::kRightLeg, Limb::kRightLeg};

constexpr int kBonePx = 2;
constexpr int kDotRadiusPx = 3;
// Larger than the dots so that the hollow centre stays clear of the 2 px bones.
constexpr int kRingRadiusPx = 4;
// Sub-pixel drawing: OpenCV takes fixed-point coordinates with this many fractional bits.
constexpr int kShift = 4;
constexpr double kShiftScale = 1 << kShift;

enum class Visibility { kVisible, kOccluded, kOutOfFrame };

struct ManifestEntry {
  std::string id;
  std::string action;
  std::string split;
  std::filesystem::path labels;
  std::filesystem::path video;
};

struct Pose {
  std::array<cv::Point2d, kJoints> uv_px;
  std::array<Visibility, kJoints> visibility;
};

struct ClipLabels {
  int width = 0;
  int height = 0;
  std::vector<Pose> frames;
  std::string spec_hash;
  std::string seed;
};

cv::Scalar bgr(const std::array<std::uint8_t, 3>& rgb) {
  return {double(rgb[2]), double(rgb[1]), double(rgb[0])};
}

cv::Scalar limb_colour(Limb limb) {
  switch (limb) {
    case Limb::kLeftArm:
      return bgr(kLeftArmRgb);
    case Limb::kRightArm:
      return bgr(kRightArmRgb);
    case Limb::kLeftLeg:
      return bgr(kLeftLegRgb);
    case Limb::kRightLeg:
      return bgr(kRightLegRgb);
    case Limb::kTrunk:
      break;
  }
  return bgr(kTrunkRgb);
}

bool plain_file_name(const std::string& s) {
  if (s.empty() || s == "." || s == "..") return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-' || c == '.';
  });
}

Result<std::string> string_field(const json& obj, const char* key, const std::string& ctx) {
  auto it = obj.find(key);
  if (it == obj.end()) return fail(ctx, fmt::format("missing \"{}\"", key));
  if (!it->is_string()) return fail(ctx + "." + key, fmt::format("not a string: {}", it->dump()));
  return it->get<std::string>();
}

Result<std::vector<ManifestEntry>> read_manifest(const std::filesystem::path& dataset_dir) {
  const std::filesystem::path path = dataset_dir / "manifest.jsonl";
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  std::vector<ManifestEntry> entries;
  std::size_t pos = 0;
  int line_no = 0;
  const std::string& s = *text;
  while (pos < s.size()) {
    std::size_t end = s.find('\n', pos);
    if (end == std::string::npos) end = s.size();
    const std::string line = s.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string ctx = fmt::format("{}:{}", path.string(), line_no);
    const json j = json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return fail(ctx, "not a JSON object");
    ManifestEntry e;
    for (auto [key, out] :
         {std::pair{"id", &e.id}, std::pair{"action", &e.action}, std::pair{"split", &e.split}}) {
      Result<std::string> v = string_field(j, key, ctx);
      if (!v.ok()) return v.error();
      *out = std::move(*v);
    }
    if (!plain_file_name(e.action)) {
      return fail(ctx + ".action",
                  fmt::format("\"{}\" is not a plain file name ([A-Za-z0-9_.-])", e.action));
    }
    Result<std::string> labels = string_field(j, "labels", ctx);
    if (!labels.ok()) return labels.error();
    Result<std::string> video = string_field(j, "video", ctx);
    if (!video.ok()) return video.error();
    e.labels = dataset_dir / *labels;
    e.video = dataset_dir / *video;
    entries.push_back(std::move(e));
  }
  if (entries.empty()) return fail(path.string(), "no clips");
  return entries;
}

Result<ClipLabels> read_labels(const std::filesystem::path& path) {
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  const std::string file = path.string();
  const json j = json::parse(*text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return fail(file, "not a JSON object");
  ClipLabels out;
  for (auto [key, value] : {std::pair{"width", &out.width}, std::pair{"height", &out.height}}) {
    auto it = j.find(key);
    if (it == j.end() || !it->is_number_integer() || it->get<std::int64_t>() < 1 ||
        it->get<std::int64_t>() > 16384) {
      return fail(file + "." + key, "missing or not an integer in [1, 16384]");
    }
    *value = it->get<int>();
  }
  if (auto it = j.find("spec_hash"); it != j.end()) {
    out.spec_hash = it->is_string() ? it->get<std::string>() : it->dump();
  }
  if (auto it = j.find("seed"); it != j.end()) out.seed = it->dump();

  auto names = j.find("joints");
  if (names == j.end() || !names->is_array())
    return fail(file + ".joints", "missing or not an array");
  std::array<std::size_t, kJoints> column{};
  for (int k = 0; k < kJoints; ++k) {
    auto found = std::find(names->begin(), names->end(), json(std::string(kJointNames[k])));
    if (found == names->end()) {
      return fail(file + ".joints", fmt::format("no joint \"{}\"", kJointNames[k]));
    }
    column[k] = static_cast<std::size_t>(found - names->begin());
  }

  auto frames = j.find("frames");
  if (frames == j.end() || !frames->is_array() || frames->empty()) {
    return fail(file + ".frames", "missing, empty or not an array");
  }
  for (std::size_t f = 0; f < frames->size(); ++f) {
    const json& fr = (*frames)[f];
    const std::string ctx = fmt::format("{}.frames[{}]", file, f);
    if (!fr.is_object()) return fail(ctx, "not an object");
    if (auto it = fr.find("frame");
        it != fr.end() &&
        (!it->is_number_integer() || it->get<std::int64_t>() != std::int64_t(f))) {
      return fail(ctx + ".frame", fmt::format("is {}, expected {}", it->dump(), f));
    }
    auto uv = fr.find("joints_2d");
    auto vis = fr.find("visibility");
    if (uv == fr.end() || !uv->is_array() || uv->size() != names->size()) {
      return fail(ctx + ".joints_2d", fmt::format("missing or not {} entries", names->size()));
    }
    if (vis == fr.end() || !vis->is_array() || vis->size() != names->size()) {
      return fail(ctx + ".visibility", fmt::format("missing or not {} entries", names->size()));
    }
    Pose pose;
    for (int k = 0; k < kJoints; ++k) {
      const json& p = (*uv)[column[k]];
      if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number() ||
          !std::isfinite(p[0].get<double>()) || !std::isfinite(p[1].get<double>())) {
        return fail(fmt::format("{}.joints_2d[{}]", ctx, column[k]),
                    fmt::format("not a finite [u, v]: {}", p.dump()));
      }
      pose.uv_px[k] = {p[0].get<double>(), p[1].get<double>()};
      const json& v = (*vis)[column[k]];
      const std::string vs = v.is_string() ? v.get<std::string>() : std::string();
      if (vs == "visible") {
        pose.visibility[k] = Visibility::kVisible;
      } else if (vs == "self_occluded" || vs == "occluded_by_scene") {
        pose.visibility[k] = Visibility::kOccluded;
      } else if (vs == "out_of_frame") {
        pose.visibility[k] = Visibility::kOutOfFrame;
      } else {
        return fail(fmt::format("{}.visibility[{}]", ctx, column[k]),
                    fmt::format("unknown visibility {}", v.dump()));
      }
    }
    out.frames.push_back(pose);
  }
  return out;
}

// Continuous pixel coordinates (centres at +0.5) to OpenCV's fixed-point drawing coordinates.
cv::Point to_draw(cv::Point2d uv_px, double sx, double sy) {
  auto fixed = [](double x) {
    return static_cast<int>(std::lround(std::clamp(x, -1.0e5, 1.0e5) * kShiftScale));
  };
  return {fixed(uv_px.x * sx - 0.5), fixed(uv_px.y * sy - 0.5)};
}

void draw_skeleton(cv::Mat& tile, const Pose& pose, double sx, double sy) {
  for (int k = 0; k < kJoints; ++k) {
    const int p = kParent[k];
    if (p < 0 || pose.visibility[k] == Visibility::kOutOfFrame ||
        pose.visibility[p] == Visibility::kOutOfFrame) {
      continue;
    }
    cv::line(tile, to_draw(pose.uv_px[p], sx, sy), to_draw(pose.uv_px[k], sx, sy),
             limb_colour(kLimb[k]), kBonePx, cv::LINE_AA, kShift);
  }
  for (int k = 0; k < kJoints; ++k) {
    if (pose.visibility[k] == Visibility::kOutOfFrame) continue;
    const bool visible = pose.visibility[k] == Visibility::kVisible;
    cv::circle(tile, to_draw(pose.uv_px[k], sx, sy),
               (visible ? kDotRadiusPx : kRingRadiusPx) << kShift, limb_colour(kLimb[k]),
               visible ? cv::FILLED : 1, cv::LINE_AA, kShift);
  }
}

// The frame as a BGR tile of tile_size with the skeleton drawn on it.
Result<cv::Mat> make_tile(const ManifestEntry& clip, const ClipLabels& labels, int frame,
                          cv::Size tile_size) {
  Result<std::vector<std::uint8_t>> rgb = read_video_frame(clip.video, frame);
  if (!rgb.ok()) return rgb.error();
  // The writer pads odd sizes to even ones by repeating the last column/row.
  int w = labels.width;
  int h = labels.height;
  const auto bytes = [](int a, int b) { return static_cast<std::size_t>(a) * b * 3; };
  if (rgb->size() != bytes(w, h)) {
    w += w % 2;
    h += h % 2;
    if (rgb->size() != bytes(w, h)) {
      return fail(clip.video.string(),
                  fmt::format("frame {} has {} bytes, not {} × {} × 3 as labelled in {}", frame,
                              rgb->size(), labels.width, labels.height, clip.labels.string()));
    }
  }
  cv::Mat decoded(h, w, CV_8UC3, rgb->data());
  cv::Mat image;
  cv::cvtColor(decoded(cv::Rect(0, 0, labels.width, labels.height)), image, cv::COLOR_RGB2BGR);
  if (image.size() != tile_size) {
    cv::Mat scaled;
    cv::resize(image, scaled, tile_size, 0, 0, cv::INTER_AREA);
    image = scaled;
  }
  draw_skeleton(image, labels.frames[static_cast<std::size_t>(frame)],
                double(tile_size.width) / labels.width, double(tile_size.height) / labels.height);
  return image;
}

std::uint32_t crc32(std::string_view bytes) {
  std::uint32_t c = 0xffffffffu;
  for (char ch : bytes) {
    c ^= static_cast<std::uint8_t>(ch);
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return c ^ 0xffffffffu;
}

void append_be32(std::string& out, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8)
    out.push_back(static_cast<char>((v >> shift) & 0xff));
}

// PNG tEXt chunks, inserted after IHDR (OpenCV's encoder writes no text).
std::string with_text_chunks(const std::vector<std::uint8_t>& png,
                             const std::vector<std::pair<std::string, std::string>>& text) {
  constexpr std::size_t kAfterIhdr = 8 + 4 + 4 + 13 + 4;
  std::string chunks;
  for (const auto& [key, value] : text) {
    std::string body = "tEXt" + key;
    body.push_back('\0');
    body += value;
    append_be32(chunks, static_cast<std::uint32_t>(body.size() - 4));
    chunks += body;
    append_be32(chunks, crc32(body));
  }
  std::string out(png.begin(), png.begin() + kAfterIhdr);
  out += chunks;
  out.append(png.begin() + kAfterIhdr, png.end());
  return out;
}

Status write_sheet(const std::string& action, const std::vector<const ManifestEntry*>& clips,
                   const std::filesystem::path& out_dir, int frames_per_clip) {
  std::vector<ClipLabels> labels;
  for (const ManifestEntry* clip : clips) {
    Result<ClipLabels> l = read_labels(clip->labels);
    if (!l.ok()) return l.error();
    labels.push_back(std::move(*l));
  }
  const int tw = std::min(labels[0].width, ContactSheetLayout::kMaxTileWidthPx);
  const int th =
      std::max(1, static_cast<int>(std::lround(double(labels[0].height) * tw / labels[0].width)));
  const int cols = frames_per_clip;
  const int rows = static_cast<int>(clips.size());
  constexpr int kGap = ContactSheetLayout::kGapPx;
  constexpr int kCaption = ContactSheetLayout::kCaptionPx;
  cv::Mat sheet(rows * (kCaption + th) + (rows - 1) * kGap, cols * tw + (cols - 1) * kGap, CV_8UC3,
                bgr(kSheetBackgroundRgb));

  std::string seeds;
  for (int r = 0; r < rows; ++r) {
    const ManifestEntry& clip = *clips[static_cast<std::size_t>(r)];
    const ClipLabels& l = labels[static_cast<std::size_t>(r)];
    const int n = static_cast<int>(l.frames.size());
    const int y0 = r * (kCaption + th + kGap);
    std::string caption = fmt::format("{}  {}  frames", clip.id, clip.split);
    for (int c = 0; c < cols; ++c) {
      // Round half up of c·(n−1)/(cols−1), in integers.
      const int frame = cols == 1 ? 0 : (2 * c * (n - 1) + (cols - 1)) / (2 * (cols - 1));
      caption += fmt::format(" {}", frame);
      Result<cv::Mat> tile = make_tile(clip, l, frame, {tw, th});
      if (!tile.ok()) return tile.error();
      tile->copyTo(sheet(cv::Rect(c * (tw + kGap), y0 + kCaption, tw, th)));
    }
    cv::Mat band = sheet(cv::Rect(0, y0, sheet.cols, kCaption));
    cv::putText(band, caption, {4, kCaption - 4}, cv::FONT_HERSHEY_SIMPLEX, 0.35,
                bgr(kSheetCaptionRgb), 1, cv::LINE_AA);
    seeds += fmt::format("{}{}={}", r == 0 ? "" : " ", clip.id, l.seed);
  }

  const std::filesystem::path path = out_dir / (action + ".png");
  std::vector<std::uint8_t> png;
  try {
    if (!cv::imencode(".png", sheet, png, {cv::IMWRITE_PNG_COMPRESSION, 6}) || png.size() < 33) {
      return fail(path.string(), "PNG encoding failed");
    }
  } catch (const std::exception& e) {
    return fail(path.string(), fmt::format("PNG encoding failed: {}", e.what()));
  }
  const std::string bytes = with_text_chunks(png, {{"Software", "actionfarm contact sheet"},
                                                   {"Title", action},
                                                   {"spec_hash", labels[0].spec_hash},
                                                   {"seeds", seeds}});
  return write_file_atomic(path, bytes);
}

}  // namespace

Status write_contact_sheets(const std::filesystem::path& dataset_dir,
                            const std::filesystem::path& out_dir, int max_clips,
                            int frames_per_clip) {
  if (max_clips < 1) return fail("max_clips", fmt::format("{} is < 1", max_clips));
  if (frames_per_clip < 1)
    return fail("frames_per_clip", fmt::format("{} is < 1", frames_per_clip));
  Result<std::vector<ManifestEntry>> manifest = read_manifest(dataset_dir);
  if (!manifest.ok()) return manifest.error();

  std::vector<std::string> order;
  std::map<std::string, std::vector<const ManifestEntry*>> by_action;
  for (const ManifestEntry& e : *manifest) {
    auto [it, inserted] = by_action.try_emplace(e.action);
    if (inserted) order.push_back(e.action);
    if (static_cast<int>(it->second.size()) < max_clips) it->second.push_back(&e);
  }

  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return fail(out_dir.string(), fmt::format("cannot create directory: {}", ec.message()));
  for (const std::string& action : order) {
    if (Status st = write_sheet(action, by_action[action], out_dir, frames_per_clip); !st.ok()) {
      return st;
    }
  }
  return Ok{};
}

Status draw_skeleton_rgb(std::vector<std::uint8_t>& rgb, int width, int height,
                         std::span<const std::string> names,
                         std::span<const std::array<double, 2>> uv_px,
                         std::span<const std::string> visibility) {
  if (rgb.size() != static_cast<std::size_t>(width) * height * 3)
    return fail("draw_skeleton_rgb",
                fmt::format("{} bytes for {}x{} RGB", rgb.size(), width, height));
  if (uv_px.size() != names.size() || visibility.size() != names.size())
    return fail("draw_skeleton_rgb", "names, joints_2d and visibility differ in length");
  Pose pose;
  for (int k = 0; k < kJoints; ++k) {
    const auto it = std::find(names.begin(), names.end(), kJointNames[k]);
    if (it == names.end()) return fail("joints", fmt::format("no joint \"{}\"", kJointNames[k]));
    const std::size_t c = static_cast<std::size_t>(it - names.begin());
    pose.uv_px[k] = {uv_px[c][0], uv_px[c][1]};
    const std::string& v = visibility[c];
    if (v == "visible")
      pose.visibility[k] = Visibility::kVisible;
    else if (v == "self_occluded" || v == "occluded_by_scene")
      pose.visibility[k] = Visibility::kOccluded;
    else if (v == "out_of_frame")
      pose.visibility[k] = Visibility::kOutOfFrame;
    else
      return fail(fmt::format("visibility[{}]", c), fmt::format("unknown visibility '{}'", v));
  }
  cv::Mat image(height, width, CV_8UC3, rgb.data());
  cv::Mat bgr_image;
  cv::cvtColor(image, bgr_image, cv::COLOR_RGB2BGR);
  draw_skeleton(bgr_image, pose, 1.0, 1.0);
  cv::cvtColor(bgr_image, image, cv::COLOR_BGR2RGB);
  return Ok{};
}

}  // namespace farm::pipeline
