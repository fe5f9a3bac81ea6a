/* Test-only plugin, plain C against the ABI header, that misbehaves the way a broken third-party
 * plugin does. While it behaves it submits one zero-velocity factor every 0.1 s of IMU time
 * (variance {"variance": v}, default 1e-2 (m/s)^2). Params select the fault:
 *   {"action": a}  "segv" (writes through a NULL pointer), "abort", "exit" (exit(0)),
 *                  "fpe" (raises SIGFPE), "hang" (never returns), "sleep" (sleeps sleep_ms per
 *                  call), "flood" (logs `lines` warnings per call), "none" (default);
 *   {"in": w}      where: "create", "start", "measurement" (default), "stop", or "thread" (a
 *                  thread of the plugin's own, started by start(), after 100 ms);
 *   {"after": n}   for "measurement": misbehave from the n-th measurement on (default 10);
 *   {"sleep_ms": s} (default 200), {"lines": l} (default 400), {"distinct": 1} makes the
 *                  flooded lines differ in their words (36 kinds), not only in their numbers,
 *                  {"distinct": 2} makes every line's text its own. */
#include <superodom/plugin_abi.h>

#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
  const sod_host_api* host;
  char action[16];
  char where[16];
  long after;
  long sleep_ms;
  long lines;
  int distinct;
  double variance;
  long count;
  sod_time_ns last;
} instance;

static double numberAfter(const char* params, const char* key, double fallback) {
  const char* at = params ? strstr(params, key) : NULL;
  if (!at) return fallback;
  at = strchr(at + strlen(key), ':');
  return at ? strtod(at + 1, NULL) : fallback;
}

static void stringAfter(const char* params, const char* key, char* out, size_t cap,
                        const char* fallback) {
  const char* at = params ? strstr(params, key) : NULL;
  size_t n = 0;
  snprintf(out, cap, "%s", fallback);
  if (!at) return;
  at = strchr(at + strlen(key), ':');
  if (!at) return;
  at = strchr(at, '"');
  if (!at) return;
  ++at;
  while (at[n] && at[n] != '"' && n + 1 < cap) ++n;
  memcpy(out, at, n);
  out[n] = '\0';
}

static void sleepMs(long ms) {
  struct timespec ts;
  ts.tv_sec = ms / 1000;
  ts.tv_nsec = (ms % 1000) * 1000000L;
  while (nanosleep(&ts, &ts) != 0) {
  }
}

/* The fault itself. Returns only for the non-fatal actions. */
static void misbehave(instance* self) {
  const char* a = self->action;
  if (strcmp(a, "segv") == 0) {
    volatile int* volatile p = NULL;
    *p = 42;
  } else if (strcmp(a, "abort") == 0) {
    abort();
  } else if (strcmp(a, "exit") == 0) {
    exit(0);
  } else if (strcmp(a, "fpe") == 0) {
    raise(SIGFPE);
  } else if (strcmp(a, "hang") == 0) {
    for (;;) sleepMs(1000);
  } else if (strcmp(a, "sleep") == 0) {
    sleepMs(self->sleep_ms);
  } else if (strcmp(a, "flood") == 0) {
    static const char* words[] = {"alpha", "bravo", "charlie", "delta", "echo", "foxtrot"};
    char line[160];
    long i;
    for (i = 0; i < self->lines; ++i) {
      if (self->distinct == 2) {
        /* Every line its own text, even with the digits folded: the count spelt in letters. */
        char spelt[16];
        unsigned long v = (unsigned long)(self->count * self->lines + i);
        int k = 0;
        do {
          spelt[k++] = (char)('a' + v % 26);
          v /= 26;
        } while (v && k < 15);
        spelt[k] = '\0';
        snprintf(line, sizeof(line), "flood %s", spelt);
      } else if (self->distinct)
        snprintf(line, sizeof(line), "flood %s %s line %ld", words[i % 6], words[(i / 6) % 6],
                 i);
      else
        snprintf(line, sizeof(line), "flood line %ld of call %ld", i, self->count);
      self->host->log(self->host->ctx, SOD_LOG_WARN, line);
    }
  }
}

static int32_t create(const sod_host_api* host, const char* params, void** out, char* err,
                      size_t err_cap) {
  instance* self = (instance*)calloc(1, sizeof(instance));
  (void)err;
  (void)err_cap;
  if (!self) return SOD_ERROR;
  self->host = host;
  stringAfter(params, "\"action\"", self->action, sizeof(self->action), "none");
  stringAfter(params, "\"in\"", self->where, sizeof(self->where), "measurement");
  self->after = (long)numberAfter(params, "\"after\"", 10);
  self->sleep_ms = (long)numberAfter(params, "\"sleep_ms\"", 200);
  self->lines = (long)numberAfter(params, "\"lines\"", 400);
  self->distinct = (int)numberAfter(params, "\"distinct\"", 0);
  self->variance = numberAfter(params, "\"variance\"", 1e-2);
  *out = self;
  if (strcmp(self->where, "create") == 0) misbehave(self);
  return SOD_OK;
}

static void* ownThread(void* p) {
  sleepMs(100);
  misbehave((instance*)p);
  return NULL;
}

static int32_t start(void* p, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  (void)err;
  (void)err_cap;
  if (strcmp(self->where, "start") == 0) misbehave(self);
  if (strcmp(self->where, "thread") == 0) {
    pthread_t thread;
    if (pthread_create(&thread, NULL, &ownThread, self) != 0) return SOD_ERROR;
    pthread_detach(thread);
  }
  return SOD_OK;
}

static int32_t onMeasurement(void* p, const sod_measurement* m, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  const sod_imu_sample* s = (const sod_imu_sample*)m->payload;
  sod_factor f;
  int i;
  (void)err;
  (void)err_cap;
  ++self->count;
  if (strcmp(self->where, "measurement") == 0 && self->count >= self->after) misbehave(self);
  if (m->kind != SOD_MEAS_IMU) return SOD_OK;
  if (self->last != 0 && s->t - self->last < 100000000) return SOD_OK;
  self->last = s->t;
  memset(&f, 0, sizeof(f));
  f.struct_size = sizeof(f);
  f.kind = SOD_FACTOR_BODY_VELOCITY;
  f.t1 = s->t;
  f.rotation[3] = 1.0;
  for (i = 0; i < 3; ++i) f.covariance[i * 6 + i] = self->variance;
  self->host->submit_factor(self->host->ctx, &f);
  return SOD_OK;
}

static int32_t stop(void* p, char* err, size_t err_cap) {
  instance* self = (instance*)p;
  (void)err;
  (void)err_cap;
  if (strcmp(self->where, "stop") == 0) misbehave(self);
  return SOD_OK;
}

static void destroy(void* p) { free(p); }

SOD_EXPORT const sod_plugin_descriptor* superodom_plugin_entry(void) {
  static const sod_plugin_descriptor d = {sizeof(sod_plugin_descriptor),
                                          SOD_ABI_VERSION_MAJOR,
                                          SOD_ABI_VERSION_MINOR,
                                          "misbehaving",
                                          "0.0.1",
                                          "test: crashes, hangs, sleeps or floods on request",
                                          SOD_MEAS_IMU,
                                          SOD_FACTOR_BODY_VELOCITY,
                                          &create,
                                          &start,
                                          &onMeasurement,
                                          &stop,
                                          &destroy};
  return &d;
}
