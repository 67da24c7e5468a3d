// Simulation throughput: how fast actions are built, mutated, sampled and compiled.
// Run: build/release/tests/bench/sim_bench (see tests/bench/README.md).

#include <benchmark/benchmark.h>

#include <farm/base/rng.h>
#include <farm/sim/bvh.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/mocap.h>
#include <farm/sim/mutation.h>

namespace {

using namespace farm::sim;

const Action& walk() {
  static const Action a =
      build_action(builtin_database(), *builtin_database().find_action("walk")).value();
  return a;
}

// DOF samples per second: evaluating the 22 joint actions at arbitrary times (3000 fps).
void BM_SampleDofs(benchmark::State& state) {
  const Action& a = walk();
  double t = 0;
  double sink = 0;
  for (auto _ : state) {
    for (int d = 0; d < kDofCount; ++d) sink += a.dofs[d].eval(t).value;
    t += 1.0 / 3000.0;
    if (t > a.duration_s) t = 0;
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations() * kDofCount);
  state.SetLabel("items = DOF samples");
}
BENCHMARK(BM_SampleDofs);

// Building an authored action (units placed, sync applied, limits checked).
void BM_BuildAction(benchmark::State& state) {
  const Database& db = builtin_database();
  const ActionDesc& desc = db.actions[static_cast<std::size_t>(state.range(0))];
  for (auto _ : state) benchmark::DoNotOptimize(build_action(db, desc));
  state.SetLabel(desc.name);
}
BENCHMARK(BM_BuildAction)->Arg(0)->Arg(1)->Arg(8);

// One mutation (draws, rebuild, limit check).
void BM_Mutate(benchmark::State& state) {
  const Database& db = builtin_database();
  std::uint64_t seed = 0;
  for (auto _ : state) benchmark::DoNotOptimize(mutate(db, *db.find_action("walk"), seed++));
}
BENCHMARK(BM_Mutate);

// Compiling a 4.4 s walk to frames, including the 240 Hz root solve (FK per sub-step).
void BM_CompileWalk(benchmark::State& state) {
  CompileOptions o;
  o.fps = static_cast<double>(state.range(0));
  int frames = 0;
  for (auto _ : state) {
    auto c = compile(walk(), o);
    frames = c->frames;
    benchmark::DoNotOptimize(c);
  }
  state.SetItemsProcessed(state.iterations() * frames);
  state.SetLabel("items = frames");
}
BENCHMARK(BM_CompileWalk)->Arg(30)->Arg(120);

// Forward kinematics of the 15-joint skeleton.
void BM_ForwardKinematics(benchmark::State& state) {
  std::array<double, kDofCount> angles{};
  farm::Pcg32 rng(1);
  for (double& a : angles) a = rng.uniform(-20, 20);
  std::array<farm::Vec3, kJointCount> pos;
  std::array<farm::Mat3, kJointCount> rot;
  FkJob job{angles, RootState{}, 1.75, pos, rot};
  for (auto _ : state) {
    job.run();
    benchmark::DoNotOptimize(pos);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ForwardKinematics);

// Motion capture: captured frames per second through the general BVH reader, retargeting,
// segmentation and the Eq. 1 fit (our 4.4 s walk exported as a 120 fps BVH, 529 frames; the CMU
// walk of ../shared is not needed).
void BM_ImportSegmentFit(benchmark::State& state) {
  CompileOptions o;
  o.fps = 120;
  static const std::string text = bvh_text(compile(walk(), o).value());
  const BvhMap& map = *builtin_bvh_map("actionfarm");
  int frames = 0;
  for (auto _ : state) {
    farm::Result<BvhMotion> m = parse_bvh_motion(text, "walk.bvh");
    farm::Result<Retargeted> r = retarget(*m, map, "walk");
    farm::Result<CaptureFit> f = segment_and_fit(r->clip);
    benchmark::DoNotOptimize(f->rms_deg);
    frames += m->frames;
  }
  state.counters["frames/s"] = benchmark::Counter(frames, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ImportSegmentFit)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
