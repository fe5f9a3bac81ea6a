// superodom/json_params.hpp on its own: conversions, messages with JSON pointers, ranges,
// enums, fixed-size arrays, nesting, unknown keys with suggestions.
#include <superodom/json_params.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace jp = superodom::json_params;
using nlohmann::json;

namespace {

// what() of the ParamError `f` throws; fails the test if it does not throw one.
template <typename F>
std::string errorOf(F&& f) {
  try {
    f();
  } catch (const jp::ParamError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a ParamError";
  return "";
}

const json kDoc = json::parse(R"({
  "voxel_size": 0.5, "count": 7, "name": "lio", "flag": true, "text": "abc",
  "translation": [1, 2, 3], "short": [1, 2],
  "matrix": [[1, 0], [0, "x"]],
  "topics": {"/imu/data": "imu", "a~b": "x"},
  "mode": "realtim", "float_int": 10.0, "half": 10.5, "big": 1e12, "neg": -3,
  "nested": {"inner": {"depth": 2}},
  "list": [{"k": 1}, {"k": "two"}],
  "$schema": "x", "// note": "ignored"
})");

}  // namespace

TEST(JsonParams, ReadsTypedValuesAndDefaults) {
  jp::Reader r(kDoc, "/plugins/0/params");
  EXPECT_DOUBLE_EQ(r.get<double>("voxel_size", 0.2), 0.5);
  EXPECT_DOUBLE_EQ(r.get<double>("missing_value", 0.2), 0.2);
  EXPECT_EQ(r.require<int>("count"), 7);
  EXPECT_EQ(r.require<std::string>("name"), "lio");
  EXPECT_EQ(r.get("absent_string", "dflt"), "dflt");
  EXPECT_TRUE(r.require<bool>("flag"));
  EXPECT_EQ(r.get<int>("float_int", 0), 10);  // 10.0 is an integer value
  EXPECT_EQ(r.require<int64_t>("big"), 1000000000000LL);
  EXPECT_EQ(r.require<int>("neg"), -3);
  EXPECT_FALSE(r.optional<double>("nothing").has_value());
  EXPECT_EQ(*r.optional<std::string>("text"), "abc");
  const auto t = r.require<std::array<double, 3>>("translation");
  EXPECT_EQ(t[0], 1.0);
  EXPECT_EQ(t[2], 3.0);
  const auto topics = r.require<std::map<std::string, std::string>>("topics");
  EXPECT_EQ(topics.at("/imu/data"), "imu");
  EXPECT_EQ(r.require<std::vector<double>>("short").size(), 2u);
}

TEST(JsonParams, WrongTypeNamesPathAndValue) {
  jp::Reader r(kDoc, "/imu/noise");
  EXPECT_EQ(errorOf([&] { r.require<double>("text"); }),
            "/imu/noise/text: expected a number, got string \"abc\"");
  EXPECT_EQ(errorOf([&] { r.require<std::string>("count"); }),
            "/imu/noise/count: expected a string, got number 7");
  EXPECT_EQ(errorOf([&] { r.require<bool>("name"); }),
            "/imu/noise/name: expected a boolean, got string \"lio\"");
  EXPECT_EQ(errorOf([&] { r.require<int>("half"); }),
            "/imu/noise/half: expected an integer, got number 10.5");
  EXPECT_EQ(
      errorOf([&] { r.require<int>("big"); }),
      "/imu/noise/big: expected an integer in [-2147483648, 2147483647], got 1000000000000.0");
  EXPECT_EQ(errorOf([&] { r.require<unsigned>("neg"); }),
            "/imu/noise/neg: expected an integer in [0, 4294967295], got -3");
  EXPECT_EQ(errorOf([&] { r.require<double>("nested"); }),
            "/imu/noise/nested: expected a number, got object");
}

TEST(JsonParams, RequiredFieldMissing) {
  jp::Reader r(kDoc, "/plugins/1");
  EXPECT_EQ(errorOf([&] { r.require<std::string>("library"); }),
            "/plugins/1/library: required field is missing");
  EXPECT_EQ(errorOf([&] { r.requireObject("weighting"); }),
            "/plugins/1/weighting: required field is missing");
}

TEST(JsonParams, RangeChecks) {
  jp::Reader r(kDoc, "/p");
  EXPECT_DOUBLE_EQ(r.get<double>("voxel_size", 0.2, jp::Range{0, 100}), 0.5);
  EXPECT_EQ(errorOf([&] {
              r.get<double>("voxel_size", 0.2, jp::Range{1, 100});
            }),
            "/p/voxel_size: expected a value in [1, 100], got 0.5");
  EXPECT_EQ(errorOf([&] { r.get<int>("neg", 0, jp::Range::greaterThan(0)); }),
            "/p/neg: expected a value > 0, got -3");
  EXPECT_EQ(errorOf([&] { r.get<int>("count", 0, jp::Range::atMost(5)); }),
            "/p/count: expected a value <= 5, got 7");
  EXPECT_EQ(errorOf([&] {
              r.get<int>("count", 0, jp::Range{0, 7, false, true});
            }),
            "/p/count: expected a value in [0, 7), got 7");
  // Boundaries: closed ends include the value, open ends exclude it.
  EXPECT_EQ(r.get<int>("count", 0, jp::Range{7, 7}), 7);
  EXPECT_EQ(errorOf([&] {
              r.require<std::array<double, 3>>("translation", jp::Range{0, 2.5});
            }),
            "/p/translation/2: expected a value in [0, 2.5], got 3");
  // The default is the caller's, not the user's: it is not range-checked.
  EXPECT_DOUBLE_EQ(r.get<double>("absent", -1.0, jp::Range::atLeast(0)), -1.0);
}

TEST(JsonParams, EnumStrings) {
  jp::Reader r(kDoc, "/estimator");
  EXPECT_EQ(r.oneOf("absent_mode", {"replay", "realtime"}, "replay"), "replay");
  EXPECT_EQ(errorOf([&] {
              r.oneOf("mode", {"replay", "realtime"}, "replay");
            }),
            "/estimator/mode: expected one of 'replay', 'realtime', got string \"realtim\" "
            "(did you mean 'realtime'?)");
  EXPECT_EQ(errorOf([&] {
              r.oneOf("name", {"replay", "realtime"});
            }),
            "/estimator/name: expected one of 'replay', 'realtime', got string \"lio\"");
  EXPECT_EQ(errorOf([&] {
              r.oneOf("absent_mode2", {"a", "b"});
            }),
            "/estimator/absent_mode2: required field is missing (expected one of 'a', 'b')");
  EXPECT_EQ(errorOf([&] {
              r.oneOf("count", {"a", "b"});
            }),
            "/estimator/count: expected a string, got number 7");
}

TEST(JsonParams, FixedSizeArrays) {
  jp::Reader r(kDoc, "/sensors/lidar/T_B_S");
  EXPECT_EQ(errorOf([&] { r.require<std::array<double, 3>>("short"); }),
            "/sensors/lidar/T_B_S/short: expected an array of 3 numbers, got array of 2");
  EXPECT_EQ(errorOf([&] { r.require<std::array<double, 3>>("text"); }),
            "/sensors/lidar/T_B_S/text: expected an array of 3 numbers, got string \"abc\"");
  using M2 = std::array<std::array<double, 2>, 2>;
  EXPECT_EQ(errorOf([&] { r.require<M2>("matrix"); }),
            "/sensors/lidar/T_B_S/matrix/1/1: expected a number, got string \"x\"");
  using M3 = std::array<std::array<double, 3>, 3>;
  EXPECT_EQ(errorOf([&] { r.require<M3>("matrix"); }),
            "/sensors/lidar/T_B_S/matrix: expected an array of 3 arrays of 3 numbers, got array "
            "of 2");
  EXPECT_EQ(errorOf([&] { r.require<std::vector<std::string>>("translation"); }),
            "/sensors/lidar/T_B_S/translation/0: expected a string, got number 1");
}

TEST(JsonParams, JsonPointerEscapesKeys) {
  jp::Reader r(kDoc, "/source");
  EXPECT_EQ(errorOf([&] { r.require<std::map<std::string, int>>("topics"); }),
            "/source/topics/~1imu~1data: expected an integer, got string \"imu\"");
  EXPECT_EQ(r.pathOf("a~b/c"), "/source/a~0b~1c");
}

TEST(JsonParams, NestedReadersCarryTheirPath) {
  jp::Reader r(kDoc, "/plugins/0/params");
  jp::Reader nested = r.object("nested");
  EXPECT_EQ(nested.path(), "/plugins/0/params/nested");
  jp::Reader inner = nested.object("inner");
  EXPECT_EQ(errorOf([&] { inner.require<std::string>("depth"); }),
            "/plugins/0/params/nested/inner/depth: expected a string, got number 2");
  // An absent section reads as empty: every field takes its default.
  jp::Reader absent = r.object("weighting");
  EXPECT_EQ(absent.path(), "/plugins/0/params/weighting");
  EXPECT_DOUBLE_EQ(absent.get<double>("covariance_scale", 1.0), 1.0);
  absent.finish();
  EXPECT_EQ(errorOf([&] { r.object("text"); }),
            "/plugins/0/params/text: expected an object, got string \"abc\"");
  auto list = r.objects("list");
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].require<int>("k"), 1);
  EXPECT_EQ(errorOf([&] { list[1].require<int>("k"); }),
            "/plugins/0/params/list/1/k: expected an integer, got string \"two\"");
  EXPECT_EQ(errorOf([&] { r.objects("translation"); }),
            "/plugins/0/params/translation/0: expected an object, got number 1");
}

TEST(JsonParams, FinishReportsUnknownKeysWithSuggestion) {
  const json j = json::parse(R"({"voxel_size": 0.2, "max_range": 50, "voxl_size": 0.3})");
  jp::Reader r(j, "/plugins/0/params");
  r.get<double>("voxel_size", 0.1);
  r.get<double>("max_range", 100.0);
  r.get<int>("max_iterations", 5);  // asked for but absent: still a candidate
  EXPECT_EQ(errorOf([&] { r.finish(); }),
            "/plugins/0/params/voxl_size: unknown key (did you mean 'voxel_size'?)");

  const json k = json::parse(R"({"max_iteratons": 3})");
  jp::Reader r2(k, "/p");
  r2.get<double>("voxel_size", 0.1);
  r2.get<int>("max_iterations", 5);
  EXPECT_EQ(errorOf([&] { r2.finish(); }),
            "/p/max_iteratons: unknown key (did you mean 'max_iterations'?)");

  const json far = json::parse(R"({"zzz_completely_else": 1})");
  jp::Reader r3(far, "/p");
  r3.get<double>("voxel_size", 0.1);
  r3.get<int>("max_iterations", 5);
  EXPECT_EQ(errorOf([&] { r3.finish(); }),
            "/p/zzz_completely_else: unknown key (known keys: 'max_iterations', 'voxel_size')");

  jp::Reader r4(far, "/p");
  EXPECT_EQ(errorOf([&] { r4.finish(); }), "/p/zzz_completely_else: unknown key");
}

TEST(JsonParams, CommentKeysAreNeverUnknown) {
  const json j = json::parse(R"({"$schema": "s", "// why": "because", "//": 1, "a": 1})");
  jp::Reader r(j, "");
  EXPECT_EQ(r.require<int>("a"), 1);
  EXPECT_NO_THROW(r.finish());
  EXPECT_EQ(r.keys(), std::vector<std::string>{"a"});
}

TEST(JsonParams, KeysMarksNamesAsRead) {
  const json j = json::parse(R"({"lidar": {}, "cam0": {}})");
  jp::Reader r(j, "/sensors");
  EXPECT_EQ(r.keys(), (std::vector<std::string>{"cam0", "lidar"}));
  EXPECT_NO_THROW(r.finish());
}

TEST(JsonParams, NonFiniteNumbersAreRejected) {
  // Strict JSON text cannot hold NaN, but a document built in code can.
  json j;
  j["x"] = std::numeric_limits<double>::quiet_NaN();
  j["y"] = std::numeric_limits<double>::infinity();
  jp::Reader r(j, "/a");
  EXPECT_EQ(errorOf([&] { r.require<double>("x"); }), "/a/x: expected a finite number, got nan");
  EXPECT_EQ(errorOf([&] { r.require<double>("y"); }), "/a/y: expected a finite number, got inf");
}

TEST(JsonParams, RootMustBeAnObject) {
  const json arr = json::array({1, 2});
  EXPECT_EQ(errorOf([&] { jp::Reader r(arr, ""); }), "/: expected an object, got array of 2");
  const json s = "x";
  EXPECT_EQ(errorOf([&] { jp::Reader r(s, "params"); }),
            "params: expected an object, got string \"x\"");
}

TEST(JsonParams, ParseReportsLineAndColumn) {
  EXPECT_EQ(errorOf([] { jp::parse("{\n  \"a\": 1,\n}", "params"); }),
            "params: malformed JSON at line 3, column 1: syntax error while parsing object key - "
            "unexpected '}'; expected string literal");
  // The position is where the parser stopped: the last character of the offending token
  // ("tru}" here). Columns count characters, not bytes: the e-acute is one column.
  EXPECT_EQ(errorOf([] { jp::parse("{\"\xC3\xA9\": tru}", "p"); }),
            "p: malformed JSON at line 1, column 10: syntax error while parsing value - invalid "
            "literal; last read: '\"\xC3\xA9\": tru}'");
  EXPECT_EQ(jp::parse("{\"a\": [1, 2]}")["a"][1], 2);
}

TEST(JsonParams, ParamErrorParts) {
  const jp::ParamError e("/x/y", "problem here");
  EXPECT_EQ(e.path(), "/x/y");
  EXPECT_EQ(e.problem(), "problem here");
  EXPECT_STREQ(e.what(), "/x/y: problem here");
}

TEST(JsonParams, EditDistance) {
  using jp::detail::editDistance;
  EXPECT_EQ(editDistance("voxel_size", "voxel_size"), 0u);
  EXPECT_EQ(editDistance("voxl_size", "voxel_size"), 1u);   // deletion
  EXPECT_EQ(editDistance("voxle_size", "voxel_size"), 1u);  // transposition
  EXPECT_EQ(editDistance("Voxel_Size", "voxel_size"), 0u);  // case-insensitive
  EXPECT_EQ(editDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(editDistance("", "abc"), 3u);
  EXPECT_EQ(jp::detail::closest("gyro_noise_densty", {"acc_noise_density", "gyro_noise_density"}),
            "gyro_noise_density");
  EXPECT_EQ(jp::detail::closest("xyz", {"voxel_size"}), "");
  EXPECT_EQ(jp::detail::closest("rotation", {"translation", "rotation_xyzw"}), "rotation_xyzw");
  EXPECT_EQ(jp::detail::closest("rot", {"rotation_xyzw"}), "");  // too short to be a truncation
}
