// superodom/json_params.hpp — a small validating reader for JSON parameter objects.
//
// Optional helper for plugin authors (and used by the core for the deployment file). Header-only;
// requires nothing but nlohmann/json.hpp (3.10 or newer) and C++17.
//
// Every error is a ParamError whose what() is "<path>: <problem>", where <path> is a JSON pointer
// (RFC 6901) into the document, e.g.
//   /plugins/0/params/voxel_size: expected a number, got string "abc"
//   /plugins/1/name: required field is missing
//   /plugins/0/params/voxl_size: unknown key (did you mean 'voxel_size'?)
//
// Usage (a plugin's constructor, with the deployment's "params" text):
//   nlohmann::json j = superodom::json_params::parse(params_json, "params");
//   superodom::json_params::Reader r(j, "params");
//   double voxel = r.get<double>("voxel_size", 0.2, json_params::Range::greaterThan(0));
//   std::string topic = r.require<std::string>("topic");
//   std::string mode = r.oneOf("mode", {"replay", "realtime"}, "replay");
//   auto t = r.require<std::array<double, 3>>("translation");
//   auto w = r.object("weighting");  // nested Reader, path .../weighting; empty if absent
//   w.finish();
//   r.finish();  // throws on the first key that nothing asked for
//
// A Reader remembers every key it was asked about (present or not). finish() reports each key of
// the object that was never asked about as unknown, suggesting the closest asked-about key by
// edit distance. Keys equal to "$schema" or starting with "//" are comments and never unknown.
// A Reader refers to the JSON it reads: the json object must outlive it.
#pragma once

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace superodom {
namespace json_params {

// what() == "<path>: <problem>". path() is a JSON pointer ("" is the document itself).
class ParamError : public std::runtime_error {
 public:
  ParamError(const std::string& path, const std::string& problem)
      : std::runtime_error((path.empty() ? std::string("/") : path) + ": " + problem),
        path_(path),
        problem_(problem) {}
  const std::string& path() const { return path_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string path_;
  std::string problem_;
};

// A closed interval [lo, hi] by default; either end can be made open. Range{0, 100} is [0, 100].
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;
  bool hi_open = false;

  static Range atLeast(double v) { return Range{v, std::numeric_limits<double>::infinity()}; }
  static Range greaterThan(double v) {
    return Range{v, std::numeric_limits<double>::infinity(), true, false};
  }
  static Range atMost(double v) { return Range{-std::numeric_limits<double>::infinity(), v}; }

  bool contains(double v) const {
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  std::string str() const {
    std::ostringstream s;
    s.precision(15);
    if (std::isinf(hi) && !std::isinf(lo)) {
      s << (lo_open ? "> " : ">= ") << lo;
    } else if (std::isinf(lo) && !std::isinf(hi)) {
      s << (hi_open ? "< " : "<= ") << hi;
    } else {
      s << "in " << (lo_open ? "(" : "[") << lo << ", " << hi << (hi_open ? ")" : "]");
    }
    return s.str();
  }
};

namespace detail {

// RFC 6901 escaping of one reference token: '~' -> "~0", '/' -> "~1".
inline std::string escapeToken(const std::string& key) {
  std::string out;
  out.reserve(key.size());
  for (char c : key) {
    if (c == '~') {
      out += "~0";
    } else if (c == '/') {
      out += "~1";
    } else {
      out += c;
    }
  }
  return out;
}

inline std::string join(const std::string& path, const std::string& key) {
  return path + "/" + escapeToken(key);
}
inline std::string join(const std::string& path, size_t index) {
  return path + "/" + std::to_string(index);
}

// "string \"abc\"", "number 3.5", "boolean true", "null", "array of 2", "object".
inline std::string describeValue(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
      return "null";
    case nlohmann::json::value_t::boolean:
      return std::string("boolean ") + (j.get<bool>() ? "true" : "false");
    case nlohmann::json::value_t::string: {
      std::string text = j.dump();  // quoted and escaped: stays on one line
      if (text.size() > 60) text = text.substr(0, 56) + "...\"";
      return "string " + text;
    }
    case nlohmann::json::value_t::number_integer:
    case nlohmann::json::value_t::number_unsigned:
    case nlohmann::json::value_t::number_float:
      return "number " + j.dump();
    case nlohmann::json::value_t::array:
      return "array of " + std::to_string(j.size());
    case nlohmann::json::value_t::object:
      return j.empty() ? "empty object" : "object";
    default:
      return "binary value";
  }
}

inline std::string fmtNumber(double v) {
  std::ostringstream s;
  s.precision(15);
  s << v;
  return s.str();
}

// Optimal string alignment distance (Levenshtein plus adjacent transpositions), ASCII
// case-insensitive: "Voxel_size" and "voxle_size" are both close to "voxel_size".
inline size_t editDistance(const std::string& a, const std::string& b) {
  auto lower = [](char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; };
  const size_t n = a.size(), m = b.size();
  std::vector<std::vector<size_t>> d(n + 1, std::vector<size_t>(m + 1, 0));
  for (size_t i = 0; i <= n; ++i) d[i][0] = i;
  for (size_t j = 0; j <= m; ++j) d[0][j] = j;
  for (size_t i = 1; i <= n; ++i) {
    for (size_t j = 1; j <= m; ++j) {
      const size_t cost = lower(a[i - 1]) == lower(b[j - 1]) ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && lower(a[i - 1]) == lower(b[j - 2]) &&
          lower(a[i - 2]) == lower(b[j - 1])) {
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
      }
    }
  }
  return d[n][m];
}

// The closest candidate within a distance a typo plausibly explains (a third of the word,
// at least 2), or "" when nothing is that close. Failing that, a candidate that the word is a
// truncation of, or that is a truncation of the word ("rotation" -> "rotation_xyzw"), when the
// shared part has at least 4 characters. Ties go to the first candidate in order.
inline std::string closest(const std::string& word, const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_d = std::numeric_limits<size_t>::max();
  for (const auto& c : candidates) {
    const size_t d = editDistance(word, c);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  const size_t limit = std::max<size_t>(2, std::max(word.size(), best.size()) / 3);
  if (best_d <= limit) return best;
  for (const auto& c : candidates) {
    const std::string& shorter = c.size() < word.size() ? c : word;
    const std::string& longer = c.size() < word.size() ? word : c;
    if (shorter.size() >= 4 && longer.compare(0, shorter.size(), shorter) == 0) return c;
  }
  return std::string();
}

inline std::string quotedList(const std::vector<std::string>& items) {
  std::string s;
  for (size_t i = 0; i < items.size(); ++i) {
    if (i) s += ", ";
    s += "'" + items[i] + "'";
  }
  return s;
}

// Conversion of a JSON value at `path` to T, with the words used in messages.
// noun(): "a number"; plural(): "numbers" (for "an array of 3 numbers").
template <typename T, typename Enable = void>
struct Convert;

template <>
struct Convert<bool> {
  static std::string noun() { return "a boolean"; }
  static std::string plural() { return "booleans"; }
  static bool from(const nlohmann::json& j, const std::string& path) {
    if (!j.is_boolean()) throw ParamError(path, "expected a boolean, got " + describeValue(j));
    return j.get<bool>();
  }
};

template <typename T>
struct Convert<T, std::enable_if_t<std::is_floating_point_v<T>>> {
  static std::string noun() { return "a number"; }
  static std::string plural() { return "numbers"; }
  static T from(const nlohmann::json& j, const std::string& path) {
    if (!j.is_number()) throw ParamError(path, "expected a number, got " + describeValue(j));
    const double v = j.get<double>();
    // Strict JSON has no NaN/Inf, but a document built in code can hold them.
    if (!std::isfinite(v)) throw ParamError(path, "expected a finite number, got " + fmtNumber(v));
    if (std::is_same_v<T, float> && std::abs(v) > std::numeric_limits<float>::max()) {
      throw ParamError(path, "number " + j.dump() + " does not fit a float");
    }
    return static_cast<T>(v);
  }
};

template <typename T>
struct Convert<T, std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>>> {
  static std::string noun() { return "an integer"; }
  static std::string plural() { return "integers"; }
  static T from(const nlohmann::json& j, const std::string& path) {
    if (j.is_number_unsigned()) {
      const auto v = j.get<uint64_t>();
      if (v > static_cast<uint64_t>(std::numeric_limits<T>::max())) outOfType(j, path);
      return static_cast<T>(v);
    }
    if (j.is_number_integer()) {
      const auto v = j.get<int64_t>();
      if (v < static_cast<int64_t>(std::numeric_limits<T>::min()) ||
          (v > 0 &&
           static_cast<uint64_t>(v) > static_cast<uint64_t>(std::numeric_limits<T>::max())))
        outOfType(j, path);
      return static_cast<T>(v);
    }
    if (j.is_number_float()) {
      // 10.0 is an integer written as a float; 10.5 is not.
      const double v = j.get<double>();
      if (std::isfinite(v) && std::floor(v) == v) {
        if (v < static_cast<double>(std::numeric_limits<T>::min()) ||
            v > static_cast<double>(std::numeric_limits<T>::max()))
          outOfType(j, path);
        return static_cast<T>(v);
      }
    }
    throw ParamError(path, "expected an integer, got " + describeValue(j));
  }
  [[noreturn]] static void outOfType(const nlohmann::json& j, const std::string& path) {
    throw ParamError(
        path, "expected an integer in [" + std::to_string(std::numeric_limits<T>::min()) + ", " +
                  std::to_string(std::numeric_limits<T>::max()) + "], got " + j.dump());
  }
};

template <>
struct Convert<std::string> {
  static std::string noun() { return "a string"; }
  static std::string plural() { return "strings"; }
  static std::string from(const nlohmann::json& j, const std::string& path) {
    if (!j.is_string()) throw ParamError(path, "expected a string, got " + describeValue(j));
    return j.get<std::string>();
  }
};

template <>
struct Convert<nlohmann::json> {
  static std::string noun() { return "a JSON value"; }
  static std::string plural() { return "JSON values"; }
  static nlohmann::json from(const nlohmann::json& j, const std::string&) { return j; }
};

template <typename T, size_t N>
struct Convert<std::array<T, N>> {
  static std::string noun() {
    return "an array of " + std::to_string(N) + " " + Convert<T>::plural();
  }
  static std::string plural() {
    return "arrays of " + std::to_string(N) + " " + Convert<T>::plural();
  }
  static std::array<T, N> from(const nlohmann::json& j, const std::string& path) {
    if (!j.is_array() || j.size() != N) {
      throw ParamError(path, "expected " + noun() + ", got " + describeValue(j));
    }
    std::array<T, N> out{};
    for (size_t i = 0; i < N; ++i) out[i] = Convert<T>::from(j[i], join(path, i));
    return out;
  }
};

template <typename T>
struct Convert<std::vector<T>> {
  static std::string noun() { return "an array of " + Convert<T>::plural(); }
  static std::string plural() { return "arrays of " + Convert<T>::plural(); }
  static std::vector<T> from(const nlohmann::json& j, const std::string& path) {
    if (!j.is_array()) throw ParamError(path, "expected " + noun() + ", got " + describeValue(j));
    std::vector<T> out;
    out.reserve(j.size());
    for (size_t i = 0; i < j.size(); ++i) out.push_back(Convert<T>::from(j[i], join(path, i)));
    return out;
  }
};

// A JSON object with arbitrary keys and values of one type, e.g. {"/imu/data": "imu"}.
template <typename T>
struct Convert<std::map<std::string, T>> {
  static std::string noun() { return "an object of " + Convert<T>::plural(); }
  static std::string plural() { return "objects of " + Convert<T>::plural(); }
  static std::map<std::string, T> from(const nlohmann::json& j, const std::string& path) {
    if (!j.is_object()) throw ParamError(path, "expected " + noun() + ", got " + describeValue(j));
    std::map<std::string, T> out;
    for (auto it = j.begin(); it != j.end(); ++it) {
      out.emplace(it.key(), Convert<T>::from(it.value(), join(path, it.key())));
    }
    return out;
  }
};

// Range checks: a number against the range; arrays, vectors and maps element by element.
template <typename T>
void checkRange(const T& v, const Range& range, const std::string& path);
template <typename T, size_t N>
void checkRange(const std::array<T, N>& v, const Range& range, const std::string& path);
template <typename T>
void checkRange(const std::vector<T>& v, const Range& range, const std::string& path);
template <typename T>
void checkRange(const std::map<std::string, T>& v, const Range& range, const std::string& path);

template <typename T>
void checkRange(const T& v, const Range& range, const std::string& path) {
  if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
    if (!range.contains(static_cast<double>(v))) {
      throw ParamError(
          path, "expected a value " + range.str() + ", got " + fmtNumber(static_cast<double>(v)));
    }
  } else {
    (void)v;
    (void)range;
    throw ParamError(path, "a Range applies to numbers only (caller bug)");
  }
}
template <typename T, size_t N>
void checkRange(const std::array<T, N>& v, const Range& range, const std::string& path) {
  for (size_t i = 0; i < N; ++i) checkRange(v[i], range, join(path, i));
}
template <typename T>
void checkRange(const std::vector<T>& v, const Range& range, const std::string& path) {
  for (size_t i = 0; i < v.size(); ++i) checkRange(v[i], range, join(path, i));
}
template <typename T>
void checkRange(const std::map<std::string, T>& v, const Range& range, const std::string& path) {
  for (const auto& [k, e] : v) checkRange(e, range, join(path, k));
}

}  // namespace detail

// 1-based line and column of byte `offset` (0-based) in `text`; columns count UTF-8 characters.
struct TextPosition {
  size_t line = 1;
  size_t column = 1;
};
inline TextPosition positionOf(const std::string& text, size_t offset) {
  TextPosition pos;
  const size_t stop = std::min(offset, text.size());
  for (size_t i = 0; i < stop; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '\n') {
      ++pos.line;
      pos.column = 1;
    } else if ((c & 0xC0) != 0x80) {  // not a UTF-8 continuation byte
      ++pos.column;
    }
  }
  return pos;
}

// The problem part of a nlohmann exception message, without "[json.exception.x.y] " and
// without nlohmann's own "parse error at line L, column C: " (we compute our own position).
inline std::string exceptionDetail(const nlohmann::json::exception& e) {
  std::string detail = e.what();
  const auto bracket = detail.find("] ");
  if (bracket != std::string::npos) detail = detail.substr(bracket + 2);
  if (detail.rfind("parse error", 0) == 0) {
    const auto colon = detail.find(": ");
    if (colon != std::string::npos) detail = detail.substr(colon + 2);
  }
  return detail;
}

// Parses JSON text; a syntax error becomes a ParamError at `path`:
//   "<path>: malformed JSON at line 3, column 5: syntax error while parsing ..."
inline nlohmann::json parse(const std::string& text, const std::string& path = "") {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    // e.byte is the 1-based index of the byte where parsing stopped.
    const TextPosition pos = positionOf(text, e.byte == 0 ? 0 : e.byte - 1);
    throw ParamError(path, "malformed JSON at line " + std::to_string(pos.line) + ", column " +
                               std::to_string(pos.column) + ": " + exceptionDetail(e));
  } catch (const nlohmann::json::exception& e) {
    throw ParamError(path, "malformed JSON: " + exceptionDetail(e));
  }
}

// Reads the members of one JSON object, recording which keys were asked for.
class Reader {
 public:
  // Throws ParamError at `path` unless `j` is an object.
  explicit Reader(const nlohmann::json& j, std::string path = "") : j_(&j), path_(std::move(path)) {
    if (!j.is_object()) {
      throw ParamError(path_, "expected an object, got " + detail::describeValue(j));
    }
  }

  const std::string& path() const { return path_; }
  const nlohmann::json& json() const { return *j_; }
  // JSON pointer of a member of this object.
  std::string pathOf(const std::string& key) const { return detail::join(path_, key); }

  // True if the key is present (null counts as present). Records the key as known.
  bool has(const std::string& key) {
    known(key);
    return j_->contains(key);
  }

  // Required member: "<path>/<key>: required field is missing" when absent.
  template <typename T>
  T require(const std::string& key, const std::optional<Range>& range = std::nullopt) {
    known(key);
    const auto it = j_->find(key);
    if (it == j_->end()) missing(key, "required field is missing");
    return convert<T>(*it, key, range);
  }

  // Optional member with a default (the default is not range-checked).
  template <typename T>
  T get(const std::string& key, const T& default_value,
        const std::optional<Range>& range = std::nullopt) {
    known(key);
    const auto it = j_->find(key);
    if (it == j_->end()) return default_value;
    return convert<T>(*it, key, range);
  }
  // String literal defaults: get<std::string>("mode", "replay").
  std::string get(const std::string& key, const char* default_value) {
    return get<std::string>(key, std::string(default_value));
  }

  // Optional member without a default.
  template <typename T>
  std::optional<T> optional(const std::string& key,
                            const std::optional<Range>& range = std::nullopt) {
    known(key);
    const auto it = j_->find(key);
    if (it == j_->end()) return std::nullopt;
    return convert<T>(*it, key, range);
  }

  // A string that must be one of `choices`; `default_value` when absent (required if nullopt).
  std::string oneOf(const std::string& key, const std::vector<std::string>& choices,
                    const std::optional<std::string>& default_value = std::nullopt) {
    known(key);
    const auto it = j_->find(key);
    if (it == j_->end()) {
      if (default_value) return *default_value;
      missing(key,
              "required field is missing (expected one of " + detail::quotedList(choices) + ")");
    }
    const std::string v = convert<std::string>(*it, key, std::nullopt);
    if (std::find(choices.begin(), choices.end(), v) != choices.end()) return v;
    std::string problem =
        "expected one of " + detail::quotedList(choices) + ", got " + detail::describeValue(*it);
    const std::string near = detail::closest(v, choices);
    if (!near.empty()) problem += " (did you mean '" + near + "'?)";
    throw ParamError(pathOf(key), problem);
  }

  // Nested object as a Reader with path <path>/<key>. An absent key gives a Reader over an
  // empty object, so optional sections fall back to their defaults.
  Reader object(const std::string& key) {
    known(key);
    const auto it = j_->find(key);
    if (it == j_->end()) return Reader(emptyObject(), pathOf(key));
    return Reader(*it, pathOf(key));
  }
  // Nested object that must be present.
  Reader requireObject(const std::string& key) {
    known(key);
    const auto it = j_->find(key);
    if (it == j_->end()) missing(key, "required field is missing");
    return Reader(*it, pathOf(key));
  }

  // Array of objects as Readers with paths <path>/<key>/<i>; absent means empty.
  std::vector<Reader> objects(const std::string& key) {
    known(key);
    std::vector<Reader> out;
    const auto it = j_->find(key);
    if (it == j_->end()) return out;
    if (!it->is_array()) {
      throw ParamError(pathOf(key),
                       "expected an array of objects, got " + detail::describeValue(*it));
    }
    for (size_t i = 0; i < it->size(); ++i) {
      out.emplace_back((*it)[i], detail::join(pathOf(key), i));
    }
    return out;
  }

  // The raw member (e.g. an opaque sub-document), or nullptr if absent. Records the key.
  const nlohmann::json* raw(const std::string& key) {
    known(key);
    const auto it = j_->find(key);
    return it == j_->end() ? nullptr : &*it;
  }

  // Keys present in this object that are not comments, in document (sorted) order. Marks them
  // all as known: use this for objects whose keys are names (e.g. a map of sensors).
  std::vector<std::string> keys() {
    std::vector<std::string> out;
    for (auto it = j_->begin(); it != j_->end(); ++it) {
      if (isComment(it.key())) continue;
      known(it.key());
      out.push_back(it.key());
    }
    return out;
  }

  // Throws ParamError for the first key present but never asked about:
  //   "<path>/<key>: unknown key (did you mean 'voxel_size'?)"
  void finish() const {
    std::vector<std::string> candidates(asked_order_.begin(), asked_order_.end());
    for (auto it = j_->begin(); it != j_->end(); ++it) {
      const std::string& k = it.key();
      if (isComment(k) || asked_.count(k)) continue;
      std::string problem = "unknown key";
      const std::string near = detail::closest(k, candidates);
      if (!near.empty()) {
        problem += " (did you mean '" + near + "'?)";
      } else if (!candidates.empty()) {
        std::vector<std::string> sorted = candidates;
        std::sort(sorted.begin(), sorted.end());
        problem += " (known keys: " + detail::quotedList(sorted) + ")";
      }
      throw ParamError(pathOf(k), problem);
    }
  }

  // "$schema" and keys beginning with "//" are documentation, never unknown.
  static bool isComment(const std::string& key) {
    return key == "$schema" || key.rfind("//", 0) == 0;
  }

 private:
  // A required key is absent. When a present key not read so far looks like a misspelling of
  // it, say so: the typo is usually the real error.
  [[noreturn]] void missing(const std::string& key, const std::string& problem) const {
    // Strict: at most two edits, so a sibling key that merely shares a suffix is not blamed.
    std::string typo;
    size_t best = 3;
    for (auto it = j_->begin(); it != j_->end(); ++it) {
      const std::string& k = it.key();
      if (isComment(k) || asked_.count(k)) continue;
      const size_t d = detail::editDistance(k, key);
      if (d < best) {
        best = d;
        typo = k;
      }
    }
    if (!typo.empty())
      throw ParamError(pathOf(key),
                       problem + "; is '" + pathOf(typo) + "' (unknown key) a misspelling of it?");
    throw ParamError(pathOf(key), problem);
  }

  static const nlohmann::json& emptyObject() {
    static const nlohmann::json empty = nlohmann::json::object();
    return empty;
  }

  void known(const std::string& key) {
    if (asked_.insert(key).second) asked_order_.push_back(key);
  }

  template <typename T>
  T convert(const nlohmann::json& v, const std::string& key, const std::optional<Range>& range) {
    const std::string p = pathOf(key);
    T out = detail::Convert<T>::from(v, p);
    if (range) detail::checkRange(out, *range, p);
    return out;
  }

  const nlohmann::json* j_;
  std::string path_;
  std::set<std::string> asked_;
  std::vector<std::string> asked_order_;
};

}  // namespace json_params
}  // namespace superodom
