/*
 * app_internal.h - state shared by the core's modules (app.c, dispatch.c).
 * Everything lives in one struct so app_init() can reset all of it at once.
 */
#ifndef MANDUCA_APP_INTERNAL_H
#define MANDUCA_APP_INTERNAL_H

#include <stdbool.h>
#include <stdint.h>

#include "app.h"
#include "behaviour.h"
#include "config.h"
#include "estimator.h"
#include "frame.h"
#include "generated/manduca_proto.h"
#include "lis3dh.h"
#include "link.h"
#include "motor.h"

#define APP_STATE_UNKNOWN 0xFFu
#define APP_GAIT_STEP_NONE 0xFFFFu
#define APP_CAL_SETTLE_MS  300u   /* motors coast, body relaxes */
#define APP_CAL_WAIT_MS    500u   /* after the settle: longest wait for a sensor still starting */
#define APP_CAL_AVERAGE_MS 250u   /* rest angle averaging window */
#define APP_CAL_MIN_SAMPLES 20u
#define APP_CAL_MAX_SPREAD_DEG 3.0f /* raw angle spread allowed while averaging */
#define APP_RX_BUDGET 256u          /* UART bytes handled per tick (921600 baud ~ 92/ms) */
/* homing (app.c "Homing"): the slack end found by the contact angle */
#define APP_HOME_UNWIND_DUTY  300     /* per mille */
#define APP_HOME_TAKEUP_DUTY  150     /* per mille: slow, so the angle filter lags little */
#define APP_HOME_PLATEAU      200     /* counts (1 mm) unwound with psi flat: every tendon slack */
#define APP_HOME_FLAT_DEG     0.3f    /* psi falling less than this counts as flat */
#define APP_HOME_RISE1_DEG    0.5f    /* take-up: first point above the floor */
#define APP_HOME_RISE2_DEG    1.5f    /* second point: the line through both gives the slack end */
#define APP_HOME_SETTLE_MS    100u    /* braked before the floor is measured */
#define APP_HOME_FLOOR_MS     50u     /* floor averaging */
#define APP_HOME_EXTRA        400     /* counts beyond travel + plateau an unwind/take-up may go */
#define APP_JOG_TIMEOUT_MS    3000u
#define APP_JOG_SETTLE_MS     100u    /* braked before JOG_DONE reads psi */

/* faults that block motion; the others (config_defaulted, reset causes) only inform */
#define APP_BLOCKING_FAULTS ((1u << FAULT_BIT_ESTOP) | (1u << FAULT_BIT_LINK_WATCHDOG) | \
                             (1u << FAULT_BIT_TRANSITION_TIMEOUT) | (1u << FAULT_BIT_STALL) | \
                             (1u << FAULT_BIT_SENSOR) | (1u << FAULT_BIT_RUNAWAY))

typedef enum {
    CAL_NONE = 0, CAL_HOME_WAIT, CAL_HOME_UNWIND, CAL_HOME_FLOOR, CAL_HOME_TAKEUP,
    CAL_RELAX, CAL_SETTLE, CAL_AVERAGE
} cal_phase_t;

typedef struct {
    uint8_t mech;                        /* mechanism being taken up (0-based) */
    int32_t start[APP_MECHANISMS];       /* position where this phase started */
    int32_t flat_pos[APP_MECHANISMS];    /* unwind: position of the last real fall of psi */
    float flat_psi[APP_MECHANISMS];      /* and psi there */
    float floor_sum;
    uint16_t floor_n;
    float floor;                         /* take-up: psi with every tendon slack */
    int32_t p1;                          /* take-up: position at floor + RISE1 (have_p1) */
    uint32_t t1_ms;
    bool have_p1;
} home_t;

typedef struct {
    cal_phase_t phase;
    uint32_t phase_ms, start_ms;
    float sum_u[APP_MECHANISMS], sum_w[APP_MECHANISMS];
    float sum_n2[APP_MECHANISMS];  /* |a|^2, mg^2: the acceleration gate's reference */
    float min_deg[APP_MECHANISMS], max_deg[APP_MECHANISMS];
    uint16_t n[APP_MECHANISMS];
    home_t home;
} cal_t;

typedef struct {
    bool active, braking;
    uint8_t m;                /* 0-based */
    int32_t start_pos, target;
    int16_t psi_start;
    uint32_t start_ms, brake_ms;
} jog_t;

typedef struct {
    bool active;
    uint8_t states[MANDUCA_MAX_GAIT_STATES];
    uint8_t n;
    uint16_t cycles;        /* 0 = until STOP */
    uint16_t dwell_ms;
    uint32_t step;          /* transitions started (GAIT_DONE/gait_step carry the low 16 bits) */
    uint16_t cycles_done;
    bool stop_requested;
    bool dwelling;
    uint32_t dwell_start_ms;
} gait_t;

typedef struct {
    bool active;
    uint8_t from_state, to_state;
    uint32_t start_ms;
    uint16_t gait_step;
} transition_t;

/* Parameters derived from the configuration, cached by app_params_refresh()
 * whenever the configuration changes (app_init, app_apply_param): the tick reads
 * these and never looks a parameter up in the config record. */
typedef struct {
    beh_params_t beh;
    motor_params_t motor;
    uint8_t sensor_axes;
} mech_params_t;

typedef struct {
    mech_params_t mech[APP_MECHANISMS];
    uint32_t watchdog_ms;
    uint32_t telemetry_rate;
} app_params_t;

typedef struct {
    config_t cfg;
    app_params_t par;           /* derived from cfg: keep in step through app_params_refresh() */
    uint32_t now_ms;
    uint32_t faults;
    uint8_t fault_mech;
    bool calibrated;
    bool homed;                 /* the encoder zero is the slack end (homing or CALIBRATE since reset) */
    uint8_t state;              /* current state index, APP_STATE_UNKNOWN */
    /* sensors */
    lis3dh_t accel[APP_MECHANISMS];
    lis3dh_bus_t bus;
    estimator_t est[APP_MECHANISMS];
    bool sensor_bad[APP_MECHANISMS];  /* sensor faulty now (driver or data) */
    uint8_t sensor_reported;          /* mechanisms (bit m) whose sensor fault was sent since
                                         the last CLEAR_FAULT or since it was ok again */
    /* actuation */
    motor_t motor[APP_MECHANISMS];
    behaviour_t beh[APP_MECHANISMS];
    transition_t tr;
    gait_t gait;
    cal_t cal;
    jog_t jog;
    /* link */
    frame_decoder_t dec;
    link_t link;
    bool link_seen;             /* a frame arrived since reset: the link watchdog is armed */
    uint32_t last_rx_ms;
    uint32_t rx_duplicates, motion_commands;
    /* telemetry */
    uint32_t telem_acc;
    uint16_t stream_seq;
    /* board */
    uint32_t capabilities;
} app_t;

extern app_t g_app;

/* app.c services used by dispatch.c */
bool app_moving(void);
uint8_t app_mode(void);
void app_fault_raise(uint32_t bits, uint8_t mech, const char *why);
void app_clear_faults(void);
void app_estop(void);
void app_stop(void);
uint8_t app_start_transition(uint8_t to_state, uint16_t gait_step);
void app_start_gait(const uint8_t *states, uint8_t n, uint16_t cycles, uint16_t dwell_ms);
void app_start_calibration(void);
bool app_can_home(void);                     /* CALIBRATE can find the slack end (or need not) */
void app_start_jog(uint8_t m, int32_t delta_counts);
uint8_t app_sensor_fault_mask(void);
void app_log(uint8_t level, const char *fmt, ...);
int16_t app_psi_cdeg(uint8_t m);
beh_params_t app_beh_params(uint8_t m);      /* derived from g_app.cfg now (not the cache) */
motor_params_t app_motor_params(uint8_t m);  /* derived from g_app.cfg now (not the cache) */
void app_params_refresh(void);               /* g_app.par from g_app.cfg */
uint8_t app_check_param(uint8_t param, uint8_t mech, float value, uint8_t *field); /* 0 or ERR_* */
void app_apply_param(uint8_t param, uint8_t mech, float value);

/* dispatch.c */
void dispatch_frame(const frame_t *f);

#endif /* MANDUCA_APP_INTERNAL_H */
