// Test helper: the bookkeeping identities every report.json must satisfy.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

namespace superodom::test {

// Per plugin: submitted = accepted + rejected, and rejected = sum of rejected_by_reason.
// Returns the number of plugins checked.
inline int expectFactorCountsAddUp(const nlohmann::json& report) {
  int checked = 0;
  for (const auto& [plugin, c] : report.at("factors").items()) {
    uint64_t by_reason = 0;
    for (const auto& [reason, n] : c.at("rejected_by_reason").items())
      by_reason += n.get<uint64_t>();
    EXPECT_EQ(c.at("rejected").get<uint64_t>(), by_reason) << plugin << ": " << c.dump();
    EXPECT_EQ(c.at("submitted").get<uint64_t>(), c.at("accepted").get<uint64_t>() + by_reason)
        << plugin << ": " << c.dump();
    ++checked;
  }
  return checked;
}

// Per stream of the source: read = delivered + dropped, and dropped = sum of dropped_by_reason.
// Returns the number of streams checked.
inline int expectStreamCountsAddUp(const nlohmann::json& report) {
  int checked = 0;
  for (const auto& [stream, c] : report.at("source").at("streams").items()) {
    uint64_t by_reason = 0;
    for (const auto& [reason, n] : c.at("dropped_by_reason").items())
      by_reason += n.get<uint64_t>();
    EXPECT_EQ(c.at("dropped").get<uint64_t>(), by_reason) << stream << ": " << c.dump();
    EXPECT_EQ(c.at("read").get<uint64_t>(), c.at("delivered").get<uint64_t>() + by_reason)
        << stream << ": " << c.dump();
    ++checked;
  }
  return checked;
}

inline nlohmann::json readReport(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);  // throws (failing the test) on invalid JSON or UTF-8
}

}  // namespace superodom::test
