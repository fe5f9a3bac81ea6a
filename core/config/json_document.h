// Reading a JSON document the way the deployment file is read: strict JSON (no comments, no
// NaN), duplicate keys rejected, and `${VAR}` / `${VAR:-default}` substituted in string values.
// Errors are json_params::ParamError (JSON pointer + problem) or JsonSyntaxError (line:column).
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>

namespace superodom {

// Malformed JSON text; line and column are 1-based (columns count UTF-8 characters).
class JsonSyntaxError : public std::runtime_error {
 public:
  JsonSyntaxError(size_t line, size_t column, const std::string& detail);
  size_t line() const { return line_; }
  size_t column() const { return column_; }
  const std::string& detail() const { return detail_; }

 private:
  size_t line_, column_;
  std::string detail_;
};

// Parses strict JSON. A key repeated within one object is a ParamError at its JSON pointer
// ("/sensors/lidar: duplicate key") — nlohmann would otherwise keep the last one silently.
// Nesting deeper than 64 levels is a ParamError too.
nlohmann::json parseJsonDocument(const std::string& text);

// Looks a variable up; the default reads the process environment.
using VariableLookup = std::function<std::optional<std::string>(const std::string& name)>;
std::optional<std::string> environmentLookup(const std::string& name);

// Substitutes `${NAME}` and `${NAME:-default}` in `value` (found at JSON pointer `path`, for
// messages). NAME is [A-Za-z_][A-Za-z0-9_]*. The default applies when NAME is unset or empty;
// `${NAME}` with NAME unset is an error; `$${` is a literal `${`. No recursive expansion.
std::string substituteVariables(const std::string& value, const std::string& path,
                                const VariableLookup& lookup = environmentLookup);

// Applies substituteVariables to every string value of `doc` (object keys are left alone).
void substituteVariables(nlohmann::json& doc, const std::string& path = "",
                         const VariableLookup& lookup = environmentLookup);

}  // namespace superodom
