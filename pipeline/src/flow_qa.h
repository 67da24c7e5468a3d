#pragma once
// Flow QA of a clip (pipeline/README.md, "QA"): frame k's forward flow, sampled at each visible
// joint's pixel, must carry the joint to (about) its pixel in frame k+1. Per joint and frame pair
// the error e = |uv_k + flow_k − uv_k+1| is compared with the no-flow baseline b = |uv_k − uv_k+1|
// over the pairs that move (b ≥ kMinMotionPx): the clip fails when median(e) > kMaxRatio ·
// median(b) over at least kMinPairs pairs (a zero flow scores 1, a reversed one 2; correct flow
// scores 0.02–0.2 on the default corpus, the joints sitting a few cm inside the surface).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <glm/vec2.hpp>

namespace farm::pipeline {

class FlowQa {
 public:
  static constexpr double kMinMotionPx = 1.0;
  static constexpr std::size_t kMinPairs = 20;
  static constexpr double kMaxRatio = 0.5;
  using Vec2 = glm::dvec2;

  // One frame, in order: each joint's pixel, whether its flow sample counts (visible, on the
  // body), and the flow there (ignored where it does not count).
  void add_frame(const std::vector<Vec2>& uv, const std::vector<bool>& usable,
                 const std::vector<Vec2>& flow) {
    if (has_prev_)
      for (std::size_t j = 0; j < uv.size() && j < prev_uv_.size(); ++j) {
        if (!prev_usable_[j]) continue;
        const double b = glm::length(uv[j] - prev_uv_[j]);
        if (b < kMinMotionPx) continue;
        base_.push_back(b);
        err_.push_back(glm::length(uv[j] - (prev_uv_[j] + prev_flow_[j])));
      }
    prev_uv_ = uv;
    prev_usable_ = usable;
    prev_flow_ = flow;
    has_prev_ = true;
  }

  // The same from a frame's buffers: the flow is sampled at each joint's pixel, which counts
  // where the joint is visible, inside the width × height image and on the body (alpha(x, y) ≥
  // 0.5); flow(x, y) returns the flow there.
  template <class Alpha, class Flow>
  void add_frame(const std::vector<Vec2>& uv, const std::vector<bool>& visible, int width,
                 int height, Alpha alpha, Flow flow) {
    std::vector<bool> usable(uv.size(), false);
    std::vector<Vec2> sampled(uv.size());
    for (std::size_t j = 0; j < uv.size(); ++j) {
      const int px = static_cast<int>(std::floor(uv[j].x));
      const int py = static_cast<int>(std::floor(uv[j].y));
      if (!visible[j] || px < 0 || py < 0 || px >= width || py >= height || alpha(px, py) < 0.5f)
        continue;
      usable[j] = true;
      sampled[j] = flow(px, py);
    }
    add_frame(uv, usable, sampled);
  }

  std::size_t pairs() const { return err_.size(); }
  double median_error() const { return median(err_); }
  double median_motion() const { return median(base_); }

  // The QA message when the clip fails; nothing when it passes or moves too little to judge.
  std::optional<std::string> failure() const {
    if (err_.size() < kMinPairs) return std::nullopt;
    const double e = median_error(), b = median_motion();
    if (e <= kMaxRatio * b) return std::nullopt;
    return fmt::format(
        "the flow does not follow the joints: median error {:.2f} px against {:.2f} px of "
        "motion over {} joint moves",
        e, b, err_.size());
  }

 private:
  static double median(std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  }
  bool has_prev_ = false;
  std::vector<Vec2> prev_uv_, prev_flow_;
  std::vector<bool> prev_usable_;
  std::vector<double> err_, base_;
};

}  // namespace farm::pipeline
