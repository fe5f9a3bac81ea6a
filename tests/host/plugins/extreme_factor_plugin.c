/* Test-only plugin, plain C against the ABI header, that submits one zero-velocity factor every
 * 0.1 s of IMU time, each well-formed except for what params select:
 *   {"variance": v}   the diagonal of its 3x3 covariance [(m/s)^2] (default 1e-2): 1e-300 and
 *                     1e300 are finite and SPD yet absurd, and the host must refuse them;
 *   {"ahead_s": a}    t1 = the sample's time + a [s] (default 0): with a > 0 the factors of the
 *                     last a seconds end after the input, and must still be counted. */
#include <superodom/plugin_abi.h>

#include <stdlib.h>
#include <string.h>

typedef struct {
  const sod_host_api* host;
  double variance;
  sod_time_ns ahead_ns;
  sod_time_ns last;
} instance;

static double numberAfter(const char* params, const char* key, double fallback) {
  const char* at = params ? strstr(params, key) : NULL;
  if (!at) return fallback;
  at = strchr(at + strlen(key), ':');
  return at ? strtod(at + 1, NULL) : fallback;
}

static int32_t create(const sod_host_api* host, const char* params, void** out, char* err,
                      size_t err_cap) {
  instance* self = (instance*)calloc(1, sizeof(instance));
  (void)err;
  (void)err_cap;
  if (!self) return SOD_ERROR;
  self->host = host;
  self->variance = numberAfter(params, "\"variance\"", 1e-2);
  self->ahead_ns = (sod_time_ns)(numberAfter(params, "\"ahead_s\"", 0.0) * 1e9);
  *out = self;
  return SOD_OK;
}

static int32_t onMeasurement(void* p, const sod_measurement* m, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  const sod_imu_sample* s = (const sod_imu_sample*)m->payload;
  sod_factor f;
  int i;
  (void)err;
  (void)err_cap;
  if (m->kind != SOD_MEAS_IMU) return SOD_OK;
  if (self->last != 0 && s->t - self->last < 100000000) return SOD_OK;
  self->last = s->t;
  memset(&f, 0, sizeof(f));
  f.struct_size = sizeof(f);
  f.kind = SOD_FACTOR_BODY_VELOCITY;
  f.t1 = s->t + self->ahead_ns;
  f.rotation[3] = 1.0;
  for (i = 0; i < 3; ++i) f.covariance[i * 6 + i] = self->variance;
  self->host->submit_factor(self->host->ctx, &f);
  return SOD_OK;
}

static void destroy(void* p) { free(p); }

SOD_EXPORT const sod_plugin_descriptor* superodom_plugin_entry(void) {
  static const sod_plugin_descriptor d = {sizeof(sod_plugin_descriptor),
                                          SOD_ABI_VERSION_MAJOR,
                                          SOD_ABI_VERSION_MINOR,
                                          "extreme_factor",
                                          "0.0.1",
                                          "test: absurd covariances, factors after the input",
                                          SOD_MEAS_IMU,
                                          SOD_FACTOR_BODY_VELOCITY,
                                          &create,
                                          NULL,
                                          &onMeasurement,
                                          NULL,
                                          &destroy};
  return &d;
}
