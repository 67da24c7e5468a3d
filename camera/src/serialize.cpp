// Camera files in the layout of cv::FileStorage (YAML and JSON), without linking OpenCV.

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/base/json.h>
#include <farm/base/math.h>
#include <farm/base/result.h>
#include <farm/camera/camera.h>

namespace farm::camera {
namespace {

// cv::FileStorage breaks a flow sequence before an element that would end past this column.
constexpr std::size_t kWrapColumn = 71;
// A rotation read from a file must be orthonormal (and rvec must agree with R) within this.
constexpr double kRotationTolerance = 1e-9;
// Longest token quoted in an error message.
constexpr std::size_t kQuoteMax = 40;

constexpr std::array<std::string_view, 7> kKeys = {
    "image_width", "image_height", "camera_matrix", "distortion_coefficients", "rvec", "R", "tvec"};

enum class Syntax { kYaml, kJson };

// 17 significant digits (the shortest width that round-trips every double), always spelled as a
// real the way cv::FileStorage spells it ("160." in YAML, "160.0" in JSON), so that generic YAML
// and JSON readers see floats too.
std::string num(double v, Syntax syntax) {
  if (std::isnan(v)) return ".Nan";
  if (std::isinf(v)) return v > 0 ? ".Inf" : "-.Inf";
  std::string s = fmt::format("{:.17g}", v);
  if (s.find('.') != std::string::npos) return s;
  const std::size_t e = s.find('e');
  if (e != std::string::npos) return s.insert(e, ".0");
  return s + (syntax == Syntax::kYaml ? "." : ".0");
}

std::string quote(std::string_view s) {
  return s.size() <= kQuoteMax ? std::string(s) : std::string(s.substr(0, kQuoteMax)) + "…";
}

// ---------------------------------------------------------------------------------------------
// Writing

struct MatrixField {
  std::string_view key;
  int rows, cols;
  std::vector<double> data;  // row-major
};

std::vector<MatrixField> matrix_fields(const Camera& c) {
  const Intrinsics& in = c.intrinsics;
  const Distortion& d = in.distortion;
  const Mat3& r = c.pose.camera_from_world_R;
  const Vec3 rv = c.pose.rvec();
  const Vec3& t = c.pose.camera_from_world_t;
  std::vector<MatrixField> f;
  f.push_back({"camera_matrix", 3, 3, {in.fx_px, 0, in.cx_px, 0, in.fy_px, in.cy_px, 0, 0, 1}});
  f.push_back({"distortion_coefficients", 5, 1, {d.k1, d.k2, d.p1, d.p2, d.k3}});
  f.push_back({"rvec", 3, 1, {rv.x, rv.y, rv.z}});
  std::vector<double> rows;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) rows.push_back(r[j][i]);
  }
  f.push_back({"R", 3, 3, std::move(rows)});
  f.push_back({"tvec", 3, 1, {t.x, t.y, t.z}});
  return f;
}

// "[ a, b, … ]" wrapped as cv::FileStorage does; `line` is the text already on the current line
// and `indent` the indentation of continuation lines.
void append_flow(std::string& out, std::string line, const std::vector<double>& data,
                 std::size_t indent, Syntax syntax) {
  line += "[";
  for (std::size_t i = 0; i < data.size(); ++i) {
    const std::string v = num(data[i], syntax);
    if (i > 0) line += ",";
    if (i > 0 && line.size() + v.size() > kWrapColumn) {
      out += line + "\n";
      line = std::string(indent, ' ');
    } else {
      line += " ";
    }
    line += v;
  }
  out += line + " ]";
}

}  // namespace

std::string to_opencv_yaml(const Camera& c) {
  std::string out = "%YAML:1.0\n---\n";
  out += fmt::format("image_width: {}\nimage_height: {}\n", c.intrinsics.width_px,
                     c.intrinsics.height_px);
  for (const MatrixField& m : matrix_fields(c)) {
    out += fmt::format("{}: !!opencv-matrix\n   rows: {}\n   cols: {}\n   dt: d\n", m.key, m.rows,
                       m.cols);
    append_flow(out, "   data: ", m.data, 7, Syntax::kYaml);
    out += "\n";
  }
  return out;
}

std::string to_opencv_json(const Camera& c) {
  std::string out = "{\n";
  out += fmt::format("    \"image_width\": {},\n    \"image_height\": {}", c.intrinsics.width_px,
                     c.intrinsics.height_px);
  for (const MatrixField& m : matrix_fields(c)) {
    out += fmt::format(
        ",\n    \"{}\": {{\n        \"type_id\": \"opencv-matrix\",\n        \"rows\": {},\n"
        "        \"cols\": {},\n        \"dt\": \"d\",\n",
        m.key, m.rows, m.cols);
    append_flow(out, "        \"data\": ", m.data, 12, Syntax::kJson);
    out += "\n    }";
  }
  out += "\n}\n";
  return out;
}

namespace {

// ---------------------------------------------------------------------------------------------
// Reading: both formats become a list of top-level fields, then one interpreter builds the camera.

struct Value {
  enum class Kind { kNumber, kString, kSequence, kMatrix };
  Kind kind = Kind::kNumber;
  double number = 0;            // kNumber
  std::string text;             // kString; the source token of kNumber
  std::vector<double> numbers;  // kSequence, kMatrix (row-major)
  int rows = 0, cols = 0;       // kMatrix
  std::string where;            // "line 7: " in YAML, empty in JSON
};

struct Field {
  std::string key;
  Value value;
};

using Fields = std::vector<Field>;

std::string_view trim(std::string_view s) {
  const std::size_t b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return {};
  const std::size_t e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

// Numbers as cv::FileStorage writes them: "160.", "4.4444444444444446e+02", "-.5", YAML's
// ".Nan"/".Inf" (non-finite values are parsed so that validation can name them).
std::optional<double> parse_number(std::string_view s) {
  double sign = 1;
  std::string_view body = s;
  if (!body.empty() && (body[0] == '+' || body[0] == '-')) {
    sign = body[0] == '-' ? -1 : 1;
    body.remove_prefix(1);
  }
  if (body == ".nan" || body == ".NaN" || body == ".NAN") {
    return std::numeric_limits<double>::quiet_NaN();
  }
  if (body == ".inf" || body == ".Inf" || body == ".INF") {
    return sign * std::numeric_limits<double>::infinity();
  }
  if (body.empty() || body[0] == '+' || body[0] == '-') return std::nullopt;
  double v = 0;
  const auto [ptr, ec] = std::from_chars(body.data(), body.data() + body.size(), v);
  if (ec != std::errc() || ptr != body.data() + body.size()) return std::nullopt;
  return sign * v;
}

// Shape and element-type checks of an opencv-matrix, shared by both readers.
Result<Value> make_matrix(double rows, double cols, const std::string& dt, std::vector<double> data,
                          const std::string& where_text, std::string_view source,
                          std::string_view key) {
  const auto ctx = [&](std::string_view sub) { return fmt::format("{}: {}.{}", source, key, sub); };
  for (const auto& [v, name] : {std::pair{rows, "rows"}, std::pair{cols, "cols"}}) {
    if (!(v >= 1 && v <= 1 << 20 && v == std::floor(v))) {
      return fail(ctx(name), where_text + fmt::format("{} must be a positive integer", v));
    }
  }
  // Single-channel element types of cv::FileStorage; every one is read as double.
  if (dt.size() != 1 || std::string_view("ucwsifd").find(dt[0]) == std::string_view::npos) {
    return fail(ctx("dt"), where_text + fmt::format("element type '{}' is not a single-channel "
                                                    "type (u, c, w, s, i, f, d)",
                                                    quote(dt)));
  }
  if (static_cast<double>(data.size()) != rows * cols) {
    return fail(ctx("data"),
                where_text + fmt::format("{} values for a {}×{} matrix", data.size(), rows, cols));
  }
  Value m;
  m.kind = Value::Kind::kMatrix;
  m.rows = static_cast<int>(rows);
  m.cols = static_cast<int>(cols);
  m.numbers = std::move(data);
  m.where = where_text;
  return m;
}

// Top-level mapping, "!!opencv-matrix" blocks, flow sequences of numbers and scalars: the subset
// of YAML that cv::FileStorage writes for a camera.
class YamlReader {
 public:
  YamlReader(std::string_view text, std::string_view source) : source_(source) {
    std::size_t pos = 0;
    while (pos <= text.size()) {
      std::size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      std::string_view line = text.substr(pos, end - pos);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      lines_.push_back(line);
      pos = end + 1;
    }
  }

  Result<Fields> parse() {
    Fields fields;
    std::size_t i = skip_blank(0);
    if (i < lines_.size() && lines_[i].starts_with('%')) {
      if (!lines_[i].starts_with("%YAML")) {
        return error(i, fmt::format("unsupported directive '{}'", quote(lines_[i])));
      }
      i = skip_blank(i + 1);
    }
    if (i < lines_.size() && (lines_[i] == "---" || lines_[i].starts_with("--- "))) {
      if (!trim(lines_[i].substr(3)).empty()) {
        return error(i, fmt::format("unsupported document tag '{}'", quote(lines_[i])));
      }
      ++i;
    }
    for (i = skip_blank(i); i < lines_.size() && line(i) != "..."; i = skip_blank(i)) {
      const std::string_view l = line(i);
      if (l.front() == ' ' || l.front() == '\t') {
        return error(i, "unexpected indentation (only a top-level mapping is supported)");
      }
      Result<std::pair<std::string, std::string_view>> kv = key_value(i, l);
      if (!kv) return kv.error();
      auto [key, rest] = std::move(kv).value();
      Value v;
      v.where = where(i);
      if (rest.starts_with("!!opencv-matrix")) {
        if (!trim(rest.substr(15)).empty()) {
          return error(i, fmt::format("unexpected text after !!opencv-matrix: '{}'",
                                      quote(rest.substr(15))));
        }
        Result<Value> m = matrix(i, key);
        if (!m) return m.error();
        v = std::move(m).value();
      } else if (rest.starts_with('[')) {
        Result<std::vector<double>> seq = flow(i, rest, key);
        if (!seq) return seq.error();
        v.kind = Value::Kind::kSequence;
        v.numbers = std::move(seq).value();
      } else {
        Result<Value> s = scalar(i, rest, key);
        if (!s) return s.error();
        v = std::move(s).value();
        ++i;
      }
      fields.push_back({std::move(key), std::move(v)});
    }
    return fields;
  }

 private:
  // Line i without its comment and trailing blanks.
  std::string_view line(std::size_t i) const {
    std::string_view l = lines_[i];
    char quote_char = 0;
    for (std::size_t k = 0; k < l.size(); ++k) {
      const char ch = l[k];
      if (quote_char != 0) {
        if (ch == '\\' && quote_char == '"') {
          ++k;
        } else if (ch == quote_char) {
          quote_char = 0;
        }
      } else if (ch == '"' || ch == '\'') {
        quote_char = ch;
      } else if (ch == '#' && (k == 0 || l[k - 1] == ' ' || l[k - 1] == '\t')) {
        l = l.substr(0, k);
        break;
      }
    }
    const std::size_t e = l.find_last_not_of(" \t");
    return e == std::string_view::npos ? std::string_view{} : l.substr(0, e + 1);
  }

  std::size_t skip_blank(std::size_t i) const {
    while (i < lines_.size() && line(i).empty()) ++i;
    return i;
  }

  std::string where(std::size_t i) const { return fmt::format("line {}: ", i + 1); }

  Error error(std::size_t i, std::string message) const {
    return fail(std::string(source_), where(i) + message);
  }
  Error error(std::size_t i, std::string_view field, std::string message) const {
    return fail(fmt::format("{}: {}", source_, field), where(i) + message);
  }

  Result<std::pair<std::string, std::string_view>> key_value(std::size_t i,
                                                             std::string_view l) const {
    std::size_t colon = 0;
    for (;; ++colon) {
      colon = l.find(':', colon);
      if (colon == std::string_view::npos) {
        return error(i, fmt::format("expected 'key: value', got '{}'", quote(l)));
      }
      if (colon + 1 == l.size() || l[colon + 1] == ' ' || l[colon + 1] == '\t') break;
    }
    std::string_view key = trim(l.substr(0, colon));
    if (key.size() >= 2 && key.front() == '"' && key.back() == '"') {
      key = key.substr(1, key.size() - 2);
    }
    if (key.empty()) return error(i, "empty key");
    return std::pair{std::string(key), trim(l.substr(colon + 1))};
  }

  // A scalar on line i; `field` names it in errors.
  Result<Value> scalar(std::size_t i, std::string_view rest, std::string_view field) const {
    Value v;
    v.where = where(i);
    if (rest.empty()) {
      return error(i, field, "nested block mappings and sequences are not supported");
    }
    if (rest.front() == '{' || (rest.front() == '-' && rest.size() > 1 && rest[1] == ' ')) {
      return error(i, field, "nested mappings and block sequences are not supported");
    }
    if (rest.starts_with("!!")) {
      return error(i, field, fmt::format("unsupported tag '{}'", quote(rest)));
    }
    if (rest.front() == '"' || rest.front() == '\'') {
      const char q = rest.front();
      std::string s;
      std::size_t k = 1;
      for (; k < rest.size() && rest[k] != q; ++k) {
        if (rest[k] == '\\' && q == '"' && k + 1 < rest.size()) ++k;
        s += rest[k];
      }
      if (k + 1 != rest.size()) {
        return error(i, field, fmt::format("malformed quoted string {}", quote(rest)));
      }
      v.kind = Value::Kind::kString;
      v.text = std::move(s);
      return v;
    }
    v.text = std::string(rest);
    if (std::optional<double> n = parse_number(rest)) {
      v.kind = Value::Kind::kNumber;
      v.number = *n;
    } else {
      v.kind = Value::Kind::kString;
    }
    return v;
  }

  // A flow sequence of numbers starting at `rest` on line i and possibly continuing on the
  // following lines; on success i is the line after the closing bracket.
  Result<std::vector<double>> flow(std::size_t& i, std::string_view rest,
                                   std::string_view field) const {
    const std::size_t first = i;
    std::string text(rest.substr(1));
    while (text.find(']') == std::string::npos) {
      if (++i >= lines_.size()) return error(first, field, "unterminated '[' sequence");
      text += " ";
      text += line(i);
    }
    const std::size_t close = text.find(']');
    if (!trim(std::string_view(text).substr(close + 1)).empty()) {
      return error(i, field, "unexpected text after ']'");
    }
    ++i;
    std::vector<double> out;
    const std::string_view body = trim(std::string_view(text).substr(0, close));
    if (body.empty()) return out;
    std::size_t pos = 0;
    for (;;) {
      const std::size_t comma = body.find(',', pos);
      const std::string_view token = trim(body.substr(pos, comma - pos));
      std::optional<double> n = parse_number(token);
      if (!n) {
        return error(first, fmt::format("{}[{}]", field, out.size()),
                     fmt::format("'{}' is not a number", quote(token)));
      }
      out.push_back(*n);
      if (comma == std::string_view::npos) break;
      pos = comma + 1;
    }
    return out;
  }

  // The indented rows/cols/dt/data block of an !!opencv-matrix whose key is on line i; on
  // success i is the first line after the block.
  Result<Value> matrix(std::size_t& i, std::string_view key) const {
    const std::size_t head = i;
    std::optional<double> rows, cols;
    std::optional<std::string> dt;
    std::optional<std::vector<double>> data;
    for (i = skip_blank(i + 1); i < lines_.size(); i = skip_blank(i)) {
      const std::string_view l = line(i);
      if (l.front() != ' ' && l.front() != '\t') break;
      Result<std::pair<std::string, std::string_view>> kv = key_value(i, trim(l));
      if (!kv) return kv.error();
      const auto& [k, rest] = kv.value();
      const std::string field = fmt::format("{}.{}", key, k);
      const bool seen = (k == "rows" && rows) || (k == "cols" && cols) || (k == "dt" && dt) ||
                        (k == "data" && data);
      if (seen) return error(i, field, "duplicate key");
      if (k == "data") {
        if (!rest.starts_with('[')) return error(i, field, "expected a '[' sequence");
        Result<std::vector<double>> seq = flow(i, rest, field);
        if (!seq) return seq.error();
        data = std::move(seq).value();
        continue;
      }
      Result<Value> s = scalar(i, rest, field);
      if (!s) return s.error();
      if (k == "rows" || k == "cols") {
        if (s->kind != Value::Kind::kNumber) return error(i, field, "expected a number");
        (k == "rows" ? rows : cols) = s->number;
      } else if (k == "dt") {
        dt = s->text;
      } else {
        return error(i, field, "unknown key (an !!opencv-matrix has rows, cols, dt, data)");
      }
      ++i;
    }
    if (!rows || !cols || !dt || !data) {
      return error(head, key, "!!opencv-matrix needs rows, cols, dt and data");
    }
    return make_matrix(*rows, *cols, *dt, std::move(*data), where(head), source_, key);
  }

  std::string_view source_;
  std::vector<std::string_view> lines_;
};

Result<Fields> parse_json(std::string_view text, std::string_view source) {
  Result<nlohmann::json> parsed = farm::parse_json(text, source);
  if (!parsed.ok()) return parsed.error();
  const nlohmann::json& j = *parsed;
  if (!j.is_object()) return fail(std::string(source), "the top level must be a JSON object");
  Fields fields;
  for (const auto& item : j.items()) {
    const std::string key = item.key();
    const nlohmann::json& node = item.value();
    const auto ctx = [&](std::string_view sub) {
      return sub.empty() ? fmt::format("{}: {}", source, key)
                         : fmt::format("{}: {}.{}", source, key, sub);
    };
    Value v;
    if (node.is_number()) {
      v.kind = Value::Kind::kNumber;
      v.number = node.get<double>();
      v.text = node.dump();
    } else if (node.is_string()) {
      v.kind = Value::Kind::kString;
      v.text = node.get<std::string>();
    } else if (node.is_array()) {
      v.kind = Value::Kind::kSequence;
      for (std::size_t k = 0; k < node.size(); ++k) {
        if (!node[k].is_number()) {
          return fail(ctx(fmt::format("[{}]", k)),
                      fmt::format("{} is not a number", quote(node[k].dump())));
        }
        v.numbers.push_back(node[k].get<double>());
      }
    } else if (node.is_object()) {
      for (const auto& sub_item : node.items()) {
        const std::string& sub = sub_item.key();
        if (sub != "type_id" && sub != "rows" && sub != "cols" && sub != "dt" && sub != "data") {
          return fail(ctx(sub), "unknown key (an opencv-matrix has type_id, rows, cols, dt, data)");
        }
      }
      const auto type = node.find("type_id");
      if (type == node.end() || !type->is_string() || *type != "opencv-matrix") {
        return fail(ctx("type_id"), "nested objects must be \"type_id\": \"opencv-matrix\"");
      }
      for (const char* sub : {"rows", "cols", "dt", "data"}) {
        if (!node.contains(sub)) return fail(ctx(sub), "missing (an opencv-matrix needs it)");
      }
      if (!node["rows"].is_number()) return fail(ctx("rows"), "expected a number");
      if (!node["cols"].is_number()) return fail(ctx("cols"), "expected a number");
      if (!node["dt"].is_string()) return fail(ctx("dt"), "expected a string");
      if (!node["data"].is_array()) return fail(ctx("data"), "expected an array");
      std::vector<double> data;
      for (std::size_t k = 0; k < node["data"].size(); ++k) {
        const nlohmann::json& e = node["data"][k];
        if (!e.is_number()) {
          return fail(ctx(fmt::format("data[{}]", k)),
                      fmt::format("{} is not a number", quote(e.dump())));
        }
        data.push_back(e.get<double>());
      }
      Result<Value> m =
          make_matrix(node["rows"].get<double>(), node["cols"].get<double>(),
                      node["dt"].get<std::string>(), std::move(data), "", source, key);
      if (!m) return m.error();
      v = std::move(m).value();
    } else {
      return fail(ctx(""), fmt::format("unsupported value {}", quote(node.dump())));
    }
    fields.push_back({key, std::move(v)});
  }
  return fields;
}

// ---------------------------------------------------------------------------------------------
// Fields → Camera

class Interpreter {
 public:
  Interpreter(const Fields& fields, std::string_view source) : fields_(fields), source_(source) {}

  Result<Camera> run() const {
    for (std::size_t a = 0; a < fields_.size(); ++a) {
      const Field& f = fields_[a];
      if (std::find(kKeys.begin(), kKeys.end(), f.key) == kKeys.end()) {
        return fail(ctx(f.key), f.value.where +
                                    "unknown key (a camera file has image_width, image_height, "
                                    "camera_matrix, distortion_coefficients, rvec, R, tvec)");
      }
      for (std::size_t b = 0; b < a; ++b) {
        if (fields_[b].key == f.key) return fail(ctx(f.key), f.value.where + "duplicate key");
      }
    }
    Camera cam;
    Intrinsics& in = cam.intrinsics;
    for (auto [key, dst] :
         {std::pair{"image_width", &in.width_px}, std::pair{"image_height", &in.height_px}}) {
      const Value* v = find(key);
      if (v == nullptr) return fail(ctx(key), "missing");
      if (v->kind != Value::Kind::kNumber || v->number != std::floor(v->number) ||
          std::abs(v->number) > 1e9) {
        return fail(ctx(key),
                    v->where + fmt::format("expected an integer, got {}", quote(v->text)));
      }
      *dst = static_cast<int>(v->number);
    }

    const Value* kv = find("camera_matrix");
    if (kv == nullptr) return fail(ctx("camera_matrix"), "missing");
    Result<std::vector<double>> k = numbers(*kv, "camera_matrix", 3, 3);
    if (!k) return k.error();
    const std::vector<double>& km = *k;
    if (km[1] != 0) {
      return fail(ctx("camera_matrix"),
                  kv->where + fmt::format("skew K[0][1] = {} is not supported (must be 0)", km[1]));
    }
    if (km[3] != 0 || km[6] != 0 || km[7] != 0 || km[8] != 1) {
      return fail(ctx("camera_matrix"),
                  kv->where + fmt::format("K must be [fx 0 cx; 0 fy cy; 0 0 1], got K[1][0] = {}, "
                                          "last row ({}, {}, {})",
                                          km[3], km[6], km[7], km[8]));
    }
    in.fx_px = km[0];
    in.cx_px = km[2];
    in.fy_px = km[4];
    in.cy_px = km[5];

    if (const Value* dv = find("distortion_coefficients")) {
      Result<std::vector<double>> d = vector(*dv, "distortion_coefficients");
      if (!d) return d.error();
      const std::vector<double>& dc = *d;
      const std::size_t n = dc.size();
      if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14) {
        return fail(ctx("distortion_coefficients"),
                    dv->where + fmt::format("{} coefficients (OpenCV uses 4, 5, 8, 12 or 14)", n));
      }
      for (std::size_t i = 5; i < n; ++i) {
        if (dc[i] != 0) {
          return fail(ctx(fmt::format("distortion_coefficients[{}]", i)),
                      dv->where + fmt::format("{}: only k1, k2, p1, p2, k3 are supported (the "
                                              "rational, thin-prism and tilt terms must be 0)",
                                              dc[i]));
        }
      }
      in.distortion = {dc[0], dc[1], dc[2], dc[3], n > 4 ? dc[4] : 0.0};
    }
    if (Status s = in.validate(fmt::format("{}: intrinsics", source_)); !s) return s.error();

    Result<Pose> pose = read_pose();
    if (!pose) return pose.error();
    cam.pose = *pose;
    return cam;
  }

 private:
  std::string ctx(std::string_view field) const { return fmt::format("{}: {}", source_, field); }

  const Value* find(std::string_view key) const {
    for (const Field& f : fields_) {
      if (f.key == key) return &f.value;
    }
    return nullptr;
  }

  // The row-major values of a rows×cols matrix (a flow sequence of rows·cols numbers is accepted).
  Result<std::vector<double>> numbers(const Value& v, std::string_view key, int rows,
                                      int cols) const {
    const bool shape_ok = (v.kind == Value::Kind::kMatrix && v.rows == rows && v.cols == cols) ||
                          (v.kind == Value::Kind::kSequence &&
                           v.numbers.size() == static_cast<std::size_t>(rows * cols));
    if (!shape_ok) {
      return fail(ctx(key), v.where + fmt::format("expected a {}×{} matrix, got {}", rows, cols,
                                                  describe(v)));
    }
    for (std::size_t i = 0; i < v.numbers.size(); ++i) {
      if (!std::isfinite(v.numbers[i])) {
        return fail(ctx(fmt::format("{}.data[{}]", key, i)),
                    v.where + fmt::format("{} must be finite", v.numbers[i]));
      }
    }
    return v.numbers;
  }

  // A row or column vector or a flow sequence.
  Result<std::vector<double>> vector(const Value& v, std::string_view key) const {
    const bool ok = v.kind == Value::Kind::kSequence ||
                    (v.kind == Value::Kind::kMatrix && (v.rows == 1 || v.cols == 1));
    if (!ok) return fail(ctx(key), v.where + fmt::format("expected a vector, got {}", describe(v)));
    for (std::size_t i = 0; i < v.numbers.size(); ++i) {
      if (!std::isfinite(v.numbers[i])) {
        return fail(ctx(fmt::format("{}.data[{}]", key, i)),
                    v.where + fmt::format("{} must be finite", v.numbers[i]));
      }
    }
    return v.numbers;
  }

  Result<Vec3> vec3(const Value& v, std::string_view key) const {
    Result<std::vector<double>> x = vector(v, key);
    if (!x) return x.error();
    if (x->size() != 3) {
      return fail(ctx(key), v.where + fmt::format("expected 3 values, got {}", x->size()));
    }
    return Vec3((*x)[0], (*x)[1], (*x)[2]);
  }

  static std::string describe(const Value& v) {
    switch (v.kind) {
      case Value::Kind::kNumber:
        return fmt::format("the number {}", quote(v.text));
      case Value::Kind::kString:
        return fmt::format("the string '{}'", quote(v.text));
      case Value::Kind::kSequence:
        return fmt::format("a sequence of {} numbers", v.numbers.size());
      case Value::Kind::kMatrix:
        return fmt::format("a {}×{} matrix", v.rows, v.cols);
    }
    return "?";
  }

  // Extrinsics are optional as a whole (an intrinsics-only calibration file gives the identity
  // pose); when present, tvec and at least one of rvec and R are required, and they must agree.
  Result<Pose> read_pose() const {
    const Value* rv = find("rvec");
    const Value* rm = find("R");
    const Value* tv = find("tvec");
    Pose pose;
    if (rv == nullptr && rm == nullptr && tv == nullptr) return pose;
    if (tv == nullptr) return fail(ctx("tvec"), "missing (rvec or R is given)");
    if (rv == nullptr && rm == nullptr) return fail(ctx("rvec"), "missing (tvec is given)");
    Result<Vec3> t = vec3(*tv, "tvec");
    if (!t) return t.error();
    std::optional<Vec3> r;
    if (rv != nullptr) {
      Result<Vec3> x = vec3(*rv, "rvec");
      if (!x) return x.error();
      r = *x;
      pose = Pose::from_rvec_tvec(*r, *t);
    }
    if (rm != nullptr) {
      Result<std::vector<double>> m = numbers(*rm, "R", 3, 3);
      if (!m) return m.error();
      Mat3 rot;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) rot[j][i] = (*m)[3 * i + j];
      }
      const Mat3 gram = glm::transpose(rot) * rot;
      double off = 0;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) off = std::max(off, std::abs(gram[j][i] - (i == j ? 1 : 0)));
      }
      const double det = glm::determinant(rot);
      if (!(off <= kRotationTolerance) || !(det > 0)) {
        return fail(ctx("R"), rm->where + fmt::format("not a rotation: max |RᵀR − I| = {:.3g}, "
                                                      "det = {:.6g}",
                                                      off, det));
      }
      if (r) {
        double diff = 0;
        for (int j = 0; j < 3; ++j) {
          for (int i = 0; i < 3; ++i) {
            diff = std::max(diff, std::abs(pose.camera_from_world_R[j][i] - rot[j][i]));
          }
        }
        if (!(diff <= kRotationTolerance)) {
          return fail(ctx("rvec"),
                      rv->where + fmt::format("rvec ({}, {}, {}) and R disagree by {:.3g}", r->x,
                                              r->y, r->z, diff));
        }
      }
      // R is the exact matrix; rvec only went through Rodrigues.
      pose.camera_from_world_R = rot;
      pose.camera_from_world_t = *t;
    }
    return pose;
  }

  const Fields& fields_;
  std::string_view source_;
};

}  // namespace

Result<Camera> parse_opencv_camera(std::string_view text, std::string_view source) {
  std::string_view body = text;
  if (body.starts_with("\xEF\xBB\xBF")) body.remove_prefix(3);  // UTF-8 byte-order mark
  const std::size_t first = body.find_first_not_of(" \t\r\n");
  if (first == std::string_view::npos) return fail(std::string(source), "empty camera file");
  Result<Fields> fields =
      body[first] == '{' ? parse_json(body, source) : YamlReader(body, source).parse();
  if (!fields) return fields.error();
  return Interpreter(*fields, source).run();
}

}  // namespace farm::camera
