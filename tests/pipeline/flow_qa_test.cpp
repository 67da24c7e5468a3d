// The farm's flow QA (pipeline/src/flow_qa.h) on synthetic joints: a flow that carries each joint
// to its next pixel passes, a zero, reversed or frame-late flow fails, and a clip that barely moves
// is not judged.
#include "../../pipeline/src/flow_qa.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace farm::pipeline {
namespace {

using Vec2 = FlowQa::Vec2;

// 15 joints on a circle moving with velocity v(k) (px per frame, varying), the flow as given.
FlowQa run(double flow_scale, int frame_shift, int frames = 12, double speed = 3.0) {
  auto pos = [&](int j, int k) {
    const double a = 0.4 * j;
    return Vec2(100 + 20 * std::cos(a) + speed * k + 0.1 * k * k, 80 + 30 * std::sin(a) + k);
  };
  FlowQa qa;
  for (int k = 0; k < frames; ++k) {
    std::vector<Vec2> uv(15), flow(15);
    std::vector<bool> usable(15, true);
    for (int j = 0; j < 15; ++j) {
      uv[j] = pos(j, k);
      const int kf = k + frame_shift;
      flow[j] = flow_scale * (pos(j, kf + 1) - pos(j, kf));
      // A small error, as the surface point is not the joint.
      flow[j] += Vec2(0.1 * std::sin(j + k), 0.1 * std::cos(3 * j + k));
    }
    usable[3] = false;  // an occluded joint counts nowhere
    qa.add_frame(uv, usable, flow);
  }
  return qa;
}

TEST(FlowQa, CorrectFlowPasses) {
  const FlowQa qa = run(1.0, 0);
  EXPECT_EQ(qa.pairs(), 14u * 11u);
  EXPECT_LT(qa.median_error(), 0.2);
  EXPECT_GT(qa.median_motion(), 3.0);
  EXPECT_FALSE(qa.failure().has_value());
}

TEST(FlowQa, ZeroReversedOrLateFlowFails) {
  for (auto [scale, shift] : {std::pair{0.0, 0}, std::pair{-1.0, 0}, std::pair{1.0, -6}}) {
    const FlowQa qa = run(scale, shift, 12, 0.5);
    ASSERT_TRUE(qa.failure().has_value()) << "scale " << scale << " shift " << shift;
    EXPECT_NE(qa.failure()->find("the flow does not follow the joints"), std::string::npos);
  }
}

TEST(FlowQa, TooLittleMotionIsNotJudged) {
  // Joints that move under a pixel a frame: no pair counts, whatever the flow.
  FlowQa qa;
  for (int k = 0; k < 10; ++k) qa.add_frame({Vec2(10 + 0.2 * k, 10)}, {true}, {Vec2(-50, 0)});
  EXPECT_EQ(qa.pairs(), 0u);
  EXPECT_FALSE(qa.failure().has_value());
  // Fewer moving pairs than kMinPairs: no verdict either.
  const FlowQa few = run(-1.0, 0, 2);
  EXPECT_LT(few.pairs(), FlowQa::kMinPairs);
  EXPECT_FALSE(few.failure().has_value());
}

}  // namespace
}  // namespace farm::pipeline
