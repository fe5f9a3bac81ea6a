/* Test-only plugin, plain C against the ABI header, that breaks the text rules of the ABI:
 * every err buffer it fills is filled to err_cap bytes with invalid UTF-8 and no NUL, its log
 * messages and health reasons are invalid UTF-8, and its description is too. The host must read
 * no byte past err_cap and hand on only valid UTF-8.
 * params: {"fail": "create"} fails create, {"fail": "start"} fails start; otherwise the first
 * IMU measurement and every 100th after it fail; {"fail": "stop"} also fails stop. */
#include <superodom/plugin_abi.h>

#include <stdlib.h>
#include <string.h>

typedef struct {
  const sod_host_api* host;
  int fail_start, fail_stop;
  unsigned long count;
} instance;

/* err_cap bytes: a lone continuation byte, a truncated 3-byte sequence, 0xFF, ASCII; no NUL. */
static void fillUnterminated(char* err, size_t err_cap) {
  static const char pattern[] = {'\x80', 'b', 'a', 'd', '\xE2', '\x82', ' ', '\xFF', 'x'};
  size_t i;
  for (i = 0; i < err_cap; ++i) err[i] = pattern[i % sizeof(pattern)];
}

static int32_t create(const sod_host_api* host, const char* params, void** out, char* err,
                      size_t err_cap) {
  instance* self;
  if (params && strstr(params, "\"create\"")) {
    fillUnterminated(err, err_cap);
    return SOD_INVALID_ARGUMENT;
  }
  self = (instance*)calloc(1, sizeof(instance));
  if (!self) return SOD_ERROR;
  self->host = host;
  self->fail_start = params && strstr(params, "\"start\"") != NULL;
  self->fail_stop = params && strstr(params, "\"stop\"") != NULL;
  *out = self;
  return SOD_OK;
}

static int32_t start(void* p, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  if (!self->fail_start) return SOD_OK;
  fillUnterminated(err, err_cap);
  return SOD_ERROR;
}

static int32_t onMeasurement(void* p, const sod_measurement* m, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  (void)m;
  if (self->count++ % 100 != 0) return SOD_OK;
  self->host->log(self->host->ctx, SOD_LOG_WARN, "log \xC3\x28 \xF0\x28\x8C\xBC \xFF end");
  self->host->report_health(self->host->ctx, SOD_HEALTH_DEGRADED, 0,
                            self->count == 1 ? "reason \xED\xA0\x80 surrogate" : "again \xC0\xAF");
  fillUnterminated(err, err_cap);
  return SOD_ERROR;
}

static int32_t stop(void* p, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  if (!self->fail_stop) return SOD_OK;
  fillUnterminated(err, err_cap);
  return SOD_ERROR;
}

static void destroy(void* p) { free(p); }

SOD_EXPORT const sod_plugin_descriptor* superodom_plugin_entry(void) {
  static const sod_plugin_descriptor d = {sizeof(sod_plugin_descriptor),
                                          SOD_ABI_VERSION_MAJOR,
                                          SOD_ABI_VERSION_MINOR,
                                          "unterminated_text",
                                          "0.0.1",
                                          "test: err without NUL \xFF\xFE",
                                          SOD_MEAS_IMU,
                                          SOD_FACTOR_BODY_VELOCITY,
                                          &create,
                                          &start,
                                          &onMeasurement,
                                          &stop,
                                          &destroy};
  return &d;
}
