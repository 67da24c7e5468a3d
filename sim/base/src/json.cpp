#include <farm/base/json.h>

#include <string>

namespace farm {

Result<nlohmann::json> parse_json(std::string_view text, std::string_view source) {
  nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  if (!j.is_discarded()) return j;
  // Malformed: parse again with exceptions, confined here, for the position and the reason.
  std::string what = "malformed JSON";
  try {
    const nlohmann::json again = nlohmann::json::parse(text.begin(), text.end());
    (void)again;
  } catch (const nlohmann::json::exception& e) {
    // "[json.exception.parse_error.101] parse error at line 3, column 5: syntax error …" →
    // "line 3, column 5: syntax error …"; out_of_range.406 → "number overflow parsing '1e999'".
    std::string m = e.what();
    if (const auto close = m.find("] "); m.rfind("[json.exception.", 0) == 0 && close != m.npos)
      m.erase(0, close + 2);
    if (m.rfind("parse error at ", 0) == 0) m.erase(0, 15);
    what += ": " + m;
  }
  return fail(std::string(source), what);
}

}  // namespace farm
