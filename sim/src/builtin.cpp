#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>
#include <string_view>
#include <utility>

#include <fmt/format.h>

#include <farm/sim/database.h>

namespace farm::sim {
namespace detail {
extern const std::string_view kBuiltinVocabulary;
/// The files of assets/actions/captured/ at build time (builtin_captured.cpp, generated).
struct EmbeddedFile {
  std::string_view name;
  std::string_view text;
};
extern const std::span<const EmbeddedFile> kBuiltinCaptured;
}  // namespace detail

const Database& builtin_database() {
  static const Database db = [] {
    Result<Database> r = parse_database(detail::kBuiltinVocabulary, "builtin:vocabulary.json");
    if (!r.ok()) {
      // The shipped vocabulary is tested; failing here means the build embedded a broken file.
      std::fprintf(stderr, "actionfarm: %s\n", r.error().what().c_str());
      std::abort();
    }
    return std::move(r).value();
  }();
  return db;
}

const Database& builtin_captured_database() {
  static const Database db = [] {
    Database all;
    for (const detail::EmbeddedFile& f : detail::kBuiltinCaptured) {
      Result<Database> r = parse_database(f.text, fmt::format("builtin:captured/{}", f.name));
      // The shipped files are tested; failing here means the build embedded a broken file.
      const char* duplicate = nullptr;
      if (r.ok()) {
        for (UnitDesc& u : r->units) {
          if (all.find_unit(u.name)) duplicate = "unit";
          all.units.push_back(std::move(u));
        }
        for (ActionDesc& a : r->actions) {
          if (all.find_action(a.name)) duplicate = "action";
          all.actions.push_back(std::move(a));
        }
      }
      if (!r.ok() || duplicate != nullptr) {
        std::fprintf(stderr, "actionfarm: builtin:captured/%s: %s\n", std::string(f.name).c_str(),
                     r.ok() ? fmt::format("duplicate {} name", duplicate).c_str()
                            : r.error().what().c_str());
        std::abort();
      }
    }
    return all;
  }();
  return db;
}

}  // namespace farm::sim
