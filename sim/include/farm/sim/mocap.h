#pragma once
/// \file
/// Actionlets from motion capture: a general BVH reader, retargeting onto the 22-DOF model with a
/// JSON name map, segmentation of every DOF into actionlets and silences at its zero-velocity
/// points (Eq. 4–5), a least-squares fit of the Eq. 1 profile to each actionlet, and the fitted
/// actionlets as action units of the database format. The maths, the filter, the thresholds and
/// the measured errors are in sim/README.md, "Motion capture".
///
/// Everything here is a pure function of its inputs: no threads, no global state except the
/// compiled-in maps, which are immutable. Errors are values (`Result`) naming file, line and
/// column (reader), the map field (maps) or the DOF (segmentation).

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <farm/base/math.h>
#include <farm/base/result.h>
#include <farm/sim/channel.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/skeleton.h>

namespace farm::sim {

// ---------------------------------------------------------------------------------------------
// General BVH reader.

/// What one value of a BVH frame line drives.
enum class BvhChannel : std::uint8_t {
  kXposition,
  kYposition,
  kZposition,
  kXrotation,
  kYrotation,
  kZrotation
};

/// One ROOT or JOINT of a BVH hierarchy.
struct BvhJoint {
  std::string name;
  int parent = -1;                   ///< index into BvhMotion::joints, -1 for the root
  Vec3 offset{0.0};                  ///< from the parent, file units
  std::vector<BvhChannel> channels;  ///< in file order; rotations apply in this order
  int first_value = 0;               ///< index of its first value on a frame line
  bool has_end_site = false;
  Vec3 end_site{0.0};  ///< End Site offset, file units (valid when has_end_site)
  int line = 0;        ///< line of its ROOT/JOINT keyword (ASF: of the bone's `begin`)
  /// Orientation of the frame the rotation channels act in: the local rotation is
  /// `axis · R(channels) · axisᵀ`. Identity for BVH (and then not applied at all, so BVH poses
  /// are bit-identical); an ASF bone's `axis` (sim/README.md, "ASF/AMC").
  Mat3 axis{1.0};
};

/// Whether the first frame is a T-pose inserted by the converter (the cgspeed CMU files do it).
enum class FirstFrame {
  kAuto,  ///< skip it when it looks inserted (see sim/README.md, "Motion capture")
  kSkip,
  kKeep
};

/// Options of the reader.
struct BvhReadOptions {
  double scale_m = 0.0;  ///< metres per file unit, > 0; 0 = detect from the rest height
  FirstFrame first_frame = FirstFrame::kAuto;
};

/// A BVH file as read: the hierarchy and the channel values of every kept frame.
struct BvhMotion {
  std::string source;            ///< file name used in messages
  std::vector<BvhJoint> joints;  ///< file (depth-first, parent-first) order
  int value_count = 0;           ///< values per frame line
  int frames = 0;                ///< kept frames
  double fps = 0.0;              ///< 1 / Frame Time, snapped to an integer within 1e-4 relative
  std::vector<double> values;    ///< frames × value_count: file units and degrees
  double scale_m = 1.0;          ///< metres per file unit (given or detected)
  std::string unit;              ///< "given", "metres", "centimetres", "millimetres", "inches",
                                 ///< "CMU units"
  double rest_height_units = 0;  ///< height of the rest pose (joints and End Sites), file units
  bool skipped_first_frame = false;
  std::string format = "BVH";  ///< "BVH" or "ASF/AMC" (what was read)

  /// Joint index by name, or -1.
  [[nodiscard]] int find(std::string_view name) const;
  /// The values of kept frame k (precondition 0 ≤ k < frames).
  [[nodiscard]] std::span<const double> frame(int k) const;
};

/// Parses any BVH: any hierarchy, any rotation order per joint (including 6-channel joints),
/// End Sites, LF, CRLF or CR line endings, one frame per line. Errors read
/// "<source>:<line>:<column>: <what>". Allocation failure is reported, never thrown.
Result<BvhMotion> parse_bvh_motion(std::string_view text, std::string_view source,
                                   const BvhReadOptions& options = {});
/// Reads a file and parses it; `source` is the path.
Result<BvhMotion> read_bvh_motion(const std::filesystem::path& path,
                                  const BvhReadOptions& options = {});

/// World rest positions (all channels 0) of every joint, file units.
std::vector<Vec3> bvh_rest_positions(const BvhMotion& motion);
/// World rotation and position (file units) of every joint on frame k. Sizes: joints.size().
void bvh_pose(const BvhMotion& motion, int frame, std::span<Mat3> out_world_from_joint,
              std::span<Vec3> out_position);

// ---------------------------------------------------------------------------------------------
// ASF/AMC (Acclaim) reader: the skeleton (.asf) and its motion (.amc) as a BvhMotion.

/// Options of the ASF/AMC reader.
struct AsfReadOptions {
  double fps = 120.0;    ///< frame rate, > 0 (AMC files state none; CMU and HDM05 are 120 fps)
  double scale_m = 0.0;  ///< metres per file unit, > 0; 0 = from `:units length` (0.0254 / length)
};

/// Limits of the ASF/AMC reader, checked before anything is allocated from a count in the file.
inline constexpr std::size_t kAsfMaxBytes = 1u << 20;  ///< an ASF file (CMU's are ~7 kB)
inline constexpr std::size_t kAmcMaxBytes = 1u << 28;  ///< an AMC file (256 MiB)
inline constexpr int kAsfMaxBones = 1000;              ///< bones of an ASF skeleton
inline constexpr int kAmcMaxFrames = 1'000'000;        ///< frames of an AMC file (2.3 h at 120 fps)

/// Parses an Acclaim skeleton and motion into a BvhMotion, so that bvh_pose(), name maps and
/// retarget() apply unchanged: one joint per bone placed at the bone's START (root first, then the
/// bones depth-first in `:hierarchy` order), offset = the parent bone's `length · direction` (0 for
/// bones on the root, whose offset is the root `position`), rotation channels in the order that
/// makes `axis · R(channels) · axisᵀ = C · M · C⁻¹` (C from the bone's `axis`, M the product of its
/// dof rotations about fixed axes in dof order), an End Site `length · direction` on leaf bones.
/// Values are in file length units and degrees; `scale_m` = 0.0254 / `:units length` unless
/// given. Accepts `:units` (mass, length, angle deg|rad), `:root` (order, axis, position,
/// orientation), `:bonedata` (id, name, direction, length, axis, dof rx/ry/rz in any order and
/// subset, limits), `:hierarchy`; AMC `:FULLY-SPECIFIED`, `:DEGREES`/`:RADIANS`, `#` comments,
/// frames numbered consecutively, every bone with dofs on every frame. Bone translations (`tx ty tz
/// l` dofs) are refused. LF, CRLF or mixed line endings. Errors read "<source>:<line>: <what>"
/// naming the value; the sizes in kAsfMax*/kAmcMax* are errors too. Allocation failure is
/// reported, never thrown.
Result<BvhMotion> parse_asf_amc(std::string_view asf_text, std::string_view asf_source,
                                std::string_view amc_text, std::string_view amc_source,
                                const AsfReadOptions& options = {});
/// Reads both files (sizes checked before reading) and parses them; the sources are the paths.
Result<BvhMotion> read_asf_amc(const std::filesystem::path& asf_path,
                               const std::filesystem::path& amc_path,
                               const AsfReadOptions& options = {});

/// Options of read_capture().
struct CaptureReadOptions {
  BvhReadOptions bvh;              ///< for .bvh files
  AsfReadOptions asf;              ///< for .amc files
  std::filesystem::path asf_path;  ///< the skeleton of an .amc; empty = find it (read_capture())
};

/// The ASF skeleton of an AMC file when none is given: in the AMC's folder, `NN.asf` for
/// `NN_MM.amc` (CMU), `HDM_xx.asf` for `HDM_xx_….amc` (HDM05), else the only `.asf` there; an
/// error naming the AMC and asking for `--asf FILE` otherwise.
Result<std::filesystem::path> find_asf_for_amc(const std::filesystem::path& amc_path);

/// The frames of `motion` inside [begin_s, end_s] (frame k at k / fps; the first kept frame is
/// the first at or after begin_s, the last the last at or before end_s), as a motion of its own.
/// Fails, naming the source and the span, when begin_s < 0, end_s ≤ begin_s, end_s is beyond the
/// last frame (by more than half a frame) or fewer than 2 frames remain.
Result<BvhMotion> cut_capture(const BvhMotion& motion, double begin_s, double end_s);

/// Reads a capture by its extension (case-insensitive): `.bvh` → read_bvh_motion(), `.amc` →
/// read_asf_amc() with `options.asf_path` or find_asf_for_amc(); anything else is an error.
Result<BvhMotion> read_capture(const std::filesystem::path& path,
                               const CaptureReadOptions& options = {});

// ---------------------------------------------------------------------------------------------
// Name maps and retargeting.

/// A map from BVH joint names to our 15 joints (assets/mocap/*.json, format in sim/README.md).
struct BvhMap {
  std::string name;                               ///< "cmu", "daz", or the file stem
  std::array<std::string, kJointCount> joints;    ///< BVH joint driving each of ours
  std::array<std::string, kJointCount> tips;      ///< rest direction of a leaf: "J" or "J/End"
  std::array<std::string, kJointCount> contexts;  ///< "cmu.json: joints.l_knee" for messages
};

/// Parses a map's JSON; every key is consumed, all 15 joints must be mapped.
Result<BvhMap> parse_bvh_map(std::string_view json_text, std::string_view source);
/// Loads a map file.
Result<BvhMap> load_bvh_map(const std::filesystem::path& path);
/// A compiled-in map: "cmu", "daz", "acclaim" (assets/mocap/) and "actionfarm" (our own BVH
/// export); nullptr for another name.
const BvhMap* builtin_bvh_map(std::string_view name);
/// Names of the compiled-in maps.
std::span<const std::string_view> builtin_bvh_map_names();

/// Whether `map` fits `motion`: every mapped joint and tip exists, each mapped joint lies below its
/// parent's, and tips lie below their joints (what retarget() requires of the names).
bool bvh_map_fits(const BvhMotion& motion, const BvhMap& map);

/// A map inferred from the hierarchy alone (name "inferred"), by topology and rest geometry: the
/// hips are the first joint with more than one child; the two child subtrees reaching lowest are
/// the legs and the one reaching highest the spine; the arms are the two other subtrees hanging
/// from the spine that reach farthest sideways, and the spine joint they hang from is vl5; the
/// top spine joint with channels is the skull base; hip/knee/ankle and shoulder/elbow/wrist are
/// the chain joints whose distances best match our segment lengths (coincident joints: the
/// deepest); the ankle's tip is the next chain joint or its End Site. Left is the side of
/// `up × forward`, forward from the feet (ankle → tip), unless the names of both chains say the
/// opposite (left/right, L/R or l/r prefixes and suffixes). Fails, naming what is missing, on a
/// hierarchy without two legs, a spine and two arms.
Result<BvhMap> infer_bvh_map(const BvhMotion& motion);

/// The first compiled-in map that fits `motion` (cmu, daz, acclaim, actionfarm), else
/// infer_bvh_map(): what `--map auto` uses.
Result<BvhMap> auto_bvh_map(const BvhMotion& motion);

/// What retarget() did besides the angles.
struct RetargetReport {
  double height_m = 0.0;                 ///< stature fitted to the capture's legs
  double facing_deg = 0.0;               ///< rest heading removed (multiple of 90)
  std::array<int, kDofCount> clamped{};  ///< samples clamped into each DOF's range
  int clamped_total = 0;
  std::array<double, kDofCount> worst_excess_deg{};  ///< largest clamp per DOF
  int pelvis_clamped = 0;  ///< frames whose pelvis tilt or obliquity was clamped into range
};

/// A retargeted capture: the clip (angles, rates, root in metres, one label) and the report.
struct Retargeted {
  Clip clip;
  RetargetReport report;
};

/// Maps every frame onto the 22-DOF model: each of our joints takes the world rotation of its
/// BVH joint (which collapses intermediate joints such as spine chains and collars), corrected by
/// the rest-pose alignment that turns our zero-pose bone direction into the BVH rest bone
/// direction; the pelvis gives the heading; 3-DOF joints are decomposed in their Euler order,
/// hinges take the angle of the child bone about their axis; angles are clamped into range.
/// `action` names the clip and its label. Fails on a map joint missing from the hierarchy, a
/// map that does not follow the hierarchy, or a rest pose that is not Y-up.
Result<Retargeted> retarget(const BvhMotion& motion, const BvhMap& map, std::string_view action);

// ---------------------------------------------------------------------------------------------
// Segmentation and fitting.

/// Zero-phase low-pass: a 2nd-order Butterworth run forward and backward (4th order, no lag),
/// designed at cutoff_hz / 0.802 so that the pair is −3 dB at cutoff_hz (Winter, "Biomechanics and
/// Motor Control of Human Movement", §3.4), with odd-reflected padding at both ends. Returns a
/// series of the same size; fewer than 4 samples are returned unchanged.
std::vector<double> lowpass_zero_phase(std::span<const double> x, double fps, double cutoff_hz);

/// Options of segment_and_fit().
struct SegmentOptions {
  double cutoff_hz = 6.0;        ///< smoothing cutoff (> 0, < fps / 2)
  double dead_band_deg = 2.0;    ///< a reversal smaller than this is noise, not a new actionlet
  double rest_rate_deg_s = 8.0;  ///< slower than this (smoothed) is "not moving"
  double min_silence_s = 0.1;    ///< a rest shorter than this is not a silence
  /// root.up: foot heights within this of the floor are ground contact (mocap noise while
  /// standing), and flight height is measured from floor + dead zone, metres (≥ 0).
  double up_dead_zone_m = 0.02;
  /// root.up: the floor is this percentile of the lowest foot point over the clip (0–50).
  double floor_percentile = 5.0;
  /// root.up, root.forward, root.lateral are segmented in centimetres with dead_band_deg and
  /// rest_rate_deg_s read as cm and cm/s; root.forward/lateral use this dead band instead (m).
  double travel_dead_band_m = 0.03;
};

/// One piece of a segmented DOF.
struct CapturedSegment {
  bool actionlet = false;  ///< false: a silence (the angle is held)
  double begin_s = 0.0;    ///< in clip time (frame k at k / fps)
  double end_s = 0.0;
  double start_deg = 0.0;      ///< angle at begin_s
  double amplitude_deg = 0.0;  ///< end − start (0 for a silence)
  double T = 0.5;              ///< Eq. 1 shape parameter (actionlets), in [0.05, 0.95]
  double fit_rms_deg_s = 0.0;  ///< velocity residual of the fit over the piece
  double fit_rms_deg = 0.0;    ///< angle residual of the re-synthesis over the piece
};

/// How the compiled captured action travels compared with the capture (fit_root_travel()).
struct TravelReport {
  double captured_m = 0.0;      ///< horizontal pelvis displacement, first to last frame
  double solved_m = 0.0;        ///< the same, compiled from the feet alone (no forward/lateral)
  double compiled_m = 0.0;      ///< the same, compiled with the fitted forward/lateral actionlets
  double solved_rms_m = 0.0;    ///< RMS horizontal distance captured vs solved path (per frame)
  double compiled_rms_m = 0.0;  ///< RMS horizontal distance captured vs compiled path
  double flight_max_m = 0.0;    ///< highest captured flight (root.up before fitting)
  double rise_m = 0.0;          ///< compiled pelvis: highest point minus its height on frame 0
};

/// The segmented and fitted clip.
struct CaptureFit {
  double fps = 0.0;
  int frames = 0;
  std::array<std::vector<CapturedSegment>, kDofCount> dofs;  ///< contiguous, [0, (frames−1)/fps]
  std::vector<CapturedSegment> yaw;  ///< root.yaw relative to frame 0 (deg), the same way
  /// root.up: flight height of the lowest foot point above floor + dead zone (metres in the
  /// `_deg` fields), the same way.
  std::vector<CapturedSegment> up;
  /// root.tilt, root.obliquity, root.rotation (deg) as retargeted from the capture's hips.
  std::array<std::vector<CapturedSegment>, 3> pelvis;
  /// root.forward and root.lateral corrections (metres in the `_deg` fields), filled by
  /// fit_root_travel(); empty when the solved path already follows the capture.
  std::vector<CapturedSegment> forward, lateral;
  double floor_m = 0.0;                         ///< floor height found for root.up (capture world)
  double up_rms_m = 0.0;                        ///< re-synthesis error of root.up
  std::array<double, 3> pelvis_rms_deg{};       ///< re-synthesis error of the pelvis channels
  TravelReport travel;                          ///< filled by fit_root_travel()
  std::array<double, kDofCount> dof_rms_deg{};  ///< re-synthesis error per DOF (deg)
  double rms_deg = 0.0;                         ///< over all DOFs and frames
  double legs_rms_deg = 0.0;                    ///< over the 10 leg DOFs (y12–y21)

  /// The re-synthesised joint action of `dof` (actionlets and silences in clip time).
  [[nodiscard]] Channel channel(int dof) const;
  /// The re-synthesised root.yaw (relative to frame 0).
  [[nodiscard]] Channel yaw_channel() const;
  /// The re-synthesised root channel `c` (yaw, up, pelvis; forward/lateral once fitted).
  [[nodiscard]] Channel root_channel(RootChannel c) const;
  /// The fitted segments of root channel `c` (empty for a channel not fitted).
  [[nodiscard]] const std::vector<CapturedSegment>& root_segments(RootChannel c) const;
  /// Number of actionlets over all DOFs.
  [[nodiscard]] int actionlet_count() const;
};

/// Segments every DOF of `captured` into actionlets and silences and fits Eq. 1 to each
/// actionlet (amplitude = the displacement between its zero-velocity points; duration and T by
/// least squares on velocity); then re-synthesises and measures the RMS angle errors. root.yaw,
/// the pelvis channels and root.up (the flight height: our model's lowest foot point, by forward
/// kinematics of the captured angles and root, above the floor percentile plus the dead zone) are
/// segmented the same way. Fails on options out of range or a clip with fewer than 2 frames.
Result<CaptureFit> segment_and_fit(const Clip& captured, const SegmentOptions& options = {});

/// Fits root.forward/root.lateral so that the compiled captured action travels like the capture:
/// compiles captured_database(fit) at the capture's fps and stature, takes the horizontal
/// difference between the captured pelvis path (turned so that frame 0 faces yaw 0) and the
/// solved one, expresses its increments along the compiled heading, integrates them and segments
/// them like the other channels (dead band `travel_dead_band_m`); repeated three times on the
/// remaining difference. Leaves them empty when the difference never exceeds the dead band.
/// Fills `fit.travel`. Fails when the captured units do not build or compile.
Status fit_root_travel(const Clip& captured, CaptureFit& fit, const SegmentOptions& options = {});

/// `captured` with its angles and rates replaced by the re-synthesis and its segments by the
/// fitted pieces (unit "captured").
Clip resynthesize(const Clip& captured, const CaptureFit& fit);
/// `captured` with the fitted pieces as its segments (angles untouched), for plotting.
Clip with_segments(const Clip& captured, const CaptureFit& fit);

/// The fitted actionlets as action units — `<prefix>_l_leg`, `_r_leg` (limb), `_l_arm`, `_r_arm`
/// (limb), `_torso`, `_head` (joint), `_heading` (group: root.yaw), `_pelvis` (group: root.tilt,
/// root.obliquity, root.rotation) and, when the clip leaves the ground or its travel was
/// corrected, `_travel` (group: root.up, root.forward, root.lateral, the channels that move),
/// not periodic — and one action
/// `action` placing them all at 0 s, lasting the clip. The result parses back with parse_database()
/// and builds.
Database captured_database(const CaptureFit& fit, const std::string& action,
                           const std::string& prefix, const std::string& description,
                           bool locomotion);

/// The database JSON text (format of assets/actions/*.json, sim/README.md) of `db`'s units and
/// actions; numbers are written so that they parse back exactly.
std::string database_json(const Database& db, std::string_view description);

}  // namespace farm::sim
