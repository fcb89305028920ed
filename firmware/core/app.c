/*
 * app.c - the firmware core: init, the 1 kHz tick, the safety supervisor,
 * transitions, the gait sequencer, calibration and telemetry.
 *
 * Safety supervisor (every fault stops the motors, sets its bit in the fault
 * word and sends a FAULT event with the bits it raised, plus a LOG line):
 *   estop              ESTOP command. H-bridge STBY low. Latched until CLEAR_FAULT.
 *   link_watchdog      no good frame for watchdog_ms (armed by the first frame
 *                      after reset). Clears itself on the next good frame; the
 *                      motors stay off until the next motion command.
 *   transition_timeout a mechanism not done within transition_timeout. Latched.
 *   stall              |duty| above the dead band (10 %) without encoder progress
 *                      for stall_ms. Latched.
 *   runaway            the position moved 0.5 mm against the duty (reversed
 *                      encoder, swapped motor leads) or, once homed, left
 *                      [-1 mm, travel + 1 mm] (motor.h). Latched.
 *   sensor             I2C NACK/timeout (3 in a row), wrong WHO_AM_I, a config
 *                      that does not read back, no new data for 50 ms, or a
 *                      leaky count of implausible samples at 25 (|a| far from 1 g;
 *                      estimator.h). Latched;
 *                      CLEAR_FAULT raises it again while the sensor is still bad.
 *                      One bit for all sensors, but each mechanism's sensor fault
 *                      gets its own FAULT event (raised has the sensor bit, mech
 *                      names it) and LOG line, even when the bit is already set:
 *                      once per mechanism after boot, after CLEAR_FAULT and after
 *                      that sensor was ok again.
 *   config_defaulted   stored configuration missing/bad: defaults in use.
 *   reset_watchdog, brownout: the cause of the last reset (hal_reset_cause).
 * The last three only inform (motion is not refused); CLEAR_FAULT clears them,
 * a successful SAVE_CONFIG clears config_defaulted. The others block motion
 * (NACK fault_active). A fault ends a running transition (TRANSITION_DONE),
 * gait (GAIT_DONE) or calibration (CALIBRATION_DONE) at once with the result
 * stopped (estop), watchdog, timeout, stall or sensor_fault. Other faults brake
 * the motors (duty 0, short brake); estop puts the bridge in standby (coast).
 */
#include "app.h"

#include <stdarg.h>
#include <string.h>

#include "app_internal.h"
#include "hal.h"
#include "hbridge.h"

app_t g_app;

static void send_fault_event(uint32_t raised, uint8_t mech);
static void jog_end(uint8_t result);

/* ------------------------------------------------------------------ parameters */

beh_params_t app_beh_params(uint8_t m)
{
    const config_t *c = &g_app.cfg;
    beh_params_t p;
    p.mech_type = (uint8_t)config_get(c, CFG_MECH_TYPE, m);
    p.preferred_dir = (uint8_t)config_get(c, CFG_PREFERRED_DIR, m);
    p.psi_star = config_get(c, CFG_PSI_STAR, m);
    p.hysteresis = config_get(c, CFG_HYSTERESIS, m);
    p.travel = (int32_t)(config_get(c, CFG_TENDON_TRAVEL, m) * (float)MOTOR_COUNTS_PER_MM);
    p.timeout_ms = (uint32_t)config_get(c, CFG_TRANSITION_TIMEOUT, m);
    return p;
}

motor_params_t app_motor_params(uint8_t m)
{
    const config_t *c = &g_app.cfg;
    motor_params_t p;
    p.duty_limit = (int16_t)(config_get(c, CFG_DUTY_LIMIT, m) * 1000.0f + 0.5f);
    p.has_encoder = config_get(c, CFG_HAS_ENCODER, m) >= 0.5f;
    p.open_loop_ms = (uint32_t)config_get(c, CFG_OPEN_LOOP_MS, m);
    p.travel = (int32_t)(config_get(c, CFG_TENDON_TRAVEL, m) * (float)MOTOR_COUNTS_PER_MM);
    p.stall_ms = (uint32_t)config_get(c, CFG_STALL_MS, 0);
    p.enc_sign = config_get(c, CFG_ENCODER_SIGN, m) < 0.0f ? -1 : 1;
    p.polarity = config_get(c, CFG_MOTOR_POLARITY, m) < 0.0f ? -1 : 1;
    return p;
}

void app_params_refresh(void)
{
    app_params_t *p = &g_app.par;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        p->mech[m].beh = app_beh_params(m);
        p->mech[m].motor = app_motor_params(m);
        p->mech[m].sensor_axes = (uint8_t)config_get(&g_app.cfg, CFG_SENSOR_AXES, m);
    }
    p->watchdog_ms = (uint32_t)config_get(&g_app.cfg, CFG_WATCHDOG_MS, 0);
    p->telemetry_rate = (uint32_t)config_get(&g_app.cfg, CFG_TELEMETRY_RATE, 0);
}

int16_t app_psi_cdeg(uint8_t m)
{
    float c = estimator_psi(&g_app.est[m]) * 100.0f;
    if (c > 32767.0f) {
        return 32767;
    }
    if (c < -32767.0f) {
        return -32767;
    }
    return (int16_t)(c < 0.0f ? c - 0.5f : c + 0.5f);
}

/* ------------------------------------------------------------------ log */

void app_log(uint8_t level, const char *fmt, ...)
{
    msg_log_t msg;
    msg.level = level;
    msg.t_ms = g_app.now_ms;
    va_list ap;
    va_start(ap, fmt);
    link_vformat(msg.text, LINK_LOG_MAX < sizeof(msg.text) ? LINK_LOG_MAX : sizeof(msg.text), fmt, ap);
    va_end(ap);
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_log_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_event(&g_app.link, MSG_LOG, payload, (size_t)n);
    }
}

/* ------------------------------------------------------------------ state queries */

bool app_moving(void)
{
    return g_app.tr.active || g_app.gait.active || g_app.cal.phase != CAL_NONE || g_app.jog.active;
}

uint8_t app_mode(void)
{
    if (g_app.faults & APP_BLOCKING_FAULTS) {
        return MODE_FAULT;
    }
    if (g_app.cal.phase != CAL_NONE) {
        return MODE_CALIBRATING;
    }
    if (g_app.gait.active) {
        return MODE_GAIT;
    }
    if (g_app.jog.active) {
        return MODE_JOG;
    }
    return g_app.tr.active ? MODE_TRANSITION : MODE_IDLE;
}

/* sensors that have failed (driver fault or bad data), not those still starting up */
uint8_t app_sensor_fault_mask(void)
{
    uint8_t mask = 0;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (g_app.sensor_bad[m] || g_app.accel[m].fault != LIS3DH_FAULT_NONE) {
            mask |= (uint8_t)(1u << m);
        }
    }
    return mask;
}

/* every sensor delivers samples and its angle filter has one */
static bool sensors_primed(void)
{
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (!g_app.accel[m].ready || !g_app.est[m].primed) {
            return false;
        }
    }
    return true;
}

/* behaviour digit of mechanism m (0-based) in state s: mechanism 1 is the most significant */
static uint8_t state_digit(uint8_t s, uint8_t m)
{
    for (uint8_t k = (uint8_t)(m + 1u); k < APP_MECHANISMS; k++) {
        s = (uint8_t)(s / APP_BEHAVIOURS);
    }
    return (uint8_t)(s % APP_BEHAVIOURS);
}

/* ------------------------------------------------------------------ transitions and gait */

static void gait_end(uint8_t result)
{
    gait_t *g = &g_app.gait;
    if (!g->active) {
        return;
    }
    g->active = false;
    msg_gait_done_t msg = {0};
    msg.result = result;
    msg.cycles_done = g->cycles_done;
    msg.transitions = (uint16_t)g->step;
    msg.t_ms = g_app.now_ms;
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_gait_done_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_event(&g_app.link, MSG_GAIT_DONE, payload, (size_t)n);
    }
}

static void gait_after_transition(void)
{
    gait_t *g = &g_app.gait;
    uint32_t k = g->step - 1u; /* index of the transition that ended */
    if (k > 0u && k % g->n == 0u) {
        g->cycles_done++;
    }
    if (g->stop_requested) {
        gait_end(RESULT_STOPPED);
    } else if (g->cycles != 0u && g->cycles_done >= g->cycles) {
        gait_end(RESULT_OK);
    } else {
        g->dwelling = true;
        g->dwell_start_ms = g_app.now_ms;
    }
}

static void transition_end(uint8_t result)
{
    transition_t *t = &g_app.tr;
    if (!t->active) {
        return;
    }
    t->active = false;
    g_app.state = result == RESULT_OK ? t->to_state : APP_STATE_UNKNOWN;
    msg_transition_done_t msg = {0};
    msg.from_state = t->from_state;
    msg.to_state = t->to_state;
    msg.result = result;
    msg.duration_ms = g_app.now_ms - t->start_ms;
    msg.t_ms = g_app.now_ms;
    msg.gait_step = t->gait_step;
    msg.psi_cdeg_count = APP_MECHANISMS;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        msg.psi_cdeg[m] = app_psi_cdeg(m);
    }
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_transition_done_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_event(&g_app.link, MSG_TRANSITION_DONE, payload, (size_t)n);
    }
    if (g_app.gait.active) {
        if (result == RESULT_OK) {
            gait_after_transition();
        } else {
            gait_end(result);
        }
    }
}

uint8_t app_start_transition(uint8_t to_state, uint16_t gait_step)
{
    transition_t *t = &g_app.tr;
    t->active = true;
    t->from_state = g_app.state;
    t->to_state = to_state;
    t->start_ms = g_app.now_ms;
    t->gait_step = gait_step;
    if (!hbridge_enabled()) {
        hbridge_enable();
    }
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        behaviour_start(&g_app.beh[m], &g_app.motor[m], &g_app.par.mech[m].beh, state_digit(to_state, m),
                        g_app.now_ms);
    }
    return 0;
}

void app_start_gait(const uint8_t *states, uint8_t n, uint16_t cycles, uint16_t dwell_ms)
{
    gait_t *g = &g_app.gait;
    *g = (gait_t){0};
    g->active = true;
    for (uint8_t i = 0; i < n && i < MANDUCA_MAX_GAIT_STATES; i++) {
        g->states[i] = states[i];
    }
    g->n = n;
    g->cycles = cycles;
    g->dwell_ms = dwell_ms;
    g->step = 1;
    app_start_transition(g->states[0], 0);
}

static void gait_tick(void)
{
    gait_t *g = &g_app.gait;
    if (!g->active || !g->dwelling || g_app.now_ms - g->dwell_start_ms < g->dwell_ms) {
        return;
    }
    g->dwelling = false;
    uint32_t k = g->step++;
    app_start_transition(g->states[k % g->n], (uint16_t)k);
}

static void transition_tick(void)
{
    transition_t *t = &g_app.tr;
    if (!t->active) {
        return;
    }
    /* each mechanism has its own timeout: one that expired is a fault at once,
     * even while the other is still moving */
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        const behaviour_t *b = &g_app.beh[m];
        if (b->done && b->result == RESULT_TIMEOUT) {
            app_fault_raise(1u << FAULT_BIT_TRANSITION_TIMEOUT, (uint8_t)(m + 1u), "transition timeout");
            return;
        }
    }
    uint8_t result = RESULT_OK;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        const behaviour_t *b = &g_app.beh[m];
        if (!b->done) {
            return;
        }
        if (result == RESULT_OK) {
            result = b->result;
        }
    }
    if (result == RESULT_TRAVEL_LIMIT) {
        app_log(LOG_LEVEL_WARNING, "transition to state %u: travel limit before psi* was passed",
                (uint32_t)t->to_state);
    }
    transition_end(result);
}

void app_stop(void)
{
    gait_t *g = &g_app.gait;
    if (g->active && !g->dwelling && g_app.tr.active) {
        g->stop_requested = true; /* the gait ends at the next state */
        return;
    }
    if (g->active) {
        gait_end(RESULT_STOPPED);
        return;
    }
    if (g_app.tr.active) {
        for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
            behaviour_stop_hold(&g_app.beh[m], &g_app.motor[m], g_app.now_ms);
        }
        transition_end(RESULT_STOPPED);
    }
    if (g_app.jog.active) {
        motor_off(&g_app.motor[g_app.jog.m], false);
        jog_end(RESULT_STOPPED);
    }
}

/* ------------------------------------------------------------------ jog (bring-up) */

void app_start_jog(uint8_t m, int32_t delta_counts)
{
    jog_t *j = &g_app.jog;
    if (!hbridge_enabled()) {
        hbridge_enable();
    }
    g_app.state = APP_STATE_UNKNOWN;
    behaviour_idle(&g_app.beh[m], &g_app.motor[m], false);
    g_app.beh[m].target = BEHAVIOUR_UNKNOWN;
    *j = (jog_t){0};
    j->active = true;
    j->m = m;
    j->start_pos = g_app.motor[m].pos;
    j->target = j->start_pos + delta_counts;
    j->psi_start = app_psi_cdeg(m);
    j->start_ms = g_app.now_ms;
    motor_goto(&g_app.motor[m], j->target, g_app.now_ms);
}

static void jog_end(uint8_t result)
{
    jog_t *j = &g_app.jog;
    if (!j->active) {
        return;
    }
    j->active = false;
    msg_jog_done_t msg = {0};
    msg.mech = (uint8_t)(j->m + 1u);
    msg.result = result;
    msg.moved = g_app.motor[j->m].pos - j->start_pos;
    msg.psi_start_cdeg = j->psi_start;
    msg.psi_end_cdeg = app_psi_cdeg(j->m);
    msg.t_ms = g_app.now_ms;
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_jog_done_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_event(&g_app.link, MSG_JOG_DONE, payload, (size_t)n);
    }
}

static void jog_tick(void)
{
    jog_t *j = &g_app.jog;
    motor_t *mo = &g_app.motor[j->m];
    if (!j->active) {
        return;
    }
    if (j->braking) {
        if (g_app.now_ms - j->brake_ms >= APP_JOG_SETTLE_MS) {
            jog_end(RESULT_OK);
        }
    } else if (motor_at(mo, j->target)) {
        motor_off(mo, false);
        j->braking = true;
        j->brake_ms = g_app.now_ms;
    } else if (g_app.now_ms - j->start_ms >= APP_JOG_TIMEOUT_MS) {
        motor_off(mo, false);
        jog_end(RESULT_TIMEOUT);
    }
}

/* ------------------------------------------------------------------ calibration */

static void cal_end(uint8_t result)
{
    cal_t *c = &g_app.cal;
    if (c->phase == CAL_NONE) {
        return;
    }
    c->phase = CAL_NONE;
    msg_calibration_done_t msg = {0};
    msg.result = result;
    msg.t_ms = g_app.now_ms;
    msg.rest_cdeg_count = APP_MECHANISMS;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        msg.rest_cdeg[m] = (int16_t)(g_app.est[m].rest_deg * 100.0f);
    }
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_calibration_done_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_event(&g_app.link, MSG_CALIBRATION_DONE, payload, (size_t)n);
    }
}

/* ------------------------------------------------------------------ homing
 *
 * After a reset the encoder count starts at 0 wherever the motor stood: a reset
 * mid-stroke would make a wound tendon the new rest. So the first CALIBRATE after
 * a reset (g_app.homed false) finds each tendon's slack end by the contact angle
 * before it zeroes anything:
 *   1. HOME_WAIT: every sensor delivers (bounded by APP_CAL_WAIT_MS);
 *   2. HOME_UNWIND: every motor unwinds at APP_HOME_UNWIND_DUTY until each one
 *      has unwound APP_HOME_PLATEAU counts (1 mm) since its psi last fell by
 *      APP_HOME_FLAT_DEG. A wound tendon bends the body and both capsules tilt
 *      (on the emulator 4.5 deg/mm at its own end, 2.5 at the other): psi flat at
 *      both ends while both motors unwind means both tendons are slack. Any
 *      psi is only compared with itself, so no stored rest angle is needed;
 *   3. per mechanism, HOME_FLOOR: the one taken up before back at its new 0,
 *      braked APP_HOME_SETTLE_MS, psi averaged
 *      APP_HOME_FLOOR_MS (the floor); HOME_TAKEUP: wind at APP_HOME_TAKEUP_DUTY
 *      until psi is APP_HOME_RISE1_DEG and then APP_HOME_RISE2_DEG above the
 *      floor; the line through the two points meets the floor at the slack end,
 *      less the angle's lag (APP_HOME_LAG_MS at the take-up speed). That point
 *      becomes position 0;
 *   4. back to 0 and the usual calibration (CAL_RELAX, CAL_SETTLE, CAL_AVERAGE).
 * Bounded: an unwind or take-up longer than travel + plateau + APP_HOME_EXTRA
 * ends CALIBRATION_DONE travel_limit with a LOG line saying which. Stall and
 * runaway stay armed throughout (a reversed motor or encoder faults here too).
 * CALIBRATE is refused (NACK cannot_home) before it starts when a mechanism has
 * no encoder: then the slack end cannot be measured. A CALIBRATE once homed
 * since the reset unwinds to 0 as before (fast).
 */

#define APP_HOME_LAG_MS 30.0f /* psi lags the tendon: the 400 Hz low-pass (alpha 0.2: 10 ms)
                                 and the body's own relaxation (emulator 20 ms) */

bool app_can_home(void)
{
    if (g_app.homed) {
        return true;
    }
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (!g_app.par.mech[m].motor.has_encoder) {
            return false;
        }
    }
    return true;
}

static void motors_brake(void)
{
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        motor_off(&g_app.motor[m], false);
    }
}

static void cal_phase(cal_phase_t phase)
{
    g_app.cal.phase = phase;
    g_app.cal.phase_ms = g_app.now_ms;
}

static void home_fail(uint8_t m, const char *why)
{
    motors_brake();
    app_log(LOG_LEVEL_ERROR, "homing failed: mech %u: %s", (uint32_t)(m + 1u), why);
    cal_end(RESULT_TRAVEL_LIMIT);
}

static int32_t home_limit(uint8_t m)
{
    return g_app.par.mech[m].motor.travel + APP_HOME_PLATEAU + APP_HOME_EXTRA;
}

static void home_unwind_start(void)
{
    home_t *h = &g_app.cal.home;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        h->start[m] = h->flat_pos[m] = g_app.motor[m].pos;
        h->flat_psi[m] = estimator_psi(&g_app.est[m]);
        motor_drive(&g_app.motor[m], -APP_HOME_UNWIND_DUTY, g_app.now_ms);
    }
    cal_phase(CAL_HOME_UNWIND);
}

static void home_floor_start(uint8_t m)
{
    home_t *h = &g_app.cal.home;
    h->mech = m;
    h->floor_sum = 0.0f;
    h->floor_n = 0;
    cal_phase(CAL_HOME_FLOOR);
}

static void home_unwind_tick(void)
{
    home_t *h = &g_app.cal.home;
    bool all_flat = true;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        int32_t pos = g_app.motor[m].pos;
        float psi = estimator_psi(&g_app.est[m]);
        if (psi < h->flat_psi[m] - APP_HOME_FLAT_DEG) {
            h->flat_psi[m] = psi;
            h->flat_pos[m] = pos;
        }
        all_flat = all_flat && h->flat_pos[m] - pos >= APP_HOME_PLATEAU;
        if (h->start[m] - pos > home_limit(m)) {
            home_fail(m, "the contact angle kept falling over more than the stroke");
            return;
        }
    }
    if (all_flat) {
        motors_brake();
        home_floor_start(0);
    }
}

static void home_floor_tick(uint32_t in_phase)
{
    home_t *h = &g_app.cal.home;
    if (h->mech > 0u && !motor_at(&g_app.motor[h->mech - 1u], 0)) {
        g_app.cal.phase_ms = g_app.now_ms; /* the one taken up before goes back to its slack end first */
        return;
    }
    if (in_phase < APP_HOME_SETTLE_MS) {
        return;
    }
    h->floor_sum += estimator_psi(&g_app.est[h->mech]);
    h->floor_n++;
    if (in_phase < APP_HOME_SETTLE_MS + APP_HOME_FLOOR_MS) {
        return;
    }
    h->floor = h->floor_sum / (float)h->floor_n;
    h->start[h->mech] = g_app.motor[h->mech].pos;
    h->have_p1 = false;
    motor_drive(&g_app.motor[h->mech], APP_HOME_TAKEUP_DUTY, g_app.now_ms);
    cal_phase(CAL_HOME_TAKEUP);
}

/* the slack end, in the counts of now: the line through (p1, RISE1) and (p2, RISE2)
 * meets the floor, less the lag of psi at the take-up speed */
static int32_t home_slack_end(const home_t *h, int32_t p2)
{
    float dp = (float)(p2 - h->p1);
    uint32_t dt = g_app.now_ms - h->t1_ms;
    float speed = dt > 0u ? dp / (float)dt : 0.0f; /* counts per ms */
    float end = (float)h->p1 - dp * APP_HOME_RISE1_DEG / (APP_HOME_RISE2_DEG - APP_HOME_RISE1_DEG) -
                speed * APP_HOME_LAG_MS;
    return (int32_t)(end < 0.0f ? end - 0.5f : end + 0.5f);
}

static void home_done(void)
{
    g_app.homed = true;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        motor_window(&g_app.motor[m], true);
        motor_goto(&g_app.motor[m], 0, g_app.now_ms); /* to the slack end */
    }
    app_log(LOG_LEVEL_INFO, "homed: slack ends found");
    cal_phase(CAL_RELAX);
}

static void home_takeup_tick(void)
{
    home_t *h = &g_app.cal.home;
    uint8_t m = h->mech;
    motor_t *mo = &g_app.motor[m];
    float rise = estimator_psi(&g_app.est[m]) - h->floor;
    if (!h->have_p1 && rise > APP_HOME_RISE1_DEG) {
        h->have_p1 = true;
        h->p1 = mo->pos;
        h->t1_ms = g_app.now_ms;
    } else if (h->have_p1 && rise > APP_HOME_RISE2_DEG) {
        int32_t p2 = mo->pos;
        motor_off(mo, false);
        motor_set_position(mo, &g_app.par.mech[m].motor, p2 - home_slack_end(h, p2));
        /* back to the slack end: a taut tendon would move the other's slack end too
         * (the body couples them) */
        motor_goto(mo, 0, g_app.now_ms);
        if (m + 1u < APP_MECHANISMS) {
            home_floor_start((uint8_t)(m + 1u));
        } else {
            home_done();
        }
    } else if (mo->pos - h->start[m] > home_limit(m)) {
        home_fail(m, "winding did not raise the contact angle (tendon loose? sensor on the wrong end?)");
    }
}

void app_start_calibration(void)
{
    cal_t *c = &g_app.cal;
    *c = (cal_t){0};
    c->start_ms = c->phase_ms = g_app.now_ms;
    g_app.state = APP_STATE_UNKNOWN;
    if (!hbridge_enabled()) {
        hbridge_enable();
    }
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        g_app.beh[m].phase = BEH_IDLE;
        g_app.beh[m].target = BEHAVIOUR_UNKNOWN;
        if (g_app.homed) {
            motor_goto(&g_app.motor[m], 0, g_app.now_ms); /* unwind to the slack end */
        } else {
            motor_off(&g_app.motor[m], false);
        }
    }
    c->phase = g_app.homed ? CAL_RELAX : CAL_HOME_WAIT;
    g_app.calibrated = false;
}

static void cal_sample(uint8_t m)
{
    cal_t *c = &g_app.cal;
    const estimator_t *e = &g_app.est[m];
    int ua, wa;
    float us, ws;
    estimator_axes(g_app.par.mech[m].sensor_axes, &ua, &us, &wa, &ws);
    const int16_t *mg = g_app.accel[m].sample_mg;
    c->sum_u[m] += us * (float)mg[ua];
    c->sum_w[m] += ws * (float)mg[wa];
    c->sum_n2[m] += e->n2;
    if (c->n[m] == 0u || e->raw_deg < c->min_deg[m]) {
        c->min_deg[m] = e->raw_deg;
    }
    if (c->n[m] == 0u || e->raw_deg > c->max_deg[m]) {
        c->max_deg[m] = e->raw_deg;
    }
    c->n[m]++;
}

static void cal_finish(void)
{
    cal_t *c = &g_app.cal;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        float spread = c->max_deg[m] - c->min_deg[m];
        if (c->n[m] < APP_CAL_MIN_SAMPLES || spread > APP_CAL_MAX_SPREAD_DEG) {
            app_log(LOG_LEVEL_ERROR, "calibration failed: mech %u: %u samples, spread %d cdeg",
                    (uint32_t)(m + 1u), (uint32_t)c->n[m], (int32_t)(spread * 100.0f));
            cal_end(RESULT_SENSOR_FAULT);
            return;
        }
    }
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        estimator_set_rest(&g_app.est[m], estimator_angle_deg(c->sum_u[m], c->sum_w[m]),
                           c->sum_n2[m] / (float)c->n[m]);
    }
    g_app.calibrated = true;
    app_log(LOG_LEVEL_INFO, "calibrated: rest %d %d cdeg", (int32_t)(g_app.est[0].rest_deg * 100.0f),
            (int32_t)(g_app.est[1].rest_deg * 100.0f));
    cal_end(RESULT_OK);
}

static void cal_tick(void)
{
    cal_t *c = &g_app.cal;
    uint32_t in_phase = g_app.now_ms - c->phase_ms;
    if (c->phase == CAL_HOME_WAIT) {
        if (sensors_primed()) {
            home_unwind_start();
        } else if (in_phase >= APP_CAL_WAIT_MS) {
            app_log(LOG_LEVEL_ERROR, "homing failed: a sensor delivers no samples");
            cal_end(RESULT_SENSOR_FAULT);
        }
    } else if (c->phase == CAL_HOME_UNWIND) {
        home_unwind_tick();
    } else if (c->phase == CAL_HOME_FLOOR) {
        home_floor_tick(in_phase);
    } else if (c->phase == CAL_HOME_TAKEUP) {
        home_takeup_tick();
    } else if (c->phase == CAL_RELAX) {
        bool all_home = true;
        uint32_t limit = 0;
        for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
            all_home = all_home && motor_at(&g_app.motor[m], 0);
            uint32_t t = g_app.par.mech[m].beh.timeout_ms;
            limit = t > limit ? t : limit;
        }
        if (all_home || in_phase >= limit) {
            for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
                motor_off(&g_app.motor[m], true);
            }
            c->phase = CAL_SETTLE;
            c->phase_ms = g_app.now_ms;
        }
    } else if (c->phase == CAL_SETTLE && in_phase >= APP_CAL_SETTLE_MS &&
               (sensors_primed() || in_phase >= APP_CAL_SETTLE_MS + APP_CAL_WAIT_MS)) {
        /* a sensor still starting (CALIBRATE right after boot) is waited for, bounded;
         * one that never delivers fails below with too few samples */
        for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
            motor_zero(&g_app.motor[m]);
        }
        c->phase = CAL_AVERAGE;
        c->phase_ms = g_app.now_ms;
    } else if (c->phase == CAL_AVERAGE && in_phase >= APP_CAL_AVERAGE_MS) {
        cal_finish();
    }
}

/* ------------------------------------------------------------------ faults */

static uint8_t result_for(uint32_t bits)
{
    if (bits & (1u << FAULT_BIT_ESTOP)) {
        return RESULT_STOPPED;
    }
    if (bits & (1u << FAULT_BIT_LINK_WATCHDOG)) {
        return RESULT_WATCHDOG;
    }
    if (bits & (1u << FAULT_BIT_TRANSITION_TIMEOUT)) {
        return RESULT_TIMEOUT;
    }
    if (bits & (1u << FAULT_BIT_RUNAWAY)) {
        return RESULT_RUNAWAY;
    }
    if (bits & (1u << FAULT_BIT_STALL)) {
        return RESULT_STALL;
    }
    if (bits & (1u << FAULT_BIT_SENSOR)) {
        return RESULT_SENSOR_FAULT;
    }
    return RESULT_STOPPED;
}

static void stop_all_motors(bool standby)
{
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        behaviour_idle(&g_app.beh[m], &g_app.motor[m], false);
    }
    if (standby) {
        hbridge_standby();
    }
}

void app_fault_raise(uint32_t bits, uint8_t mech, const char *why)
{
    uint32_t raised = bits & ~g_app.faults;
    if ((bits & (1u << FAULT_BIT_SENSOR)) && mech >= 1u && mech <= APP_MECHANISMS) {
        /* one sensor bit, several sensors: each mechanism's fault is reported */
        uint8_t bit = (uint8_t)(1u << (mech - 1u));
        if (!(g_app.sensor_reported & bit)) {
            raised |= 1u << FAULT_BIT_SENSOR;
            g_app.sensor_reported |= bit;
        }
    }
    g_app.faults |= bits;
    g_app.fault_mech = mech;
    stop_all_motors((bits & (1u << FAULT_BIT_ESTOP)) != 0u);
    uint8_t result = result_for(bits);
    if (raised != 0u) {
        app_log(LOG_LEVEL_ERROR, "fault 0x%x mech %u: %s", raised, (uint32_t)mech, why);
        send_fault_event(raised, mech);
    }
    transition_end(result);
    gait_end(result);
    cal_end(result);
    jog_end(result);
}

void app_estop(void)
{
    app_fault_raise(1u << FAULT_BIT_ESTOP, 0, "ESTOP");
}

static void send_fault_event(uint32_t raised, uint8_t mech)
{
    msg_fault_t msg = {0};
    msg.faults = g_app.faults;
    msg.raised = raised;
    msg.mech = mech;
    msg.t_ms = g_app.now_ms;
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_fault_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_event(&g_app.link, MSG_FAULT, payload, (size_t)n);
    }
}

static void raise_sensor_fault(uint8_t m)
{
    char why[48];
    const lis3dh_t *s = &g_app.accel[m];
    if (s->fault == LIS3DH_FAULT_WHO_AM_I) {
        link_format(why, sizeof(why), "LIS3DH 0x%x: WHO_AM_I 0x%x, expected 0x33", (uint32_t)s->addr,
                    (uint32_t)s->who_am_i);
    } else if (s->fault != LIS3DH_FAULT_NONE) {
        link_format(why, sizeof(why), "LIS3DH 0x%x: %s", (uint32_t)s->addr, lis3dh_fault_name(s->fault));
    } else {
        link_format(why, sizeof(why), "LIS3DH 0x%x: implausible data (|a| far from 1 g)", (uint32_t)s->addr);
    }
    app_fault_raise(1u << FAULT_BIT_SENSOR, (uint8_t)(m + 1u), why);
}

void app_clear_faults(void)
{
    uint32_t was = g_app.faults;
    g_app.faults = 0;
    g_app.sensor_reported = 0;
    hbridge_enable();
    if (was != 0u) {
        app_log(LOG_LEVEL_INFO, "faults 0x%x cleared", was);
    }
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (g_app.sensor_bad[m]) {
            raise_sensor_fault(m); /* the cause persists */
        }
    }
}

/* ------------------------------------------------------------------ tick parts */

static void rx_poll(void)
{
    uint8_t buf[64];
    frame_t f;
    for (size_t total = 0; total < APP_RX_BUDGET;) {
        size_t n = hal_uart_read(buf, sizeof(buf));
        if (n == 0u) {
            return;
        }
        total += n;
        for (size_t i = 0; i < n; i++) {
            if (!frame_decoder_feed(&g_app.dec, buf[i], &f)) {
                continue;
            }
            g_app.last_rx_ms = g_app.now_ms;
            g_app.link_seen = true;
            if (g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG)) {
                g_app.faults &= ~(1u << FAULT_BIT_LINK_WATCHDOG);
                app_log(LOG_LEVEL_INFO, "link back");
            }
            dispatch_frame(&f);
        }
    }
}

static void sensors_tick(void)
{
    lis3dh_bus_step(&g_app.bus, g_app.now_ms);
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        int16_t mg[3];
        if (lis3dh_take_sample(&g_app.accel[m], mg)) {
            if (estimator_update(&g_app.est[m], mg, g_app.par.mech[m].sensor_axes) &&
                g_app.cal.phase == CAL_AVERAGE) {
                cal_sample(m);
            }
        }
        bool bad = g_app.accel[m].fault != LIS3DH_FAULT_NONE || estimator_faulty(&g_app.est[m]);
        if (bad && !g_app.sensor_bad[m]) {
            g_app.sensor_bad[m] = true;
            raise_sensor_fault(m);
        } else if (!bad && g_app.sensor_bad[m]) {
            g_app.sensor_bad[m] = false;
            g_app.sensor_reported &= (uint8_t)~(1u << m); /* a new failure is reported again */
            app_log(LOG_LEVEL_INFO, "LIS3DH 0x%x ok again", (uint32_t)g_app.accel[m].addr);
        }
    }
}

static void link_watchdog_tick(void)
{
    uint32_t limit = g_app.par.watchdog_ms;
    if (g_app.link_seen && !(g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG)) &&
        g_app.now_ms - g_app.last_rx_ms >= limit) {
        app_fault_raise(1u << FAULT_BIT_LINK_WATCHDOG, 0, "link watchdog: no frame from the host");
    }
}

static void motion_tick(void)
{
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (g_app.cal.phase != CAL_NONE) {
            break;
        }
        behaviour_step(&g_app.beh[m], &g_app.motor[m], &g_app.par.mech[m].beh, estimator_psi(&g_app.est[m]),
                       g_app.now_ms);
        if (g_app.beh[m].lost) {
            g_app.beh[m].lost = false;
            app_log(LOG_LEVEL_WARNING, "mech %u: hold correction reached the travel end", (uint32_t)(m + 1u));
        }
    }
    if (g_app.cal.phase != CAL_NONE) {
        cal_tick();
    }
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        motor_step(&g_app.motor[m], &g_app.par.mech[m].motor, g_app.now_ms);
        if (g_app.motor[m].runaway) {
            app_fault_raise(1u << FAULT_BIT_RUNAWAY, (uint8_t)(m + 1u),
                            "runaway: the tendon moved against the duty or out of its stroke "
                            "(encoder_sign, motor_polarity)");
        } else if (g_app.motor[m].stalled) {
            app_fault_raise(1u << FAULT_BIT_STALL, (uint8_t)(m + 1u), "stall: duty without encoder progress");
        }
    }
    jog_tick();
    transition_tick();
    gait_tick();
}

static void telemetry_tick(void)
{
    uint32_t rate = g_app.par.telemetry_rate;
    if (rate == 0u) {
        g_app.telem_acc = 0;
        return;
    }
    g_app.telem_acc += rate;
    if (g_app.telem_acc < 1000u) {
        return;
    }
    g_app.telem_acc -= 1000u;
    msg_telemetry_t msg = {0};
    msg.t_us = (uint32_t)hal_micros();
    msg.stream_seq = g_app.stream_seq++;
    msg.state = g_app.state;
    msg.mech_count = APP_MECHANISMS;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        telemetry_mech_t *t = &msg.mech[m];
        const behaviour_t *b = &g_app.beh[m];
        int16_t cur = hal_motor_current_ma(m);
        t->psi_cdeg = app_psi_cdeg(m);
        t->behaviour = b->measured;
        t->target = b->phase == BEH_IDLE ? BEHAVIOUR_UNKNOWN : b->target;
        t->duty_permille = g_app.motor[m].duty;
        t->encoder = g_app.motor[m].pos;
        t->current_ma = cur == INT16_MIN ? 0 : cur;
    }
    uint8_t payload[MANDUCA_MAX_PAYLOAD];
    int n = msg_telemetry_encode(&msg, payload, sizeof(payload));
    if (n >= 0) {
        link_send_now_or_skip(&g_app.link, MSG_TELEMETRY, payload, (size_t)n);
    }
}

/* ------------------------------------------------------------------ entry points */

static void report_boot(void)
{
    uint32_t cause = hal_reset_cause();
    uint32_t info = g_app.faults;
    if (cause & HAL_RESET_WATCHDOG) {
        info |= 1u << FAULT_BIT_RESET_WATCHDOG;
    }
    if (cause & HAL_RESET_BROWNOUT) {
        info |= 1u << FAULT_BIT_BROWNOUT;
    }
    app_log(LOG_LEVEL_INFO, "manduca fw %u.%u.%u %s on %s, reset cause 0x%x", (uint32_t)APP_FW_MAJOR,
            (uint32_t)APP_FW_MINOR, (uint32_t)APP_FW_PATCH, MANDUCA_GIT_SHA, hal_board_name(), cause);
    if (info & (1u << FAULT_BIT_CONFIG_DEFAULTED)) {
        app_log(LOG_LEVEL_WARNING, "stored configuration missing or bad: defaults in use");
    }
    if (info != 0u) {
        g_app.faults = 0;
        app_fault_raise(info, 0, "reported at boot");
    }
}

void app_init(void)
{
    memset(&g_app, 0, sizeof(g_app));
    g_app.now_ms = hal_millis();
    g_app.state = APP_STATE_UNKNOWN;
    g_app.tr.gait_step = APP_GAIT_STEP_NONE;
    g_app.capabilities = hal_capabilities();
    frame_decoder_init(&g_app.dec);
    link_init(&g_app.link);
    if (!config_load(&g_app.cfg)) {
        g_app.faults |= 1u << FAULT_BIT_CONFIG_DEFAULTED;
    }
    app_params_refresh();
    hbridge_init();
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        motor_init(&g_app.motor[m], m, g_app.now_ms);
        behaviour_init(&g_app.beh[m]);
        estimator_reset(&g_app.est[m]);
        lis3dh_init(&g_app.accel[m], (uint8_t)(LIS3DH_ADDR_SA0_LOW + m), g_app.now_ms);
    }
    lis3dh_bus_init(&g_app.bus, g_app.accel, APP_MECHANISMS);
    report_boot();
    hal_watchdog_kick();
}

void app_tick(void)
{
    g_app.now_ms = hal_millis();
    rx_poll();
    sensors_tick();
    link_watchdog_tick();
    motion_tick();
    telemetry_tick();
    link_drain(&g_app.link);
    hal_watchdog_kick();
}

uint8_t app_check_param(uint8_t param, uint8_t mech, float value, uint8_t *field)
{
    uint8_t err = config_check(param, mech, value, APP_MECHANISMS, field);
    if (err != 0u) {
        return err;
    }
    if ((param == CFG_ENCODER_SIGN || param == CFG_MOTOR_POLARITY) && value == 0.0f) {
        *field = 2; /* a sign: -1 or +1 */
        return ERR_OUT_OF_RANGE;
    }
    if (param == CFG_HAS_ENCODER && value >= 0.5f && !(g_app.capabilities & (1u << CAPABILITY_ENCODERS))) {
        *field = 2;
        return ERR_NOT_SUPPORTED;
    }
    if (app_moving()) {
        *field = MSG_FIELD_NONE;
        return ERR_BUSY;
    }
    return 0;
}

void app_apply_param(uint8_t param, uint8_t mech, float value)
{
    uint8_t m = config_is_mech(param) ? (uint8_t)(mech - 1u) : 0u;
    float old = config_get(&g_app.cfg, param, m);
    config_set(&g_app.cfg, param, m, value);
    app_params_refresh();
    if (old == value || !config_is_mech(param)) {
        return;
    }
    if (param == CFG_SENSOR_AXES) { /* the rest angle was measured in the old axes */
        estimator_reset(&g_app.est[m]);
        g_app.calibrated = false;
    } else if (param == CFG_ENCODER_SIGN) { /* the position counted the other way: unknown now */
        g_app.calibrated = false;
        g_app.homed = false;
        for (uint8_t k = 0; k < APP_MECHANISMS; k++) {
            motor_window(&g_app.motor[k], false);
        }
    } else if (param == CFG_MECH_TYPE) {
        g_app.beh[m].measured = BEHAVIOUR_UNKNOWN;
    } else if (param == CFG_HAS_ENCODER) {
        g_app.motor[m].est = (float)g_app.motor[m].pos;
    } else if (param == CFG_TENDON_TRAVEL) {
        int32_t travel = g_app.par.mech[m].beh.travel;
        motor_t *mo = &g_app.motor[m];
        if (mo->mode == MOTOR_POSITION && mo->target > travel) {
            motor_goto(mo, travel, g_app.now_ms); /* a hold never stays beyond the new stroke */
        }
    }
}

bool app_set_param(uint8_t param, uint8_t mech, float value)
{
    uint8_t field;
    if (app_check_param(param, mech, value, &field) != 0u) {
        return false;
    }
    app_apply_param(param, mech, value);
    return true;
}
