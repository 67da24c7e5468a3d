#pragma once
// The text layer shared by both BVH readers (bvh.cpp: our own 15-joint files; bvh_motion.cpp: any
// hierarchy): whitespace tokens with their line and column, quoting for error messages, strict
// number parsing, case-insensitive keywords.
#include <charconv>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <fmt/format.h>

namespace farm::sim::bvh_text_detail {

// Longest token quoted in full in an error message.
inline constexpr std::size_t kQuoteMax = 40;

struct Token {
  std::string_view text;
  int line = 1;
  int column = 1;
};

// Splits on any whitespace; "\n", "\r\n" and a lone "\r" all end a line. Columns are 1-based bytes.
inline std::vector<Token> tokenize(std::string_view text, Token& end) {
  std::vector<Token> tokens;
  int line = 1;
  int column = 1;
  std::size_t i = 0;
  while (i < text.size()) {
    const char ch = text[i];
    if (ch == '\n' || ch == '\r') {
      if (ch == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
      ++i;
      ++line;
      column = 1;
      continue;
    }
    if (ch == ' ' || ch == '\t' || ch == '\f' || ch == '\v') {
      ++i;
      ++column;
      continue;
    }
    const std::size_t begin = i;
    while (i < text.size() && text[i] != ' ' && text[i] != '\t' && text[i] != '\n' &&
           text[i] != '\r' && text[i] != '\f' && text[i] != '\v')
      ++i;
    tokens.push_back(Token{text.substr(begin, i - begin), line, column});
    column += static_cast<int>(i - begin);
  }
  end = Token{{}, line, column};
  return tokens;
}

inline std::string quote(std::string_view s) {
  if (s.size() <= kQuoteMax) return fmt::format("'{}'", s);
  return fmt::format("'{}…'", s.substr(0, kQuoteMax));
}

inline bool parse_double(std::string_view s, double& out) {
  // from_chars takes no leading '+'; it accepts "inf" and "nan", which isfinite rejects.
  if (s.size() > 1 && s.front() == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const char* last = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), last, out);
  return ec == std::errc() && ptr == last && std::isfinite(out);
}

inline bool parse_int(std::string_view s, int& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const char* last = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), last, out);
  return !s.empty() && ec == std::errc() && ptr == last;
}

inline bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    char x = a[i];
    char y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

}  // namespace farm::sim::bvh_text_detail
