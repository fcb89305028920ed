/*
 * dispatch.c - the command dispatcher: one good frame from the host in, one
 * reply out (or none for HEARTBEAT), nothing half-done.
 *
 * Order of checks for every frame (the first that fails gives the NACK):
 *   1. a response/event frame from the host side is ignored;
 *   2. dedup: same msg_id and seq as the last request -> the cached reply is
 *      sent again, nothing runs (rx_duplicates). HELLO (starts a session) and
 *      HEARTBEAT (no reply) are idempotent and never deduplicated;
 *   3. header version != MANDUCA_PROTO_VERSION -> bad_version;
 *   4. unknown msg_id, or a device-to-host id -> unknown_message (rx_unknown);
 *   5. payload length outside the schema's -> bad_length (rx_bad_length);
 *   6. each field against its schema range (msg_*_check) -> out_of_range with
 *      the field index; then the command's own checks (below).
 * NACK.field is the index of the offending field in the request (0xFF none);
 * NACK.detail: the param id (config), the mechanism / state index, the
 * active fault bits (fault_active), the failed sensors' mask (calibration_failed).
 *
 * CALIBRATE: calibration_failed only for a sensor that has failed (driver fault:
 * NACK, timeout, WHO_AM_I, config, stale; or implausible data). Right after boot
 * the LIS3DH are still being probed and have no sample yet: that is not a failure;
 * the command is accepted and the calibration waits for the samples after its
 * settle time (at most APP_CAL_WAIT_MS more). A sensor that then turns out to be
 * missing ends it with CALIBRATION_DONE sensor_fault (and its FAULT event).
 * Not homed since the reset and a mechanism without an encoder: cannot_home
 * (the slack end cannot be found, app.c "Homing").
 *
 * JOG: mech over M -> out_of_range field 0; delta 0 -> out_of_range field 1;
 * busy / fault_active like SET_STATE; once homed, an end outside [0, tendon
 * travel] -> out_of_range field 1. Not calibrated is allowed (bring-up: the
 * selftest diagnoses a miswired robot before it can home).
 */
#include <string.h>

#include "app_internal.h"
#include "hal.h"
#include "hbridge.h"

typedef struct {
    uint8_t id, seq;
    uint16_t tag; /* link_request_tag of the payload (dedup) */
} req_t;

static void reply(const req_t *r, uint8_t msg_id, uint8_t flags, const uint8_t *payload, int n)
{
    if (n < 0) {
        n = 0;
    }
    link_reply(&g_app.link, r->id, r->seq, r->tag, msg_id, (uint8_t)(MANDUCA_FLAG_RESPONSE | flags), payload,
               (size_t)n);
}

static void nack(const req_t *r, uint8_t code, uint8_t field, uint16_t detail)
{
    msg_nack_t m = {code, r->id, field, detail};
    uint8_t p[16];
    reply(r, MSG_NACK, MANDUCA_FLAG_ERROR, p, msg_nack_encode(&m, p, sizeof(p)));
}

static void ack(const req_t *r)
{
    msg_ack_t m = {r->id};
    uint8_t p[4];
    reply(r, MSG_ACK, 0, p, msg_ack_encode(&m, p, sizeof(p)));
}

/* a payload that does not decode (count over max, short array) is a bad length */
static bool undecodable(const req_t *r, const frame_t *f, int rc)
{
    if (rc == 0) {
        return false;
    }
    g_app.dec.cnt.bad_length++;
    nack(r, ERR_BAD_LENGTH, MSG_FIELD_NONE, f->len);
    return true;
}

static void copy_str(char *dst, size_t cap, const char *src)
{
    size_t i = 0;
    for (; src != NULL && src[i] != '\0' && i + 1u < cap; i++) {
        dst[i] = src[i];
    }
    dst[i] = '\0';
}

/* ------------------------------------------------------------------ commands */

static void on_hello(const req_t *r, const frame_t *f)
{
    msg_hello_t h;
    if (undecodable(r, f, msg_hello_decode(&h, f->payload, f->len))) {
        return;
    }
    if (h.host_version != MANDUCA_PROTO_VERSION) {
        nack(r, ERR_BAD_VERSION, 0, h.host_version);
        return;
    }
    link_forget(&g_app.link);
    msg_info_t m;
    memset(&m, 0, sizeof(m));
    m.proto_version = MANDUCA_PROTO_VERSION;
    m.schema_hash = MANDUCA_SCHEMA_HASH;
    m.fw_major = APP_FW_MAJOR;
    m.fw_minor = APP_FW_MINOR;
    m.fw_patch = APP_FW_PATCH;
    copy_str(m.git_sha, sizeof(m.git_sha), MANDUCA_GIT_SHA);
    copy_str(m.board, sizeof(m.board), hal_board_name());
    hal_board_serial(m.serial, sizeof(m.serial));
    m.serial[sizeof(m.serial) - 1u] = '\0';
    m.device_us = hal_micros();
    m.behaviours = APP_BEHAVIOURS;
    m.mech_type_count = APP_MECHANISMS;
    for (uint8_t i = 0; i < APP_MECHANISMS; i++) {
        m.mech_type[i] = (uint8_t)config_get(&g_app.cfg, CFG_MECH_TYPE, i);
    }
    m.capabilities = g_app.capabilities | (1u << CAPABILITY_GAIT_SEQUENCER) | (1u << CAPABILITY_TELEMETRY_1KHZ);
    uint8_t p[MANDUCA_MAX_PAYLOAD];
    reply(r, MSG_INFO, 0, p, msg_info_encode(&m, p, sizeof(p)));
}

static void on_ping(const req_t *r, const frame_t *f)
{
    msg_ping_t in;
    if (undecodable(r, f, msg_ping_decode(&in, f->payload, f->len))) {
        return;
    }
    msg_pong_t m = {in.token, hal_micros()};
    uint8_t p[16];
    reply(r, MSG_PONG, 0, p, msg_pong_encode(&m, p, sizeof(p)));
}

static void on_get_status(const req_t *r)
{
    const frame_counters_t *c = &g_app.dec.cnt;
    msg_status_t m;
    memset(&m, 0, sizeof(m));
    m.mode = app_mode();
    m.state = g_app.state;
    m.target = g_app.tr.active ? g_app.tr.to_state : APP_STATE_UNKNOWN;
    m.faults = g_app.faults;
    m.calibrated = g_app.calibrated ? 1u : 0u;
    m.t_ms = g_app.now_ms;
    m.rx_frames = c->ok;
    m.rx_crc_errors = c->crc_errors;
    m.rx_cobs_errors = c->cobs_errors;
    m.rx_oversize = c->oversize;
    m.rx_unknown = c->unknown;
    m.rx_bad_length = c->bad_length;
    m.tx_frames = g_app.link.tx_frames;
    m.tx_overflow = g_app.link.tx_overflow;
    m.rx_duplicates = g_app.rx_duplicates;
    m.motion_commands = g_app.motion_commands;
    m.i2c_recoveries = hal_i2c_recoveries();
    uint8_t p[MANDUCA_MAX_PAYLOAD];
    reply(r, MSG_STATUS, 0, p, msg_status_encode(&m, p, sizeof(p)));
}

static void config_value(const req_t *r, uint8_t param, uint8_t mech)
{
    uint8_t m0 = config_is_mech(param) ? (uint8_t)(mech - 1u) : 0u;
    msg_config_value_t m = {param, mech, config_get(&g_app.cfg, param, m0)};
    uint8_t p[16];
    reply(r, MSG_CONFIG_VALUE, 0, p, msg_config_value_encode(&m, p, sizeof(p)));
}

static void on_get_config(const req_t *r, const frame_t *f)
{
    msg_get_config_t in;
    if (undecodable(r, f, msg_get_config_decode(&in, f->payload, f->len))) {
        return;
    }
    uint8_t field = msg_get_config_check(&in);
    if (field != MSG_FIELD_NONE) {
        nack(r, ERR_OUT_OF_RANGE, field, in.param);
        return;
    }
    const cfg_param_desc_t *d = cfg_param_find(in.param);
    uint8_t err = config_check(in.param, in.mech, d ? d->def : 0.0f, APP_MECHANISMS, &field);
    if (err != 0u) {
        nack(r, err, field, in.param);
        return;
    }
    config_value(r, in.param, in.mech);
}

static void on_set_config(const req_t *r, const frame_t *f)
{
    msg_set_config_t in;
    if (undecodable(r, f, msg_set_config_decode(&in, f->payload, f->len))) {
        return;
    }
    uint8_t field = msg_set_config_check(&in);
    if (field != MSG_FIELD_NONE) {
        nack(r, ERR_OUT_OF_RANGE, field, in.param);
        return;
    }
    uint8_t err = app_check_param(in.param, in.mech, in.value, &field);
    if (err != 0u) {
        nack(r, err, field, in.param);
        return;
    }
    app_apply_param(in.param, in.mech, in.value);
    config_value(r, in.param, in.mech);
}

static void on_save_config(const req_t *r)
{
    if (app_moving()) {
        nack(r, ERR_BUSY, MSG_FIELD_NONE, app_mode());
        return;
    }
    /* hal_config_store only runs with the motors stopped (on the board the flash
     * stalls the core and its control loop): the holds are braked for the store
     * and resume after it, stored or not */
    behaviour_t held[APP_MECHANISMS];
    int32_t hold_at[APP_MECHANISMS];
    bool driven[APP_MECHANISMS];
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        held[m] = g_app.beh[m];
        hold_at[m] = g_app.motor[m].target;
        driven[m] = g_app.motor[m].mode == MOTOR_POSITION;
        behaviour_idle(&g_app.beh[m], &g_app.motor[m], false);
    }
    bool saved = config_save(&g_app.cfg);
    /* the store may have stalled the core (a flash erase): the tick goes on at the
     * time after it, and the stall is not the host going silent */
    g_app.now_ms = hal_millis();
    g_app.last_rx_ms = g_app.now_ms;
    lis3dh_bus_resume(&g_app.bus, g_app.now_ms);
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (held[m].phase != BEH_IDLE && driven[m]) {
            g_app.beh[m] = held[m];
            motor_goto(&g_app.motor[m], hold_at[m], g_app.now_ms);
        }
    }
    if (!saved) {
        app_log(LOG_LEVEL_ERROR, "configuration store failed");
        nack(r, ERR_FLASH_ERROR, MSG_FIELD_NONE, 0);
        return;
    }
    g_app.faults &= ~(1u << FAULT_BIT_CONFIG_DEFAULTED);
    ack(r);
}

static bool motion_refused(const req_t *r)
{
    if (app_moving()) {
        nack(r, ERR_BUSY, MSG_FIELD_NONE, app_mode());
        return true;
    }
    if (g_app.faults & APP_BLOCKING_FAULTS) {
        nack(r, ERR_FAULT_ACTIVE, MSG_FIELD_NONE, (uint16_t)(g_app.faults & APP_BLOCKING_FAULTS));
        return true;
    }
    if (!g_app.calibrated) {
        nack(r, ERR_NOT_CALIBRATED, MSG_FIELD_NONE, 0);
        return true;
    }
    return false;
}

static void on_calibrate(const req_t *r)
{
    uint32_t blocking = g_app.faults & APP_BLOCKING_FAULTS;
    if (app_moving()) {
        nack(r, ERR_BUSY, MSG_FIELD_NONE, app_mode());
    } else if (blocking & ~(1u << FAULT_BIT_SENSOR)) {
        nack(r, ERR_FAULT_ACTIVE, MSG_FIELD_NONE, (uint16_t)blocking);
    } else if (app_sensor_fault_mask() != 0u) {
        /* a failed sensor; one still being probed after boot is waited for (cal_tick) */
        nack(r, ERR_CALIBRATION_FAILED, MSG_FIELD_NONE, app_sensor_fault_mask());
    } else if (blocking) {
        nack(r, ERR_FAULT_ACTIVE, MSG_FIELD_NONE, (uint16_t)blocking); /* latched: CLEAR_FAULT first */
    } else if (!app_can_home()) {
        nack(r, ERR_CANNOT_HOME, MSG_FIELD_NONE, 0);
    } else {
        ack(r);
        app_start_calibration();
    }
}

static void on_set_state(const req_t *r, const frame_t *f)
{
    msg_set_state_t in;
    if (undecodable(r, f, msg_set_state_decode(&in, f->payload, f->len))) {
        return;
    }
    uint8_t field = msg_set_state_check(&in);
    if (field != MSG_FIELD_NONE) {
        nack(r, ERR_OUT_OF_RANGE, field, 0);
        return;
    }
    if (in.behaviour_count != APP_MECHANISMS) {
        nack(r, ERR_BAD_STATE, 0, in.behaviour_count);
        return;
    }
    uint8_t state = 0;
    for (uint8_t m = 0; m < APP_MECHANISMS; m++) {
        if (in.behaviour[m] >= APP_BEHAVIOURS) {
            nack(r, ERR_BAD_STATE, 0, (uint16_t)(m + 1u));
            return;
        }
        state = (uint8_t)(state * APP_BEHAVIOURS + in.behaviour[m]);
    }
    if (motion_refused(r)) {
        return;
    }
    ack(r);
    g_app.motion_commands++;
    app_start_transition(state, APP_GAIT_STEP_NONE);
}

static void on_run_gait(const req_t *r, const frame_t *f)
{
    msg_run_gait_t in;
    if (undecodable(r, f, msg_run_gait_decode(&in, f->payload, f->len))) {
        return;
    }
    uint8_t field = msg_run_gait_check(&in);
    if (field != MSG_FIELD_NONE) {
        nack(r, ERR_OUT_OF_RANGE, field, 0);
        return;
    }
    if (in.states_count == 0u) {
        nack(r, ERR_OUT_OF_RANGE, 0, 0);
        return;
    }
    for (uint8_t i = 0; i < in.states_count; i++) {
        if (in.states[i] >= APP_STATES) {
            nack(r, ERR_BAD_STATE, 0, i);
            return;
        }
    }
    if (motion_refused(r)) {
        return;
    }
    ack(r);
    g_app.motion_commands++;
    app_start_gait(in.states, in.states_count, in.cycles, in.dwell_ms);
}

static void on_jog(const req_t *r, const frame_t *f)
{
    msg_jog_t in;
    if (undecodable(r, f, msg_jog_decode(&in, f->payload, f->len))) {
        return;
    }
    uint8_t field = msg_jog_check(&in);
    if (field == MSG_FIELD_NONE && in.mech > APP_MECHANISMS) {
        field = 0;
    } else if (field == MSG_FIELD_NONE && in.delta_um == 0) {
        field = 1;
    }
    if (field != MSG_FIELD_NONE) {
        nack(r, ERR_OUT_OF_RANGE, field, 0);
        return;
    }
    if (app_moving()) {
        nack(r, ERR_BUSY, MSG_FIELD_NONE, app_mode());
        return;
    }
    if (g_app.faults & APP_BLOCKING_FAULTS) {
        nack(r, ERR_FAULT_ACTIVE, MSG_FIELD_NONE, (uint16_t)(g_app.faults & APP_BLOCKING_FAULTS));
        return;
    }
    uint8_t m = (uint8_t)(in.mech - 1u);
    int32_t delta = (int32_t)in.delta_um * MOTOR_COUNTS_PER_MM / 1000;
    int32_t end = g_app.motor[m].pos + delta;
    bool outside = g_app.homed && (end < 0 || end > g_app.par.mech[m].motor.travel);
    if (delta == 0 || outside) {
        nack(r, ERR_OUT_OF_RANGE, 1, 0);
        return;
    }
    ack(r);
    app_start_jog(m, delta);
}

static void execute(const req_t *r, const frame_t *f)
{
    switch (f->msg_id) {
    case MSG_HELLO: on_hello(r, f); return;
    case MSG_PING: on_ping(r, f); return;
    case MSG_HEARTBEAT: return;
    case MSG_GET_STATUS: on_get_status(r); return;
    case MSG_GET_CONFIG: on_get_config(r, f); return;
    case MSG_SET_CONFIG: on_set_config(r, f); return;
    case MSG_SAVE_CONFIG: on_save_config(r); return;
    case MSG_CALIBRATE: on_calibrate(r); return;
    case MSG_SET_STATE: on_set_state(r, f); return;
    case MSG_RUN_GAIT: on_run_gait(r, f); return;
    case MSG_STOP: ack(r); app_stop(); return;
    case MSG_ESTOP: ack(r); app_estop(); return;
    case MSG_CLEAR_FAULT: ack(r); app_clear_faults(); return;
    case MSG_JOG: on_jog(r, f); return;
    default:
        g_app.dec.cnt.unknown++;
        nack(r, ERR_UNKNOWN_MESSAGE, MSG_FIELD_NONE, f->msg_id);
        return;
    }
}

void dispatch_frame(const frame_t *f)
{
    req_t r = {f->msg_id, f->seq, link_request_tag(f->payload, f->len)};
    if (f->flags & (MANDUCA_FLAG_RESPONSE | MANDUCA_FLAG_EVENT)) {
        return;
    }
    bool idempotent = f->msg_id == MSG_HELLO || f->msg_id == MSG_HEARTBEAT;
    if (!idempotent && link_resend_if_duplicate(&g_app.link, f->msg_id, f->seq, r.tag)) {
        g_app.rx_duplicates++;
        return;
    }
    if (f->version != MANDUCA_PROTO_VERSION) {
        nack(&r, ERR_BAD_VERSION, MSG_FIELD_NONE, f->version);
        return;
    }
    const msg_desc_t *d = msg_desc(f->msg_id);
    if (d == NULL || !d->h2d) {
        g_app.dec.cnt.unknown++;
        nack(&r, ERR_UNKNOWN_MESSAGE, MSG_FIELD_NONE, f->msg_id);
        return;
    }
    if (f->len < d->min_len || f->len > d->max_len) {
        g_app.dec.cnt.bad_length++;
        nack(&r, ERR_BAD_LENGTH, MSG_FIELD_NONE, f->len);
        return;
    }
    execute(&r, f);
}
