#pragma once
/// \file
/// JSON text → nlohmann::json, with a one-line error that says where the text is malformed.

#include <string_view>

#include <nlohmann/json.hpp>

#include <farm/base/result.h>

namespace farm {

/// Parses `text`. Malformed text — a syntax error, or a number beyond double's range — fails
/// with context `source` and a message that says where and what, e.g. "spec.json: malformed
/// JSON: line 3, column 3: syntax error while parsing object key - unexpected '}'; expected
/// string literal". Never throws.
Result<nlohmann::json> parse_json(std::string_view text, std::string_view source);

}  // namespace farm
