// libFuzzer target: action-database JSON → parse_database → build and compile every action.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <farm/sim/clip.h>
#include <farm/sim/database.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto db = farm::sim::parse_database(text, "fuzz.json");
  if (!db.ok()) return 0;
  for (const farm::sim::ActionDesc& a : db->actions) {
    if (a.duration_s > 30.0) continue;  // keep an input's run short
    auto action = farm::sim::build_action(*db, a);
    if (action.ok()) (void)farm::sim::compile(*action, farm::sim::CompileOptions{});
  }
  return 0;
}
