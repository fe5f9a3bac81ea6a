// Test-only plugin: declares an ABI major the host does not implement. The host must refuse it
// during the handshake, naming both versions, without calling create.
#include <superodom/plugin_abi.h>

#include <cstdlib>

namespace {
int32_t neverCreate(const sod_host_api*, const char*, void**, char*, size_t) {
  std::abort();  // the handshake must stop the host before this
}
int32_t neverMeasure(void*, const sod_measurement*, char*, size_t) { std::abort(); }
void neverDestroy(void*) { std::abort(); }
}  // namespace

extern "C" SOD_EXPORT const sod_plugin_descriptor* superodom_plugin_entry(void) {
  static const sod_plugin_descriptor d = {sizeof(sod_plugin_descriptor),
                                          SOD_ABI_VERSION_MAJOR + 98,
                                          7,
                                          "wrong_abi",
                                          "0.0.1",
                                          "test: wrong ABI major",
                                          SOD_MEAS_IMU,
                                          SOD_FACTOR_RELATIVE_POSE,
                                          &neverCreate,
                                          nullptr,
                                          &neverMeasure,
                                          nullptr,
                                          &neverDestroy};
  return &d;
}
