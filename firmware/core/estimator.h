/*
 * estimator.h - contact angle psi of one friction mechanism from its LIS3DH.
 *
 * At rest the accelerometer measures the reaction to gravity: +1 g along the
 * axis pointing up. sensor_axes (schema) names two body axes of the sensor:
 * u, the axis that lies in the bending plane along the robot, and w, the axis
 * that points up when the mechanism lies flat, each with its sign:
 *   0 (+x,+z) 1 (-x,+z) 2 (+y,+z) 3 (-y,+z) 4 (+x,-z) 5 (-x,-z) 6 (+y,-z) 7 (-y,-z)
 * The absolute angle is psi_abs = atan2(a_u, a_w) in degrees: positive when the
 * u axis tilts upwards. So a sensor model for a mechanism at angle psi_abs
 * reports a_u = g sin(psi_abs), a_w = g cos(psi_abs) (and ~0 on the third axis).
 * Mount (or choose sensor_axes) so that winding the tendon increases psi.
 *
 * Filtering: each plausible sample updates a first-order low-pass of (a_u, a_w)
 * with ESTIMATOR_ALPHA (at the 400 Hz ODR: ~-3 dB at 14 Hz); psi is the angle of
 * the filtered vector minus the calibrated rest angle. A sample is implausible
 * when |a| is outside [0.7 g, 1.3 g] or its in-plane part is under 0.5 g; it is
 * not used. They are counted with a leak (+1 for an implausible sample, -1 for a
 * plausible one, held within 0..ESTIMATOR_IMPLAUSIBLE_RUN), and the sensor is faulty
 * while the count is at ESTIMATOR_IMPLAUSIBLE_RUN: after that many in a row, or when
 * its samples are implausible more often than not (noise, a failing part: after about
 * 25 / (2p - 1) samples at a fraction p), which a count of samples in a row can miss
 * for seconds (at p = 0.8 a run of 25 takes ~1 s on average). One plausible sample
 * ends it (the app latches the fault).
 *
 * Acceleration gate: the accelerometer measures gravity plus the capsule's own
 * acceleration a_c, and reads a_c as tilt. A plausible sample whose magnitude
 * departs from the sensor's rest magnitude g_ref by d = |a| - g_ref is weighted
 * down in the low-pass (alpha x weight):
 *   weight = 1                          for |d| <= ESTIMATOR_ACCEL_GATE_MG
 *   weight = (ESTIMATOR_ACCEL_GATE_MG/d)^2  beyond (0.25 at twice the gate)
 * a Cauchy-like robust weight: |a_c| >= |d|, so a sample that cannot be gravity
 * alone has little say, but the weight never reaches 0, so a sensor whose |a|
 * really is off (offset or gain error larger than the gate) still tracks, only
 * slower, and psi never freezes. g_ref is the mean |a| CALIBRATE measured at rest
 * (estimator_set_rest; 1 g until then), so the LIS3DH's own offset and gain error
 * (up to ~+-40 mg) do not count as motion. d uses |a|^2 - g_ref^2 ~ 2 g_ref d (no
 * square root).
 * Limit (measured on the emulator, hil_sim): acceleration along the floor, the
 * capsule's main motion during a transition, is at right angles to gravity, and
 * |g + a_c| = g sqrt(1 + (a_c/g)^2) changes only to second order: 0.09 g of
 * horizontal acceleration tilts the reading by ~5 deg but changes |a| by 4 mg,
 * inside the noise. The gate catches the components along gravity (bumps,
 * vibration, a lifted or dropped capsule) and hard shocks; it cannot see a purely
 * horizontal acceleration, which no single accelerometer can tell from tilt.
 */
#ifndef MANDUCA_ESTIMATOR_H
#define MANDUCA_ESTIMATOR_H

#include <stdbool.h>
#include <stdint.h>

#define ESTIMATOR_ALPHA            0.2f
#define ESTIMATOR_G_MIN_MG         700
#define ESTIMATOR_G_MAX_MG         1300
#define ESTIMATOR_PLANE_MIN_MG     500
#define ESTIMATOR_IMPLAUSIBLE_RUN  25u  /* ~60 ms at 400 Hz */
#define ESTIMATOR_ACCEL_GATE_MG    30   /* |a| - g_ref beyond this: weighted down (see above) */
#define ESTIMATOR_G_REF_MG         1000.0f /* g_ref before calibration */

typedef struct {
    float u, w;               /* filtered in-plane components, mg */
    bool primed;              /* filter has a first sample */
    float psi_abs_deg;        /* angle of the filtered vector */
    float raw_deg;            /* angle of the last plausible sample (unfiltered) */
    float rest_deg;           /* calibrated rest angle (absolute) */
    float g2_ref;             /* g_ref^2, mg^2: |a|^2 at rest (CALIBRATE) */
    float n2;                 /* |a|^2 of the last sample, mg^2 */
    float weight;             /* acceleration-gate weight of the last plausible sample */
    uint32_t gated_total;     /* plausible samples weighted down by the gate */
    uint16_t implausible_run; /* leaky count: +1 implausible, -1 plausible, 0..RUN */
    uint32_t samples, implausible_total;
} estimator_t;

void estimator_reset(estimator_t *e);

/* Feed one sample (mg). Returns false when it was implausible (and ignored). */
bool estimator_update(estimator_t *e, const int16_t mg[3], uint8_t sensor_axes);

/* Calibrated rest: angle (deg, absolute) and mean |a|^2 at rest (mg^2; <= 0 keeps 1 g). */
void estimator_set_rest(estimator_t *e, float rest_deg, float g2_ref);

/* Acceleration-gate weight of a sample with |a|^2 = n2 (mg^2), 0..1. */
float estimator_gate_weight(const estimator_t *e, float n2);

/* Too many implausible samples: the leaky count reached ESTIMATOR_IMPLAUSIBLE_RUN. */
bool estimator_faulty(const estimator_t *e);

/* Filtered contact angle relative to rest, degrees. */
float estimator_psi(const estimator_t *e);

/* Angle of the in-plane vector (u, w), degrees, -180..180. */
float estimator_angle_deg(float u, float w);

/* Axis selection of sensor_axes: index (0 x, 1 y, 2 z) and sign of u and w. */
void estimator_axes(uint8_t sensor_axes, int *u_axis, float *u_sign, int *w_axis, float *w_sign);

#endif /* MANDUCA_ESTIMATOR_H */
