#pragma once
/// \file
/// Tolerances of the sim tests, in one place.

namespace farm::sim::test {

inline constexpr double kExact = 1e-12;           ///< closed forms evaluated two ways
inline constexpr double kAngleDeg = 1e-9;         ///< C0 at junctions, deg
inline constexpr double kRateDegS = 1e-6;         ///< C1 at junctions (analytic rates), deg/s
inline constexpr double kFiniteDiffFps = 3000.0;  ///< the paper's sampling rate for FD checks
/// Largest jump allowed between successive 3000 fps samples of a C0 curve (deg) and of its
/// velocity (deg/s): joint speeds stay below 1500 deg/s and accelerations below 7.5e4 deg/s². The
/// fastest motion is a kick's snap, mutated faster and larger: the knee extends by ~115° in
/// ~0.15 s, peaking at ~1200 deg/s and ~5.5e4 deg/s² (martial-arts front kicks extend the knee at
/// well over 1000 deg/s: Sørensen et al., J. Sports Sci. 1996). A velocity jump (a C1 break) of
/// a real junction shows as one step far above these.
inline constexpr double kFdAngleStepDeg = 0.5;
inline constexpr double kFdRateStepDegS = 25.0;

// Motion capture (mocap_test.cpp).
/// Our BVH export read back by the general reader and retargeted: angles (deg) and root (m). The
/// export writes 10 decimals; the retarget composes and decomposes rotations in double precision.
inline constexpr double kMocapRoundTripDeg = 1e-6;
inline constexpr double kMocapRoundTripM = 1e-8;
/// Segmentation of a synthetic 120 fps clip: boundaries within one frame, T within 0.02 (issue 9).
inline constexpr double kMocapBoundaryS = 1.0 / 120.0;
inline constexpr double kMocapT = 0.02;
/// Re-synthesis of that clip (deg): the profile family is the generating one.
inline constexpr double kMocapSyntheticRmsDeg = 0.1;
/// Re-synthesis of the CMU walk over the 10 leg DOFs (deg); justified in sim/README.md.
inline constexpr double kMocapWalkLegsRmsDeg = 2.0;

}  // namespace farm::sim::test
