#pragma once
/// \file
/// The compiled motion: a dense, immutable, frame-major clip of the 22 angles and the root, with
/// the segments and labels it came from. This is what skinning, BVH export and the motion JSON
/// consume. Format of the motion JSON: sim/README.md.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <farm/base/result.h>
#include <farm/sim/action.h>

namespace farm::sim {

/// One segment of one channel, as recorded in the motion JSON.
struct SegmentRecord {
  std::string channel;  ///< DOF or root channel name
  std::string kind;     ///< actionlet, silence, transition, blend
  double begin_s = 0.0;
  double end_s = 0.0;
  double T = 0.0;               ///< Eq. 1 shape parameter (actionlets and transition actionlets)
  std::string shape;            ///< half_sine, minimum_jerk, hermite, hold, blend
  double amplitude = 0.0;       ///< full amplitude of the piece (deg; m for root translation)
  double fraction_begin = 0.0;  ///< part of the piece this segment covers (cut actionlets)
  double fraction_end = 1.0;
  std::string unit;
  std::string action;
};

/// A labelled frame span, end exclusive.
struct FrameLabel {
  std::string action;
  int begin_frame = 0;
  int end_frame = 0;
};

/// The compiled clip. Frame k is at time k / fps.
struct Clip {
  std::string name;
  double fps = 30.0;
  int frames = 0;
  double height_m = kReferenceHeightM;
  std::uint64_t seed = 0;
  bool mutated = false;
  std::vector<double> angles_deg;   ///< frames × 22, frame-major
  std::vector<double> rates_deg_s;  ///< frames × 22, angular velocity
  std::vector<RootState> root;      ///< frames
  std::vector<SegmentRecord> segments;
  std::vector<FrameLabel> labels;

  [[nodiscard]] std::span<const double, kDofCount> angles(int frame) const {
    return std::span<const double, kDofCount>(angles_deg.data() + frame * kDofCount, kDofCount);
  }
};

/// Options of compile().
struct CompileOptions {
  double fps = 30.0;                    ///< > 0
  double height_m = kReferenceHeightM;  ///< body height for root positions, > 0
  std::uint64_t seed = 0;               ///< recorded only
  bool mutated = false;                 ///< recorded only
};

/// Samples `action` at `fps` and solves the root: the heading from root.yaw; the horizontal
/// position from root.forward/lateral plus, whenever the body is on the ground (root.up ≈ 0), the
/// stance foot (the lowest heel/toe point) held fixed; the height so that the lowest foot point
/// touches the ground (y = 0) plus root.up. Feet therefore never sink below the ground plane and
/// do not slide while they carry the body.
Result<Clip> compile(const Action& action, const CompileOptions& options);

/// The 90th percentile of the ground speed (m/s) of the feet while they touch the ground: for each
/// pair of successive frames on which a heel or toe point of a foot is within 5 mm of the ground on
/// both, the slowest such point of that foot (the one it pivots about); 0 when no foot touches.
/// Every action of the vocabulary, authored or mutated, keeps it under kMaxContactSpeedMS at 60 fps
/// (the other 10% are touch-down and lift-off instants).
double contact_speed_p90(const Clip& clip);
/// Upper bound of contact_speed_p90() for every clip the vocabulary makes (m/s, at 60 fps).
inline constexpr double kMaxContactSpeedMS = 0.3;

/// Writes the motion JSON (atomically: temporary file, then rename).
Status write_motion_json(const Clip& clip, const std::filesystem::path& path);
/// Reads a motion JSON written by write_motion_json (angles, root, labels, segments, seed).
Result<Clip> read_motion_json(const std::filesystem::path& path);

}  // namespace farm::sim
