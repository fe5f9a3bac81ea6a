// The plugin host: handshake, search path, error messages, factor validation, lifetime, and
// the conformance checker on good and bad plugins.
#include "core/host/plugin_check.h"
#include "core/host/plugin_host.h"
#include "core/io/measurement.h"

#include <gtest/gtest.h>
#include <superodom/plugin.hpp>

#include <cstdlib>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>

namespace superodom {
namespace {

const std::string kDir = SUPERODOM_TEST_PLUGIN_DIR;
std::string lib(const std::string& id) { return kDir + "/libsuperodom_" + id + ".so"; }

class RecordingHost : public HostServices {
 public:
  sod_status submitFactor(const std::string&, const sod_factor& f) override {
    std::lock_guard<std::mutex> lk(mu);
    accepted.push_back(f);
    return SOD_OK;
  }
  void factorRejected(const std::string& plugin, const sod_factor&,
                      const std::string& why) override {
    std::lock_guard<std::mutex> lk(mu);
    rejected.push_back(plugin + ": " + why);
  }
  std::mutex mu;
  std::vector<sod_factor> accepted;
  std::vector<std::string> rejected;
};

Measurement imuAt(sod_time_ns t) {
  Measurement m;
  m.kind = SOD_MEAS_IMU;
  m.sensor = "imu";
  m.t = t;
  m.imu.acc[2] = 9.81;
  return m;
}

TEST(PluginHost, RefusesWrongAbiMajorNamingBothVersions) {
  try {
    PluginLibrary::load(lib("wrong_abi"));
    FAIL() << "wrong ABI accepted";
  } catch (const PluginHostError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("ABI major mismatch"), std::string::npos) << msg;
    EXPECT_NE(msg.find(std::to_string(SOD_ABI_VERSION_MAJOR + 98) + ".7"), std::string::npos)
        << msg;
    EXPECT_NE(msg.find("host implements ABI " + std::to_string(SOD_ABI_VERSION_MAJOR) + "."),
              std::string::npos)
        << msg;
  }
}

TEST(PluginHost, RefusesLibraryWithoutEntrySymbol) {
  try {
    PluginLibrary::load(kDir + "/libsuperodom_not_a_plugin.so");
    FAIL();
  } catch (const PluginHostError& e) {
    EXPECT_NE(std::string(e.what()).find("is not a superodom plugin"), std::string::npos)
        << e.what();
  }
}

TEST(PluginHost, RefusesFileThatIsNotALibrary) {
  const std::string path = ::testing::TempDir() + "/libsuperodom_garbage.so";
  FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_TRUE(f);
  std::fputs("this is not an ELF file", f);
  std::fclose(f);
  try {
    PluginLibrary::load(path);
    FAIL();
  } catch (const PluginHostError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot be loaded"), std::string::npos) << e.what();
  }
}

TEST(PluginHost, MissingPluginListsEverySearchedPath) {
  try {
    resolvePlugin("no_such_plugin", {"/tmp/superodom_extra_dir"});
    FAIL();
  } catch (const PluginHostError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("plugin 'no_such_plugin' not found; searched:"), std::string::npos) << msg;
    EXPECT_NE(msg.find("/tmp/superodom_extra_dir/libsuperodom_no_such_plugin.so"),
              std::string::npos)
        << msg;
    EXPECT_NE(msg.find("lib/superodom/plugins/libsuperodom_no_such_plugin.so"), std::string::npos)
        << msg;
  }
}

TEST(PluginHost, FindsPluginsThroughEnvironmentPath) {
  ::setenv("SUPERODOM_PLUGIN_PATH", ("/nonexistent:" + kDir).c_str(), 1);
  EXPECT_EQ(resolvePlugin("zupt").string(), lib("zupt"));
  bool listed = false;
  for (const auto& p : discoverPlugins({}))
    if (p.filename() == "libsuperodom_zupt.so") listed = true;
  EXPECT_TRUE(listed);
  ::unsetenv("SUPERODOM_PLUGIN_PATH");
}

TEST(PluginHost, CreateFailureCarriesThePluginsMessage) {
  auto library = PluginLibrary::load(lib("throwing_create"));
  RecordingHost host;
  try {
    PluginInstance inst(library, "thrower", "{\"x\": 1}", &host);
    FAIL();
  } catch (const PluginHostError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("create failed: refusing to start: params were {\"x\": 1}"),
              std::string::npos)
        << msg;
  }
}

TEST(PluginHost, InvalidFactorsAreRejectedWithReasonAndTheRunGoesOn) {
  auto library = PluginLibrary::load(lib("bad_factor"));
  RecordingHost host;
  PluginInstance inst(library, "bad", "{}", &host);
  inst.start();
  for (int i = 0; i < 10; ++i) {
    Measurement m = imuAt(1'000'000'000 + i * 100'000'000LL);
    MeasurementView v(m);
    std::string err;
    EXPECT_EQ(inst.process(*v.get(), &err), SOD_OK) << err;
  }
  inst.stop();
  EXPECT_EQ(host.accepted.size(), 10u);
  ASSERT_EQ(host.rejected.size(), 20u);
  EXPECT_NE(host.rejected[0].find("non-finite"), std::string::npos) << host.rejected[0];
  EXPECT_NE(host.rejected[1].find("not positive-definite"), std::string::npos) << host.rejected[1];
}

TEST(PluginHost, ExceptionInMeasurementHandlerBecomesAnErrorStatus) {
  auto library = PluginLibrary::load(lib("bad_factor"));
  RecordingHost host;
  PluginInstance inst(library, "bad", "{\"throw\": true}", &host);
  inst.start();
  Measurement m = imuAt(1'000'000'000);
  MeasurementView v(m);
  std::string err;
  EXPECT_EQ(inst.process(*v.get(), &err), SOD_ERROR);
  EXPECT_EQ(err, "measurement handler failed on purpose");
}

TEST(PluginHost, LibraryStaysLoadedWhileAnInstanceLives) {
  RecordingHost host;
  std::unique_ptr<PluginInstance> inst;
  {
    auto library = PluginLibrary::load(lib("zupt"));
    inst = std::make_unique<PluginInstance>(library, "zupt", "{}", &host);
  }  // our reference is gone; the instance keeps the library mapped
  inst->start();
  for (int i = 0; i < 200; ++i) {
    Measurement m = imuAt(1'000'000'000 + i * 5'000'000LL);
    MeasurementView v(m);
    ASSERT_EQ(inst->process(*v.get(), nullptr), SOD_OK);
  }
  inst->stop();
  EXPECT_FALSE(host.accepted.empty()) << "a static IMU must give zero-velocity factors";
  inst.reset();
}

TEST(FactorValidation, ChecksEveryContractRule) {
  std::string why;
  sod_factor f = makeFactor(SOD_FACTOR_RELATIVE_POSE);
  f.t0 = 1;
  f.t1 = 2;
  for (int i = 0; i < 6; ++i) f.covariance[i * 6 + i] = 0.01;
  EXPECT_TRUE(validateFactor(f, &why)) << why;

  sod_factor g = f;
  g.t1 = 1;
  EXPECT_FALSE(validateFactor(g, &why));
  EXPECT_NE(why.find("t0 < t1"), std::string::npos);

  g = f;
  g.rotation[3] = 0.9;
  EXPECT_FALSE(validateFactor(g, &why));
  EXPECT_NE(why.find("not unit"), std::string::npos);

  g = f;
  g.covariance[1] = 0.001;  // asymmetric
  EXPECT_FALSE(validateFactor(g, &why));
  EXPECT_NE(why.find("not symmetric"), std::string::npos);

  g = f;
  g.covariance[35] = 0.0;  // singular
  EXPECT_FALSE(validateFactor(g, &why));

  g = f;
  g.kind = 64;
  EXPECT_FALSE(validateFactor(g, &why));
  EXPECT_NE(why.find("unknown factor kind"), std::string::npos);

  // 3-dof kinds only look at the top-left 3x3 block.
  sod_factor p = makeFactor(SOD_FACTOR_ABSOLUTE_POSITION);
  for (int i = 0; i < 3; ++i) p.covariance[i * 6 + i] = 1.0;
  p.frame = SOD_FRAME_ENU;
  EXPECT_TRUE(validateFactor(p, &why)) << why;
  p.point_B[1] = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(validateFactor(p, &why));
}

TEST(FactorValidation, RefusesCovariancesOutsideThePhysicalRange) {
  std::string why;
  sod_factor v = makeFactor(SOD_FACTOR_BODY_VELOCITY);
  for (double var : {kMinFactorVariance, 1e-2, kMaxFactorVariance}) {
    for (int i = 0; i < 3; ++i) v.covariance[i * 6 + i] = var;
    EXPECT_TRUE(validateFactor(v, &why)) << var << ": " << why;
  }
  for (double var : {1e-300, 1e-13, 1e9, 1e300}) {
    for (int i = 0; i < 3; ++i) v.covariance[i * 6 + i] = var;
    EXPECT_FALSE(validateFactor(v, &why)) << var;
    EXPECT_NE(why.find("outside the physical range"), std::string::npos) << why;
  }
  // The eigenvalues count, not the diagonal: unit variances correlated to 1 - 1e-14 leave one
  // direction with variance 1e-14.
  sod_factor r = makeFactor(SOD_FACTOR_RELATIVE_POSE);
  r.t0 = 1;
  r.t1 = 2;
  for (int i = 0; i < 6; ++i) r.covariance[i * 6 + i] = 1.0;
  EXPECT_TRUE(validateFactor(r, &why)) << why;
  r.covariance[1] = r.covariance[6] = 1.0 - 1e-14;
  EXPECT_FALSE(validateFactor(r, &why));
}

TEST(PluginCheck, FailsOnAbsurdButFiniteCovariances) {
  PluginCheckOptions opt;
  opt.library = lib("extreme_factor");
  for (const char* params : {"{\"variance\": 1e-300}", "{\"variance\": 1e300}"}) {
    opt.params = params;
    const PluginCheckResult r = runPluginCheck(opt);
    std::ostringstream os;
    printPluginCheck(r, os);
    EXPECT_FALSE(r.passed()) << params << "\n" << os.str();
    EXPECT_NE(os.str().find("FAIL  factors valid"), std::string::npos) << os.str();
    EXPECT_NE(os.str().find("outside the physical range"), std::string::npos) << os.str();
  }
  // The same plugin with a sensible variance passes: the covariance was the only fault.
  opt.params = "{\"variance\": 1e-2}";
  const PluginCheckResult ok = runPluginCheck(opt);
  std::ostringstream os;
  printPluginCheck(ok, os);
  EXPECT_TRUE(ok.passed()) << os.str();
}

TEST(SdkHelper, ReadsOlderSmallerStructsZeroFilled) {
  // A peer compiled against an older minor version sends a shorter struct.
  sod_imu_sample s{};
  s.struct_size = offsetof(sod_imu_sample, acc);  // "older": no acc field
  s.t = 5;
  s.gyro[0] = 1.0;
  s.acc[2] = 123.0;  // beyond struct_size: must not be read
  const auto read = detail::readVersioned<sod_imu_sample>(&s);
  EXPECT_EQ(read.t, 5);
  EXPECT_EQ(read.gyro[0], 1.0);
  EXPECT_EQ(read.acc[2], 0.0);
}

TEST(PluginCheck, PassesOnTheExamplePlugin) {
  PluginCheckOptions opt;
  opt.library = lib("zupt");
  // The synthetic motion never stops, so let the detector fire on it (loose threshold).
  opt.params = "{\"threshold\": 1e9}";
  const PluginCheckResult r = runPluginCheck(opt);
  std::ostringstream os;
  printPluginCheck(r, os);
  EXPECT_TRUE(r.passed()) << os.str();
  EXPECT_GT(r.factors, 10u) << os.str();
}

TEST(PluginCheck, FailsOnInvalidFactorsAndWrongAbi) {
  PluginCheckOptions opt;
  opt.library = lib("bad_factor");
  PluginCheckResult r = runPluginCheck(opt);
  std::ostringstream os;
  printPluginCheck(r, os);
  EXPECT_FALSE(r.passed());
  EXPECT_NE(os.str().find("FAIL  factors valid"), std::string::npos) << os.str();

  opt.library = lib("wrong_abi");
  r = runPluginCheck(opt);
  EXPECT_FALSE(r.passed());
  ASSERT_FALSE(r.lines.empty());
  EXPECT_NE(r.lines[0].detail.find("ABI major mismatch"), std::string::npos);

  opt.library = lib("throwing_create");
  r = runPluginCheck(opt);
  EXPECT_FALSE(r.passed());
}

// --- text a plugin hands the host (issue: err buffers without NUL, invalid UTF-8) -------------

// True when `s` is valid UTF-8, judged by the JSON writer the reports use (it throws on bad
// UTF-8), independently of the host's own sanitiser.
bool jsonAcceptsUtf8(const std::string& s) {
  try {
    (void)nlohmann::json(s).dump();
    return true;
  } catch (const nlohmann::json::exception&) {
    return false;
  }
}

class TextRecordingHost : public RecordingHost {
 public:
  void log(const std::string&, sod_log_level, const std::string& message) override {
    std::lock_guard<std::mutex> lk(mu);
    logs.push_back(message);
  }
  void reportHealth(const std::string&, sod_health_state, sod_time_ns,
                    const std::string& reason) override {
    std::lock_guard<std::mutex> lk(mu);
    reasons.push_back(reason);
  }
  std::vector<std::string> logs, reasons;
};

// The message of a filled, unterminated 2048-byte err buffer: at most the buffer's bytes (each
// invalid byte becoming the 3-byte U+FFFD) plus the host's note, and valid UTF-8.
void expectBoundedValidMessage(const std::string& msg) {
  EXPECT_NE(msg.find("not NUL-terminated within 2048 bytes"), std::string::npos)
      << msg.substr(0, 200);
  EXPECT_LT(msg.size(), 3u * 2048u + 300u);
  EXPECT_TRUE(jsonAcceptsUtf8(msg)) << msg.substr(0, 200);
  EXPECT_NE(msg.find("bad"), std::string::npos);
}

TEST(PluginText, CreateErrorWithoutNulIsReadWithinTheBuffer) {
  auto library = PluginLibrary::load(lib("unterminated_text"));
  TextRecordingHost host;
  try {
    PluginInstance inst(library, "text", "{\"fail\": \"create\"}", &host);
    FAIL() << "create failure not reported";
  } catch (const PluginHostError& e) {
    expectBoundedValidMessage(e.what());
  }
}

TEST(PluginText, StartMeasurementAndStopErrorsWithoutNulAreBoundedAndValidUtf8) {
  auto library = PluginLibrary::load(lib("unterminated_text"));
  TextRecordingHost host;
  {
    PluginInstance inst(library, "text", "{\"fail\": \"start\"}", &host);
    try {
      inst.start();
      FAIL() << "start failure not reported";
    } catch (const PluginHostError& e) {
      expectBoundedValidMessage(e.what());
    }
  }
  PluginInstance inst(library, "text", "{\"fail\": \"stop\"}", &host);
  inst.start();
  Measurement m = imuAt(1'000'000'000);
  MeasurementView v(m);
  std::string err;
  EXPECT_EQ(inst.process(*v.get(), &err), SOD_ERROR);
  expectBoundedValidMessage(err);
  try {
    inst.stop();
    FAIL() << "stop failure not reported";
  } catch (const PluginHostError& e) {
    expectBoundedValidMessage(e.what());
  }
}

TEST(PluginText, LogMessagesHealthReasonsAndDescriptorBecomeValidUtf8) {
  auto library = PluginLibrary::load(lib("unterminated_text"));
  EXPECT_TRUE(jsonAcceptsUtf8(library->descriptor().description));
  EXPECT_EQ(std::string(library->descriptor().id), "unterminated_text");
  TextRecordingHost host;
  PluginInstance inst(library, "text", "{}", &host);
  inst.start();
  Measurement m = imuAt(1'000'000'000);
  MeasurementView v(m);
  std::string err;
  inst.process(*v.get(), &err);
  ASSERT_EQ(host.logs.size(), 1u);
  ASSERT_EQ(host.reasons.size(), 1u);
  EXPECT_TRUE(jsonAcceptsUtf8(host.logs[0]));
  EXPECT_TRUE(jsonAcceptsUtf8(host.reasons[0]));
  // The valid parts survive; each invalid byte becomes U+FFFD.
  EXPECT_EQ(host.logs[0].rfind("log ", 0), 0u) << host.logs[0];
  EXPECT_NE(host.logs[0].find(" end"), std::string::npos) << host.logs[0];
  EXPECT_NE(host.reasons[0].find("surrogate"), std::string::npos) << host.reasons[0];
}

TEST(PluginText, SanitizeUtf8KeepsValidTextAndReplacesEveryBadByte) {
  const std::string valid = "a \xC3\xA9 \xE2\x82\xAC \xF0\x9D\x84\x9E z";  // e-acute, euro, G clef
  EXPECT_EQ(sanitizeUtf8(valid), valid);
  const std::string fffd = "\xEF\xBF\xBD";
  EXPECT_EQ(sanitizeUtf8("\xC0\xAF"), fffd + fffd);                        // overlong '/'
  EXPECT_EQ(sanitizeUtf8("\xED\xA0\x80"), fffd + fffd + fffd);             // UTF-16 surrogate
  EXPECT_EQ(sanitizeUtf8("x\xE2\x82"), "x" + fffd + fffd);                 // truncated at the end
  EXPECT_EQ(sanitizeUtf8("\xF4\x90\x80\x80"), fffd + fffd + fffd + fffd);  // > U+10FFFF
  EXPECT_EQ(sanitizeUtf8(std::string("a\0b", 3)), std::string("a\0b", 3));
}

}  // namespace
}  // namespace superodom
