#pragma once
// The text layer shared by both BVH readers (bvh.cpp: our own 15-joint files; bvh_motion.cpp: any
// hierarchy): whitespace tokens with their line and column, quoting for error messages, strict
// number parsing, case-insensitive keywords, and the token cursor both parsers read through.
#include <charconv>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <farm/base/math.h>
#include <farm/base/result.h>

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

// A cursor over a file's tokens with the reads both parsers share; errors name
// "source:line:column" of the offending token (or of the end of the file).
class TokenCursor {
 public:
  TokenCursor(std::string_view text, std::string_view source) : source_(source) {
    tokens_ = tokenize(text, end_);
  }

 protected:
  [[nodiscard]] std::string where(const Token& t) const {
    return fmt::format("{}:{}:{}", source_, t.line, t.column);
  }
  [[nodiscard]] Error error_at(const Token& t, std::string message) const {
    return fail(where(t), std::move(message));
  }
  [[nodiscard]] Error error_at_end(std::string message) const {
    return error_at(end_, std::move(message));
  }

  const Token* next() { return pos_ < tokens_.size() ? &tokens_[pos_++] : nullptr; }
  [[nodiscard]] const Token* peek() const {
    return pos_ < tokens_.size() ? &tokens_[pos_] : nullptr;
  }

  // The keyword `word`, exactly.
  Status expect(std::string_view word, std::string_view what) {
    const Token* t = next();
    if (t == nullptr)
      return error_at_end(fmt::format("expected '{}' {}, found the end of the file", word, what));
    if (t->text != word)
      return error_at(*t, fmt::format("expected '{}' {}, found {}", word, what, quote(t->text)));
    return Ok{};
  }

  Status number(std::string_view what, double& out) {
    const Token* t = next();
    if (t == nullptr)
      return error_at_end(fmt::format("expected {}, found the end of the file", what));
    if (!parse_double(t->text, out))
      return error_at(*t,
                      fmt::format("expected {} (a finite number), found {}", what, quote(t->text)));
    return Ok{};
  }

  // The three numbers after OFFSET.
  Status offset(Vec3& out, std::string_view owner) {
    for (int c = 0; c < 3; ++c)
      if (Status s = number(fmt::format("the {} offset of {}", "xyz"[c], owner), out[c]); !s.ok())
        return s;
    return Ok{};
  }

  std::string_view source_;
  std::vector<Token> tokens_;
  Token end_;
  std::size_t pos_ = 0;
};

}  // namespace farm::sim::bvh_text_detail
