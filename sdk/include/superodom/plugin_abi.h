/*
 * superodom plugin ABI — the only contract between the superodom host and an odometry plugin.
 *
 * This header is plain C (C99, also valid C++) and depends on nothing but <stdint.h> and
 * <stddef.h>. Only C types cross the boundary: no std::string, no Eigen, no exceptions, no RTTI.
 * Whoever allocates frees. Errors are status codes plus a message copied into a buffer the
 * caller owns.
 *
 * CONVENTIONS (binding for host and plugins)
 *  - Time: every timestamp is int64 nanoseconds (sod_time_ns) on the host's clock (the input's
 *    clock, after the deployment's per-sensor time offset has been applied). Durations derived
 *    from two timestamps; never from a nominal rate.
 *  - Units: SI. metres, seconds, radians, m/s, m/s^2, rad/s.
 *  - Frames: W world (gravity-aligned, z up, gravity = (0,0,-g)); B body = IMU frame;
 *    S a sensor's own frame (L LiDAR, C camera, ...); E local East-North-Up frame of the GNSS
 *    origin. T_A_B maps coordinates in B to coordinates in A: p_A = R_A_B * p_B + t_A_B.
 *    Extrinsics are T_B_S (sensor to body), given in the deployment file.
 *  - Quaternions: component order (x, y, z, w), Hamilton convention, unit norm — the order of
 *    ROS geometry_msgs and of Eigen's Quaterniond::coeffs().
 *  - Rotation perturbations are on the right, in the body/local frame: R = R_hat * Exp(dtheta).
 *  - Covariances are row-major. Tangent order is translation first, then rotation (the layout of
 *    ROS PoseWithCovariance), i.e. [dp(3), dtheta(3)]. For 3-dimensional quantities the top-left
 *    3x3 block of the 6x6 array is used and the rest is ignored.
 *
 * VERSIONING
 *  - SOD_ABI_VERSION_MAJOR must match exactly between host and plugin; the host refuses a
 *    plugin whose major differs before calling anything but the entry symbol.
 *  - A minor bump only appends: new fields at the end of structs, new function pointers at the
 *    end of tables, new enum values. Nothing is removed or reordered within a major.
 *  - Every struct that crosses the boundary starts with `uint32_t struct_size` (sizeof as the
 *    writer compiled it). A reader uses min(struct_size, sizeof as it knows it) bytes and treats
 *    the rest as zero. Function-pointer tables follow the same rule; a NULL pointer means "not
 *    provided".
 *
 * THREADING
 *  - create, start, stop and destroy are called from one host thread, in that order
 *    (create -> start -> [measurements] -> stop -> destroy); destroy may follow create directly.
 *  - on_measurement is never called concurrently for the same instance. In deterministic replay
 *    every call comes from the host's single thread; in real-time mode each instance has its own
 *    worker thread.
 *  - Every host service (sod_host_api functions) may be called from any thread, at any time
 *    between the return of create and the return of stop. submit_factor and report_health are
 *    thread-safe and non-blocking (they copy the data and queue it).
 *  - Pointers inside a measurement are valid only for the duration of the on_measurement call;
 *    copy what you keep.
 */
#ifndef SUPERODOM_PLUGIN_ABI_H
#define SUPERODOM_PLUGIN_ABI_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SOD_ABI_VERSION_MAJOR 1u
#define SOD_ABI_VERSION_MINOR 2u

/* The one symbol a plugin library exports (C linkage, default visibility). */
#define SOD_PLUGIN_ENTRY_SYMBOL "superodom_plugin_entry"

#if defined(_WIN32)
#define SOD_EXPORT __declspec(dllexport)
#else
#define SOD_EXPORT __attribute__((visibility("default")))
#endif

typedef int64_t sod_time_ns;

typedef enum sod_status {
  SOD_OK = 0,
  SOD_ERROR = 1,            /* generic failure; the message says what */
  SOD_INVALID_ARGUMENT = 2, /* bad parameters or a malformed measurement */
  SOD_UNAVAILABLE = 3,      /* a host service cannot answer yet (e.g. no IMU data at t) */
  SOD_UNSUPPORTED = 4       /* a measurement kind or request the callee does not handle */
} sod_status;

/* Measurement kinds, usable as bits in sod_plugin_descriptor.consumes. */
typedef enum sod_measurement_kind {
  SOD_MEAS_IMU = 1u << 0,
  SOD_MEAS_POINT_CLOUD = 1u << 1,
  SOD_MEAS_IMAGE = 1u << 2,
  SOD_MEAS_WHEEL = 1u << 3,
  SOD_MEAS_GNSS = 1u << 4,
  SOD_MEAS_GENERIC = 1u << 5
} sod_measurement_kind;

/* Factor kinds, usable as bits in sod_plugin_descriptor.emits. */
typedef enum sod_factor_kind {
  SOD_FACTOR_RELATIVE_POSE = 1u << 0,
  SOD_FACTOR_ABSOLUTE_POSITION = 1u << 1,
  SOD_FACTOR_ABSOLUTE_POSE = 1u << 2,
  SOD_FACTOR_BODY_VELOCITY = 1u << 3
} sod_factor_kind;

typedef enum sod_log_level {
  SOD_LOG_DEBUG = 0,
  SOD_LOG_INFO = 1,
  SOD_LOG_WARN = 2,
  SOD_LOG_ERROR = 3
} sod_log_level;

typedef enum sod_health_state {
  SOD_HEALTH_OK = 0,
  SOD_HEALTH_DEGRADED = 1, /* still emitting, with inflated covariance */
  SOD_HEALTH_FAILED = 2    /* not emitting until it recovers */
} sod_health_state;

/* ---------------------------------------------------------------------------------------- */
/* Measurements (host -> plugin). All in the sensor's own frame S unless stated.            */
/* ---------------------------------------------------------------------------------------- */

/* IMU sample in B (the IMU defines the body frame). Specific force includes gravity. */
typedef struct sod_imu_sample {
  uint32_t struct_size;
  sod_time_ns t;
  double gyro[3]; /* angular rate omega_B [rad/s] */
  double acc[3];  /* specific force a_B [m/s^2] (reads about +9.81 up at rest) */
} sod_imu_sample;

/* A point cloud (one LiDAR sweep). Optional arrays are NULL when the sensor has none. */
typedef struct sod_point_cloud {
  uint32_t struct_size;
  sod_time_ns t; /* reference stamp of the sweep */
  uint32_t num_points;
  const float* xyz;           /* 3*num_points, point coordinates in S [m] */
  const int64_t* time_offset; /* num_points or NULL: point time = t + time_offset[i] [ns] */
  const uint16_t* ring;       /* num_points or NULL: laser/ring index */
  const float* intensity;     /* num_points or NULL */
} sod_point_cloud;

typedef enum sod_image_encoding {
  SOD_IMAGE_MONO8 = 0,
  SOD_IMAGE_BGR8 = 1,
  SOD_IMAGE_RGB8 = 2,
  SOD_IMAGE_MONO16 = 3
} sod_image_encoding;

typedef struct sod_image_view {
  uint32_t struct_size;
  uint32_t width, height; /* pixels */
  uint32_t stride;        /* bytes per row (>= width * bytes per pixel) */
  sod_image_encoding encoding;
  const uint8_t* data; /* height * stride bytes */
} sod_image_view;

/* A camera frame: mono (num_views = 1) or a synchronised stereo pair (num_views = 2, view 0 is
 * the left/reference camera). Per-view extrinsics are looked up with get_extrinsic using the
 * sensor name, suffixed "/1" for the second view. */
typedef struct sod_image_frame {
  uint32_t struct_size;
  sod_time_ns t;
  uint32_t num_views;
  sod_image_view views[2];
} sod_image_frame;

typedef enum sod_wheel_kind {
  SOD_WHEEL_BODY_TWIST = 0, /* linear/angular velocity of S expressed in S */
  SOD_WHEEL_ENCODERS = 1    /* left/right wheel angular speeds */
} sod_wheel_kind;

typedef struct sod_wheel_odometry {
  uint32_t struct_size;
  sod_time_ns t;
  sod_wheel_kind kind;
  double linear[3];        /* BODY_TWIST: v_S [m/s] */
  double angular[3];       /* BODY_TWIST: omega_S [rad/s] */
  double covariance[36];   /* BODY_TWIST: [v, omega] covariance, row-major; all zero = unknown */
  double wheel_speed_left; /* ENCODERS: [rad/s] */
  double wheel_speed_right;
} sod_wheel_odometry;

typedef enum sod_gnss_status {
  SOD_GNSS_NO_FIX = -1,
  SOD_GNSS_FIX = 0,
  SOD_GNSS_SBAS_FIX = 1,
  SOD_GNSS_GBAS_FIX = 2 /* RTK and similar */
} sod_gnss_status;

typedef enum sod_gnss_covariance_type {
  SOD_GNSS_COV_UNKNOWN = 0,
  SOD_GNSS_COV_APPROXIMATED = 1,
  SOD_GNSS_COV_DIAGONAL_KNOWN = 2,
  SOD_GNSS_COV_KNOWN = 3
} sod_gnss_covariance_type;

/* A GNSS fix of the antenna (WGS-84), like sensor_msgs/NavSatFix. */
typedef struct sod_gnss_fix {
  uint32_t struct_size;
  sod_time_ns t;
  int32_t status; /* sod_gnss_status */
  double latitude_deg, longitude_deg, altitude_m;
  double position_covariance[9]; /* ENU [m^2], row-major */
  int32_t covariance_type;       /* sod_gnss_covariance_type */
} sod_gnss_fix;

/* A payload the host does not understand, passed through by type name. */
typedef struct sod_generic_payload {
  uint32_t struct_size;
  sod_time_ns t;
  const char* type_name; /* e.g. "sensor_msgs/Range" or a vendor name */
  const void* data;
  size_t size; /* bytes */
} sod_generic_payload;

/* The envelope handed to on_measurement. `payload` points to the struct named by `kind`. */
typedef struct sod_measurement {
  uint32_t struct_size;
  uint32_t kind;      /* one sod_measurement_kind */
  const char* sensor; /* the sensor's name in the deployment file */
  const void* payload;
} sod_measurement;

/* ---------------------------------------------------------------------------------------- */
/* Host services (plugin -> host).                                                          */
/* ---------------------------------------------------------------------------------------- */

/* A rigid transform T_A_B: translation then unit quaternion (x, y, z, w). */
typedef struct sod_pose {
  double translation[3];
  double rotation[4];
} sod_pose;

/* IMU-predicted navigation state of B at time t, propagated by the core's IMU odometry from the
 * newest optimised keyframe. covariance is 15x15 row-major over the tangent
 * [dp_W(3), dtheta_B(3), dv_W(3), db_a(3), db_g(3)]. */
typedef struct sod_imu_state {
  uint32_t struct_size;
  sod_time_ns t;
  double p_W[3];  /* position of B in W [m] */
  double q_WB[4]; /* orientation of B in W (x, y, z, w) */
  double v_W[3];  /* velocity of B in W [m/s] */
  double b_a[3];  /* accelerometer bias [m/s^2] */
  double b_g[3];  /* gyroscope bias [rad/s] */
  double covariance[225];
} sod_imu_state;

/* Preintegrated IMU delta between t0 and t1 (Forster et al. 2015), in the body frame at t0:
 *   alpha = delta_p, beta = delta_v, gamma = delta_q, gravity NOT included, so that
 *   p1 = p0 + v0*dt + 0.5*g_W*dt^2 + R0*alpha,  v1 = v0 + g_W*dt + R0*beta,  R1 = R0*gamma.
 * covariance is 9x9 row-major over [d_alpha(3), d_gamma(3), d_beta(3)] (translation first, then
 * rotation, then velocity). Jacobians (3x3 row-major) are with respect to the biases the delta was
 * integrated with (bias_a, bias_g); first-order correction: alpha(b) ~ alpha + J * (b - b_lin). */
typedef struct sod_imu_delta {
  uint32_t struct_size;
  sod_time_ns t0, t1;
  double alpha[3];
  double gamma[4]; /* (x, y, z, w) */
  double beta[3];
  double covariance[81];
  double bias_a[3], bias_g[3]; /* linearisation biases */
  double d_alpha_d_ba[9], d_alpha_d_bg[9];
  double d_beta_d_ba[9], d_beta_d_bg[9];
  double d_gamma_d_bg[9]; /* in the tangent space of gamma (right perturbation) */
  double gravity_W[3];    /* the host's gravity vector [m/s^2], e.g. (0,0,-9.81) */
} sod_imu_delta;

/* A factor submitted by a plugin. Which fields are read depends on kind:
 *
 *  RELATIVE_POSE: T_B0_B1 = pose of B at t1 expressed in B at t0 (t0 < t1). translation [m],
 *     rotation (x,y,z,w), covariance 6x6 over [dp_B0(3), dtheta(3)] (right perturbation of
 *     T_B0_B1).
 *  ABSOLUTE_POSITION: position at time t1 of the point `point_B` (body-frame lever arm, e.g. a GNSS
 *     antenna) expressed in `frame` (W or E). translation = that position [m]; covariance top-left
 *     3x3 [m^2].
 *  ABSOLUTE_POSE: T_W_B at t1. covariance 6x6 over [dp_W(3), dtheta_B(3)].
 *  BODY_VELOCITY: v_B = R_W_B^T * v_W at time t1 [m/s] in translation; covariance top-left 3x3.
 *
 * Every submitted factor is validated by the host: finite values, unit quaternion (|q| within
 * 1e-6 after the host's own normalisation check), symmetric positive-definite covariance
 * whose eigenvalues lie in [1e-12, 1e8] (m^2, rad^2 or (m/s)^2: standard deviations from 1 um
 * or 1 urad to 10 km; anything outside is not a physical uncertainty), t0 < t1 for relative
 * poses. Invalid factors are rejected with a logged reason; `superodom plugin-check` fails a
 * plugin that submits any. A factor whose t1 is after the last IMU sample of the input is
 * rejected at the end of the run ("after_input_end"): every submitted factor ends accepted or
 * rejected by a reason. */
typedef enum sod_frame { SOD_FRAME_WORLD = 0, SOD_FRAME_ENU = 1 } sod_frame;

/* sod_factor.flags (ABI 1.1; zero from a 1.0 plugin). SHARED_INPUT: the factor's information
 * partly derives from measurements another plugin also consumes (e.g. a VIO whose feature depths
 * come from the LiDAR sweeps the LiDAR plugin registers), so it is not independent of that
 * plugin's factors. The host may then discount it (deployment key
 * weighting.shared_information). */
typedef enum sod_factor_flag { SOD_FACTOR_FLAG_SHARED_INPUT = 1u << 0 } sod_factor_flag;

typedef struct sod_factor {
  uint32_t struct_size;
  uint32_t kind; /* one sod_factor_kind */
  sod_time_ns t0;
  sod_time_ns t1;
  double translation[3];
  double rotation[4];
  double covariance[36];
  int32_t frame;     /* sod_frame (ABSOLUTE_POSITION only) */
  double point_B[3]; /* ABSOLUTE_POSITION lever arm in B [m] */
  uint32_t flags;    /* sod_factor_flag bits (ABI 1.1) */
} sod_factor;

/* Products (ABI 1.2): something a plugin hands the host to show or save, never an input of the
 * estimate. The host copies what it keeps before publish_product returns. */
typedef enum sod_product_kind {
  SOD_PRODUCT_POINT_CLOUD = 1 /* points (and optional intensities) in `frame` */
} sod_product_kind;

typedef struct sod_product {
  uint32_t struct_size;
  uint32_t kind;     /* one sod_product_kind */
  sod_time_ns t;     /* the time the product refers to (e.g. the sweep's stamp) */
  const char* name;  /* what it is, e.g. "registered_scan", "local_map", "features" */
  const char* frame; /* "W" (world), "B" (body at t) or a sensor name (that sensor at t) */
  uint32_t num_points;
  const float* xyz;       /* 3*num_points [m] in frame */
  const float* intensity; /* num_points or NULL */
} sod_product;

typedef struct sod_host_api {
  uint32_t struct_size;
  uint32_t abi_major, abi_minor;
  void* ctx; /* opaque, unique per plugin instance: pass it back to every call below */

  void (*log)(void* ctx, int32_t level, const char* message);

  /* IMU-predicted state at t (see sod_imu_state). SOD_UNAVAILABLE before initialisation or
   * when t is beyond the newest IMU sample. */
  int32_t (*predict_state)(void* ctx, sod_time_ns t, sod_imu_state* out);

  /* Preintegrated IMU delta between t0 and t1 with the current bias estimate. */
  int32_t (*preintegrate)(void* ctx, sod_time_ns t0, sod_time_ns t1, sod_imu_delta* out);

  /* Queue a factor (copied). Thread-safe, non-blocking. SOD_INVALID_ARGUMENT when the factor
   * fails validation (it is then counted as rejected); SOD_UNAVAILABLE when the host cannot take
   * it now (before the core's initialisation, after the end of the input): expected, and counted
   * as rejected with its reason in the run's summary and report.json, so no cause to warn. */
  int32_t (*submit_factor)(void* ctx, const sod_factor* factor);

  /* Report this plugin's health; the host records every change with its time. */
  void (*report_health)(void* ctx, int32_t state, sod_time_ns t, const char* reason);

  /* T_B_S of a sensor named in the deployment file. SOD_INVALID_ARGUMENT if unknown. */
  int32_t (*get_extrinsic)(void* ctx, const char* sensor, sod_pose* T_B_S);

  /* ABI 1.2 (NULL from an older host). Hand the host a product to show or save (copied).
   * Thread-safe. Returns SOD_UNAVAILABLE when nobody consumes products of that name; a call
   * with num_points 0 and xyz NULL only asks that question (SOD_OK: somebody does), so a plugin
   * can skip building a product nobody wants. */
  int32_t (*publish_product)(void* ctx, const sod_product* product);
} sod_host_api;

/* ---------------------------------------------------------------------------------------- */
/* The plugin side.                                                                         */
/* ---------------------------------------------------------------------------------------- */

/* Every function that can fail writes a NUL-terminated message of at most err_cap bytes
 * (including the NUL) into err when it returns anything but SOD_OK. Text is UTF-8. The host
 * reads no byte of err past err_cap (a message without a NUL is truncated and marked so) and
 * replaces invalid UTF-8 here, in log messages, health reasons and the descriptor's strings by
 * U+FFFD; it takes at most 64 KiB of a log message or health reason and 4 KiB of a descriptor
 * string. */
typedef struct sod_plugin_descriptor {
  uint32_t struct_size;
  uint32_t abi_major, abi_minor; /* SOD_ABI_VERSION_* the plugin was built with */
  const char* id;                /* unique short name, e.g. "lidar" */
  const char* version;           /* the plugin's own version string */
  const char* description;       /* one line */
  uint32_t consumes;             /* bitmask of sod_measurement_kind */
  uint32_t emits;                /* bitmask of sod_factor_kind */

  /* params_json: the deployment's "params" object for this plugin, as JSON text. The host API
   * pointer stays valid until destroy returns. */
  int32_t (*create)(const sod_host_api* host, const char* params_json, void** instance, char* err,
                    size_t err_cap);
  int32_t (*start)(void* instance, char* err, size_t err_cap);
  int32_t (*on_measurement)(void* instance, const sod_measurement* m, char* err, size_t err_cap);
  /* Finish pending work (e.g. write a map) and stop emitting. */
  int32_t (*stop)(void* instance, char* err, size_t err_cap);
  void (*destroy)(void* instance);
} sod_plugin_descriptor;

/* The exported entry: returns a pointer to a static descriptor that lives as long as the
 * library stays loaded. Never NULL. */
typedef const sod_plugin_descriptor* (*sod_plugin_entry_fn)(void);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* SUPERODOM_PLUGIN_ABI_H */
