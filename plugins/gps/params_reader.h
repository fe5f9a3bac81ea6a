// Validating reader of a plugin's "params" JSON object. Every error is one line naming the
// plugin, the JSON path (JSON-pointer style, as in superodom/json_params.hpp) and the problem
// ("gps: params/min_status: expected an integer, got string"); keys the plugin does not read
// are errors (a typo must not silently fall back to a default).
#pragma once

#include <superodom/plugin.hpp>

#include <nlohmann/json.hpp>

#include <set>
#include <stdexcept>
#include <string>

namespace superodom::gps {

// Reaches the host as SOD_INVALID_ARGUMENT from create(), with the message verbatim.
class ParamsError : public PluginError {
 public:
  explicit ParamsError(const std::string& what) : PluginError(what, SOD_INVALID_ARGUMENT) {}
};

class ParamReader {
 public:
  // Parses `json_text`, which must be a JSON object. `path` is the JSON path of this object.
  ParamReader(std::string plugin_id, const std::string& json_text, std::string path = "params")
      : id_(std::move(plugin_id)), path_(std::move(path)) {
    try {
      json_ = nlohmann::json::parse(json_text.empty() ? std::string("{}") : json_text);
    } catch (const nlohmann::json::parse_error& e) {
      fail(path_, std::string("invalid JSON: ") + e.what());
    }
    if (!json_.is_object())
      fail(path_, std::string("expected an object, got ") + json_.type_name());
  }

  // A nested object (absent = empty object).
  ParamReader child(const std::string& key) {
    const nlohmann::json* v = find(key);
    return ParamReader(id_, v ? v->dump() : std::string("{}"), path_ + "/" + key);
  }
  bool has(const std::string& key) const { return json_.contains(key); }

  double number(const std::string& key, double def) {
    const nlohmann::json* v = find(key);
    if (!v) return def;
    if (!v->is_number())
      fail(path_ + "/" + key, std::string("expected a number, got ") + v->type_name());
    return v->get<double>();
  }
  bool boolean(const std::string& key, bool def) {
    const nlohmann::json* v = find(key);
    if (!v) return def;
    if (!v->is_boolean())
      fail(path_ + "/" + key, std::string("expected a boolean, got ") + v->type_name());
    return v->get<bool>();
  }
  int integer(const std::string& key, int def) {
    const nlohmann::json* v = find(key);
    if (!v) return def;
    if (!v->is_number_integer())
      fail(path_ + "/" + key, std::string("expected an integer, got ") + v->type_name());
    return v->get<int>();
  }

  // Range checks on values already read: fail with the key's path when `ok` is false.
  void require(bool ok, const std::string& key, const std::string& problem) const {
    if (!ok) fail(path_ + "/" + key, problem);
  }
  double positive(const std::string& key, double def) {
    const double v = number(key, def);
    require(v > 0.0, key, "must be > 0, got " + std::to_string(v));
    return v;
  }
  double nonNegative(const std::string& key, double def) {
    const double v = number(key, def);
    require(v >= 0.0, key, "must be >= 0, got " + std::to_string(v));
    return v;
  }

  // Call after reading every key: any key never read is an error.
  void rejectUnknownKeys() const {
    for (auto it = json_.begin(); it != json_.end(); ++it)
      if (!read_.count(it.key())) fail(path_ + "/" + it.key(), "unknown key");
  }

  [[noreturn]] void fail(const std::string& path, const std::string& problem) const {
    throw ParamsError(id_ + ": " + path + ": " + problem);
  }

 private:
  const nlohmann::json* find(const std::string& key) {
    read_.insert(key);
    auto it = json_.find(key);
    return it == json_.end() ? nullptr : &*it;
  }

  std::string id_, path_;
  nlohmann::json json_;
  std::set<std::string> read_;
};

}  // namespace superodom::gps
