#include "core/config/json_document.h"

#include <superodom/json_params.hpp>

#include <algorithm>
#include <cstdlib>
#include <set>
#include <vector>

namespace superodom {

using json_params::ParamError;
using nlohmann::json;

JsonSyntaxError::JsonSyntaxError(size_t line, size_t column, const std::string& detail)
    : std::runtime_error("line " + std::to_string(line) + ", column " + std::to_string(column) +
                         ": " + detail),
      line_(line),
      column_(column),
      detail_(detail) {}

namespace {

// Tracks the JSON pointer of the container being parsed, so that the SAX-style parser callback
// can name where a duplicate key sits.
class DuplicateKeyCheck {
 public:
  static constexpr size_t kMaxDepth = 64;

  bool operator()(int /*depth*/, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        // A configuration is a few levels deep; refusing absurd nesting keeps the recursive
        // walks over the document (substitution, dump) far from the stack limit.
        if (frames_.size() >= kMaxDepth) {
          throw ParamError(containerPath(),
                           "nesting deeper than " + std::to_string(kMaxDepth) + " levels");
        }
        frames_.emplace_back(event == json::parse_event_t::array_start);
        break;
      case json::parse_event_t::key: {
        Frame& top = frames_.back();
        top.key = parsed.get<std::string>();
        if (!top.keys.insert(top.key).second) {
          throw ParamError(containerPath() + "/" + json_params::detail::escapeToken(top.key),
                           "duplicate key (each key may appear once per object)");
        }
        break;
      }
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        frames_.pop_back();
        elementDone();
        break;
      case json::parse_event_t::value:
        elementDone();
        break;
    }
    return true;
  }

 private:
  struct Frame {
    explicit Frame(bool is_array) : array(is_array) {}
    bool array = false;
    size_t index = 0;
    std::set<std::string> keys;
    std::string key;
  };

  void elementDone() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().index;
  }

  std::string containerPath() const {
    std::string path;
    for (size_t i = 0; i + 1 < frames_.size(); ++i) {
      const Frame& parent = frames_[i];
      path += "/" + (parent.array ? std::to_string(parent.index)
                                  : json_params::detail::escapeToken(parent.key));
    }
    return path;
  }

  std::vector<Frame> frames_;
};

bool isNameStart(char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || c == '_'; }
bool isNameChar(char c) { return isNameStart(c) || (c >= '0' && c <= '9'); }

}  // namespace

json parseJsonDocument(const std::string& text) {
  try {
    return json::parse(text, DuplicateKeyCheck());
  } catch (const json::parse_error& e) {
    const auto pos = json_params::positionOf(text, e.byte == 0 ? 0 : e.byte - 1);
    throw JsonSyntaxError(pos.line, pos.column, json_params::exceptionDetail(e));
  } catch (const json::exception& e) {
    // e.g. out_of_range.406 "number overflow parsing '1e400'": nlohmann gives no position.
    throw ParamError("", "malformed JSON: " + json_params::exceptionDetail(e));
  }
}

std::optional<std::string> environmentLookup(const std::string& name) {
  const char* v = std::getenv(name.c_str());
  if (v == nullptr) return std::nullopt;
  return std::string(v);
}

std::string substituteVariables(const std::string& value, const std::string& path,
                                const VariableLookup& lookup) {
  std::string out;
  out.reserve(value.size());
  size_t i = 0;
  while (i < value.size()) {
    if (value.compare(i, 3, "$${") == 0) {
      out += "${";
      i += 3;
      continue;
    }
    if (value.compare(i, 2, "${") != 0) {
      out += value[i++];
      continue;
    }
    const size_t close = value.find('}', i + 2);
    if (close == std::string::npos) {
      throw ParamError(
          path, "unterminated '${' in " + json(value).dump() + " (write $${ for a literal ${)");
    }
    const std::string body = value.substr(i + 2, close - i - 2);
    const size_t sep = body.find(":-");
    const std::string name = body.substr(0, sep);
    const bool valid = !name.empty() && isNameStart(name[0]) &&
                       std::all_of(name.begin(), name.end(), [](char c) { return isNameChar(c); });
    if (!valid) {
      throw ParamError(path, "invalid variable reference '${" + body +
                                 "}' (expected ${NAME} or ${NAME:-default}, NAME of letters, "
                                 "digits and '_')");
    }
    const std::optional<std::string> v = lookup(name);
    if (sep != std::string::npos) {
      out += (v && !v->empty()) ? *v : body.substr(sep + 2);
    } else if (v) {
      out += *v;
    } else {
      throw ParamError(path, "environment variable '" + name + "' is not set (in " +
                                 json(value).dump() + "; write ${" + name +
                                 ":-default} to give a default)");
    }
    i = close + 1;
  }
  return out;
}

void substituteVariables(json& doc, const std::string& path, const VariableLookup& lookup) {
  if (doc.is_string()) {
    doc = substituteVariables(doc.get<std::string>(), path, lookup);
  } else if (doc.is_object()) {
    for (auto it = doc.begin(); it != doc.end(); ++it) {
      substituteVariables(it.value(), json_params::detail::join(path, it.key()), lookup);
    }
  } else if (doc.is_array()) {
    for (size_t k = 0; k < doc.size(); ++k) {
      substituteVariables(doc[k], json_params::detail::join(path, k), lookup);
    }
  }
}

}  // namespace superodom
