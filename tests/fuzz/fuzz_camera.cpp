// libFuzzer target: OpenCV camera YAML / JSON → parse_opencv_camera → project, back-project and
// write it again.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <farm/camera/camera.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto c = farm::camera::parse_opencv_camera(text, "fuzz.yml");
  if (!c.ok()) return 0;
  const farm::camera::Projected p = c->project(farm::Vec3(0.1, 1.0, 0.0));
  (void)c->ray_world(p.pixel);
  (void)c->ray_world(farm::camera::Vec2(0.5, 0.5));
  (void)farm::camera::to_opencv_yaml(*c);
  (void)farm::camera::to_opencv_json(*c);
  return 0;
}
