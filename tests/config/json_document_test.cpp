// The JSON document rules under the deployment file: duplicate keys and ${VAR} substitution.
#include "core/config/json_document.h"

#include <superodom/json_params.hpp>

#include <gtest/gtest.h>

#include <map>

using nlohmann::json;
using superodom::JsonSyntaxError;
using superodom::parseJsonDocument;
using superodom::substituteVariables;
using superodom::json_params::ParamError;

namespace {

std::optional<std::string> fakeEnv(const std::string& name) {
  static const std::map<std::string, std::string> env = {
      {"ROOT", "/data"}, {"EMPTY", ""}, {"_X1", "x"}};
  const auto it = env.find(name);
  if (it == env.end()) return std::nullopt;
  return it->second;
}

std::string sub(const std::string& s) { return substituteVariables(s, "/p", fakeEnv); }

std::string subError(const std::string& s) {
  try {
    sub(s);
  } catch (const ParamError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a ParamError for " << s;
  return "";
}

}  // namespace

TEST(JsonDocument, DuplicateKeysNameTheirPath) {
  try {
    parseJsonDocument(R"({"plugins": [{"a": 1}, {"b": {"c": [1, {"d": 1, "d": 2}]}}]})");
    FAIL() << "expected a ParamError";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.path(), "/plugins/1/b/c/1/d");
  }
  try {
    parseJsonDocument(R"({"topics": {"/a/b": "x", "/a/b": "y"}})");
    FAIL() << "expected a ParamError";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.path(), "/topics/~1a~1b");
  }
  // The same key in sibling objects is fine.
  EXPECT_NO_THROW(
      parseJsonDocument(R"({"a": {"x": 1}, "b": {"x": 2}, "c": [{"x": 1}, {"x": 2}]})"));
}

TEST(JsonDocument, SyntaxErrorHasLineAndColumn) {
  try {
    parseJsonDocument("{\n  \"a\": [1, 2,, 3]\n}");
    FAIL() << "expected a JsonSyntaxError";
  } catch (const JsonSyntaxError& e) {
    EXPECT_EQ(e.line(), 2u);
    EXPECT_EQ(e.column(), 14u);  // the second comma
  }
}

TEST(JsonDocument, Substitution) {
  EXPECT_EQ(sub("${ROOT}/bag"), "/data/bag");
  EXPECT_EQ(sub("a${ROOT}b${ROOT}c"), "a/datab/datac");
  EXPECT_EQ(sub("${MISSING:-/fallback}/x"), "/fallback/x");
  EXPECT_EQ(sub("${EMPTY:-d}"), "d");  // ':-' also replaces an empty value
  EXPECT_EQ(sub("[${EMPTY}]"), "[]");  // set but empty is not an error
  EXPECT_EQ(sub("${MISSING:-}"), "");  // empty default
  EXPECT_EQ(sub("${_X1}"), "x");
  EXPECT_EQ(sub("$${ROOT} costs $5"), "${ROOT} costs $5");
  EXPECT_EQ(sub("${ROOT:-a:-b}"), "/data");
  EXPECT_EQ(sub("${MISSING:-a:-b}"), "a:-b");
  EXPECT_EQ(sub("no references"), "no references");
}

TEST(JsonDocument, SubstitutionErrors) {
  EXPECT_EQ(subError("${MISSING}/x"),
            "/p: environment variable 'MISSING' is not set (in \"${MISSING}/x\"; write "
            "${MISSING:-default} to give a default)");
  EXPECT_EQ(subError("${ROOT"), "/p: unterminated '${' in \"${ROOT\" (write $${ for a literal ${)");
  EXPECT_EQ(subError("${1ROOT}"),
            "/p: invalid variable reference '${1ROOT}' (expected ${NAME} or ${NAME:-default}, "
            "NAME of letters, digits and '_')");
  EXPECT_EQ(subError("${}"),
            "/p: invalid variable reference '${}' (expected ${NAME} or ${NAME:-default}, NAME of "
            "letters, digits and '_')");
}

TEST(JsonDocument, SubstitutesEveryStringValueButNoKeys) {
  json doc = json::parse(R"({"${ROOT}": "${ROOT}", "list": ["${ROOT}", 3, {"k": "${_X1}"}]})");
  substituteVariables(doc, "", fakeEnv);
  EXPECT_EQ(doc["${ROOT}"], "/data");
  EXPECT_EQ(doc["list"][0], "/data");
  EXPECT_EQ(doc["list"][1], 3);
  EXPECT_EQ(doc["list"][2]["k"], "x");
  json bad = json::parse(R"({"list": [1, {"k": "${NOPE}"}]})");
  try {
    substituteVariables(bad, "", fakeEnv);
    FAIL() << "expected a ParamError";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.path(), "/list/1/k");
  }
}
