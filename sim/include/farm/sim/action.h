#pragma once
/// \file
/// A built action: 22 joint actions plus root channels on one time axis, with action labels.
/// Actions are combined by cut / paste (paper §3, Tables 1–2) into insertions and sequences;
/// junctions that do not meet the continuity criteria (same angle and same velocity on both sides,
/// i.e. C0 and C1) are repaired by a blend or by a transition actionlet.

#include <array>
#include <span>
#include <string>
#include <vector>

#include <farm/base/result.h>
#include <farm/sim/channel.h>
#include <farm/sim/skeleton.h>

namespace farm::sim {

/// Root channels, in the body's heading frame. Forward/lateral are displacements (m) along the
/// current heading and to its left, up is the flight height added above the ground contact (m),
/// yaw is the heading (deg, positive turns left). Forward, lateral and yaw are relative: a pasted
/// action continues from where the previous one ended. The pelvis channels are absolute angles of
/// the pelvis in the heading frame (deg, ranges kPelvisLimitsDeg): tilt (anterior tilt, positive
/// tips the top of the pelvis forward), obliquity (positive raises its left side) and rotation
/// (positive turns it left of the heading); the trunk and legs hang from the pelvis.
enum class RootChannel {
  kForward = 0,
  kLateral = 1,
  kUp = 2,
  kYaw = 3,
  kTilt = 4,
  kObliquity = 5,
  kRotation = 6
};
inline constexpr int kRootChannelCount = 7;
/// Range of motion of the pelvis channels tilt, obliquity and rotation (deg, symmetric ±).
inline constexpr std::array<double, 3> kPelvisLimitsDeg{30.0, 20.0, 30.0};
/// Longest action, segment, sequence or clip that the sim builds, varies or compiles (s): the
/// corpus spec's `duration_s` maximum. Checked before anything is allocated for it.
inline constexpr double kMaxDurationS = 600.0;
/// Highest frame rate compile() samples at (fps).
inline constexpr double kMaxFps = 1000.0;
/// An error naming `context` unless 0 < duration_s ≤ kMaxDurationS.
Status check_duration(double duration_s, std::string_view context);
/// Frames of kMaxDurationS at `fps` (the frame count compile() gives an action that long): the
/// most a motion file at that rate may announce.
int max_frames(double fps);
/// True for the channels measured in degrees: the 22 DOFs, root.yaw and the pelvis channels.
bool is_angle_channel(int channel);
/// "root.forward", "root.lateral", "root.up", "root.yaw", "root.tilt", "root.obliquity",
/// "root.rotation".
std::string_view root_channel_name(int i);
/// Index of a root channel by name, or -1.
int find_root_channel(std::string_view name);

/// A labelled time span of an action.
struct Label {
  std::string action;  ///< vocabulary name, or "transition"
  double begin_s = 0.0;
  double end_s = 0.0;
};

/// A junction made by splice(): where it is and how it was repaired.
struct Junction {
  double time_s = 0.0;        ///< junction time in the output (start of the transition, if any)
  double inserted_s = 0.0;    ///< duration of the inserted transition (0 for a blend)
  std::vector<int> repaired;  ///< DOF indices (0..21) and 22+root channel that needed repair
};

/// A built action (continuous in time).
struct Action {
  std::string name;
  double duration_s = 0.0;
  std::array<Channel, kDofCount> dofs;
  std::array<Channel, kRootChannelCount> root;
  std::vector<Label> labels;
  std::vector<Junction> junctions;

  /// Channel 0..21 = DOF, 22..28 = root channels (RootChannel order).
  [[nodiscard]] const Channel& channel(int i) const;
  [[nodiscard]] Channel& channel(int i);
};
inline constexpr int kChannelCount = kDofCount + kRootChannelCount;
/// Name of channel i (DOF name or root channel name).
std::string_view channel_name(int i);

/// How splice() repairs a junction that breaks C0/C1.
enum class JunctionStrategy {
  kBlend,       ///< cross-fade the two sides over a window centred on the junction (no time added)
  kTransition,  ///< insert a transition actionlet (Hermite bridge when a side is still moving)
};
/// "blend" / "transition".
std::string_view junction_strategy_name(JunctionStrategy s);
bool parse_junction_strategy(std::string_view name, JunctionStrategy& out);

/// Options of splice().
struct SpliceOptions {
  JunctionStrategy strategy = JunctionStrategy::kTransition;
  double blend_window_s = 0.4;    ///< full width of a blend window
  double transition_s = 0.0;      ///< transition length; 0 = from the largest jump at max_rate
  double max_rate_deg_s = 180.0;  ///< peak joint speed used to size automatic transitions
  double value_tolerance = 1e-6;  ///< C0 criterion (deg, m)
  double rate_tolerance = 1e-6;   ///< C1 criterion (deg/s, m/s)
};

/// A piece [begin_s, end_s] cut from an action.
struct Cut {
  const Action* source = nullptr;
  double begin_s = 0.0;
  double end_s = 0.0;
};

/// Pastes cuts end to end (Table 2: a source time t maps to t_out + (t − begin_s)), repairing
/// every junction that breaks C0/C1. Root forward/lateral/yaw of each cut are offset so they
/// continue. Fails when a cut is empty or out of range, or a repair leaves a joint limit.
Result<Action> splice(std::span<const Cut> cuts, const SpliceOptions& options, std::string name);

/// Paper Table 1–2 insertion: cut [t_begin, t_end] from `source` and paste it into `target` at
/// t_target. Target times t ≥ t_target move to t + (t_end − t_begin) (+ inserted transitions).
Result<Action> insert(const Action& target, const Action& source, double t_begin, double t_end,
                      double t_target, const SpliceOptions& options);

/// Concatenates whole actions (walk → run → jump) with repaired junctions.
Result<Action> sequence(std::span<const Action> actions, const SpliceOptions& options);

/// Checks every DOF of `action` against its range of motion over [0, duration]; the error names
/// the DOF, the extreme value and the limit.
Status check_limits(const Action& action, std::string_view context);

}  // namespace farm::sim
