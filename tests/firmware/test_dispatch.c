/*
 * test_dispatch.c - HELLO/INFO, every NACK code, dispatcher ranges, dedup,
 * configuration CRC fallback, STATUS counters.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app_internal.h"
#include "config.h"
#include "crc.h"
#include "frame.h"
#include "th.h"

void test_hello_info(void)
{
    fake_boot();
    fake_run(5);
    const cap_frame_t *f = th_hello();
    REQUIRE(f != NULL && f->msg_id == MSG_INFO);
    CHECK(f->flags & MANDUCA_FLAG_RESPONSE);
    msg_info_t i;
    REQUIRE(msg_info_decode(&i, f->payload, f->len) == 0);
    CHECK_EQ(i.proto_version, MANDUCA_PROTO_VERSION);
    CHECK_EQ(i.schema_hash, MANDUCA_SCHEMA_HASH);
    CHECK(strcmp(i.git_sha, "unittest") == 0);
    CHECK(strcmp(i.board, "unit-test") == 0);
    CHECK(strcmp(i.serial, "fake-0001") == 0);
    CHECK_EQ(i.behaviours, 2);
    CHECK_EQ(i.mech_type_count, 2);
    CHECK_EQ(i.mech_type[0], MECH_TYPE_VIRTUAL_GRIP);
    CHECK(i.capabilities & (1u << CAPABILITY_ENCODERS));
    CHECK(i.capabilities & (1u << CAPABILITY_GAIT_SEQUENCER));
    CHECK_EQ(i.device_us, (uint64_t)fake.ms * 1000u);
    /* boot LOG line and the config_defaulted FAULT (nothing stored yet) */
    CHECK(fake_count(MSG_LOG) >= 1u);
    const cap_frame_t *flt = fake_last(MSG_FAULT);
    REQUIRE(flt != NULL);
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_CONFIG_DEFAULTED));
}

void test_nack_bad_version(void)
{
    fake_boot();
    msg_hello_t h = {MANDUCA_PROTO_VERSION + 1, MANDUCA_SCHEMA_HASH};
    uint8_t p[16];
    int n = msg_hello_encode(&h, p, sizeof(p));
    const cap_frame_t *f = th_request(MSG_HELLO, p, (size_t)n, 5);
    CHECK(th_is_nack(f, ERR_BAD_VERSION, 0));
    CHECK_EQ(th_nack_of(f).request_id, MSG_HELLO);
    /* a frame header of another version: bad_version too */
    uint8_t raw[16] = {MANDUCA_PROTO_VERSION + 1, MSG_PING, 77, 0, 1, 2, 3, 4};
    uint16_t crc = crc16_ccitt_false(0xFFFF, raw, 8);
    raw[8] = (uint8_t)(crc & 0xFF);
    raw[9] = (uint8_t)(crc >> 8);
    uint8_t enc[32];
    size_t e = cobs_encode(raw, 10, enc, sizeof(enc));
    enc[e++] = 0;
    fake_send_raw(enc, e);
    fake_run(2);
    const cap_frame_t *g = fake_last(MSG_NACK);
    CHECK(th_is_nack(g, ERR_BAD_VERSION, 0xFF));
    CHECK_EQ(g ? g->seq : 0, 77);
}

void test_nack_unknown_message(void)
{
    fake_boot();
    CHECK(th_is_nack(th_request(0x7E, NULL, 0, 5), ERR_UNKNOWN_MESSAGE, 0xFF));
    CHECK(th_is_nack(th_request(MSG_INFO, NULL, 0, 5), ERR_UNKNOWN_MESSAGE, 0xFF)); /* d2h id */
    msg_status_t s = th_status();
    CHECK_EQ(s.rx_unknown, 2);
}

void test_status_reports_the_ports_i2c_recoveries(void)
{
    fake_boot();
    CHECK_EQ(th_status().i2c_recoveries, 0);
    fake.i2c_recoveries = 3;
    CHECK_EQ(th_status().i2c_recoveries, 3);
}

void test_nack_bad_length(void)
{
    fake_boot();
    uint8_t p[8] = {1, 2, 3, 4, 5};
    CHECK(th_is_nack(th_request(MSG_PING, p, 3, 5), ERR_BAD_LENGTH, 0xFF));
    CHECK(th_is_nack(th_request(MSG_PING, p, 5, 5), ERR_BAD_LENGTH, 0xFF));
    CHECK(th_is_nack(th_request(MSG_GET_STATUS, p, 1, 5), ERR_BAD_LENGTH, 0xFF));
    /* an array count over its max */
    uint8_t ss[6] = {5, 0, 0, 0, 0, 0};
    CHECK(th_is_nack(th_request(MSG_SET_STATE, ss, 6, 5), ERR_BAD_LENGTH, 0xFF));
    /* a count that promises more bytes than follow */
    uint8_t ss2[2] = {2, 1};
    CHECK(th_is_nack(th_request(MSG_SET_STATE, ss2, 2, 5), ERR_BAD_LENGTH, 0xFF));
    msg_status_t s = th_status();
    CHECK_EQ(s.rx_bad_length, 5);
    /* a good PING still works, and echoes its token */
    msg_ping_t ping = {0xDEADBEEF};
    int n = msg_ping_encode(&ping, p, sizeof(p));
    const cap_frame_t *f = th_request(MSG_PING, p, (size_t)n, 5);
    REQUIRE(f && f->msg_id == MSG_PONG);
    msg_pong_t pong;
    msg_pong_decode(&pong, f->payload, f->len);
    CHECK_EQ(pong.token, 0xDEADBEEF);
}

void test_config_ranges(void)
{
    fake_boot();
    /* defaults */
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 10.0f) < 1e-6f);
    CHECK(fabsf(th_get_config(CFG_WATCHDOG_MS, 0) - 500.0f) < 1e-6f);
    /* edges of the schema range are accepted, just outside is not */
    const cap_frame_t *f = th_set_config(CFG_PSI_STAR, 1, -45.0f);
    REQUIRE(f && f->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_set_config(CFG_PSI_STAR, 2, 60.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 1, 60.01f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 1, -45.01f), ERR_OUT_OF_RANGE, 2));
    CHECK_EQ(th_nack_of(th_set_config(CFG_PSI_STAR, 1, 100.0f)).detail, CFG_PSI_STAR);
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 1, NAN), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 1, INFINITY), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_MECH_TYPE, 1, 0.5f), ERR_OUT_OF_RANGE, 2)); /* enum: whole numbers */
    CHECK(th_is_nack(th_set_config(CFG_SENSOR_AXES, 1, 8.0f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_TELEMETRY_RATE, 0, 1001.0f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_set_config(CFG_TELEMETRY_RATE, 0, 1000.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_nack(th_set_config(CFG_STALL_MS, 0, 19.0f), ERR_OUT_OF_RANGE, 2));
    /* ms and Hz are whole numbers (the core uses them as integers): a fraction is
     * refused, not truncated behind the host's back */
    CHECK(th_is_nack(th_set_config(CFG_TELEMETRY_RATE, 0, 0.5f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_WATCHDOG_MS, 0, 50.7f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_TRANSITION_TIMEOUT, 1, 100.5f), ERR_OUT_OF_RANGE, 2));
    CHECK(fabsf(th_get_config(CFG_TELEMETRY_RATE, 0) - 1000.0f) < 1e-6f);
    CHECK(fabsf(th_get_config(CFG_WATCHDOG_MS, 0) - 500.0f) < 1e-6f);
    for (int s = 0; s < CFG_PARAM_COUNT; s++) { /* the schema marks every one */
        uint8_t id = cfg_params[s].id;
        bool whole = id == CFG_MECH_TYPE || id == CFG_PREFERRED_DIR || id == CFG_SENSOR_AXES ||
                     id == CFG_HAS_ENCODER || id == CFG_TRANSITION_TIMEOUT || id == CFG_OPEN_LOOP_MS ||
                     id == CFG_TELEMETRY_RATE || id == CFG_WATCHDOG_MS || id == CFG_STALL_MS ||
                     id == CFG_ENCODER_SIGN || id == CFG_MOTOR_POLARITY;
        CHECK_EQ(cfg_params[s].integer, whole);
    }
    /* mechanism field: a mech param needs 1..M, a global one 0 */
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 0, 5.0f), ERR_OUT_OF_RANGE, 1));
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 3, 5.0f), ERR_OUT_OF_RANGE, 1));   /* M = 2 */
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 5, 5.0f), ERR_OUT_OF_RANGE, 1));   /* schema max 4 */
    CHECK(th_is_nack(th_set_config(CFG_WATCHDOG_MS, 1, 600.0f), ERR_OUT_OF_RANGE, 1));
    /* values that were refused changed nothing */
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) + 45.0f) < 1e-6f);
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 2) - 60.0f) < 1e-6f);
    /* GET_CONFIG checks the same */
    msg_get_config_t g = {CFG_PSI_STAR, 0};
    uint8_t p[8];
    int n = msg_get_config_encode(&g, p, sizeof(p));
    CHECK(th_is_nack(th_request(MSG_GET_CONFIG, p, (size_t)n, 5), ERR_OUT_OF_RANGE, 1));
    /* RUN_GAIT dwell_ms over its schema max (10000): field index 2 */
    uint8_t st[1] = {0};
    CHECK(th_is_nack(th_run_gait(st, 1, 1, 10001), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_run_gait(st, 0, 1, 0), ERR_OUT_OF_RANGE, 0)); /* no states */
}

void test_nack_unknown_param(void)
{
    fake_boot();
    const cap_frame_t *f = th_set_config(77, 1, 1.0f);
    CHECK(th_is_nack(f, ERR_UNKNOWN_PARAM, 0));
    CHECK_EQ(th_nack_of(f).detail, 77);
    CHECK(th_get_config(20, 1) == -12345.0f);
    CHECK(th_is_nack(fake_last(MSG_NACK), ERR_UNKNOWN_PARAM, 0));
    CHECK(!app_set_param(77, 1, 1.0f));
}

void test_app_set_param(void)
{
    fake_boot();
    CHECK(app_set_param(CFG_PSI_STAR, 2, 20.0f));
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 2) - 20.0f) < 1e-6f);
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 10.0f) < 1e-6f);
    CHECK(app_set_param(CFG_MECH_TYPE, 1, 1.0f));
    CHECK(app_set_param(CFG_TELEMETRY_RATE, 0, 50.0f));
    CHECK(!app_set_param(CFG_PSI_STAR, 0, 20.0f));
    CHECK(!app_set_param(CFG_PSI_STAR, 1, 200.0f));
    CHECK(!app_set_param(CFG_TELEMETRY_RATE, 1, 50.0f));
    CHECK(!app_set_param(CFG_HAS_ENCODER, 1, 2.0f));
    const cap_frame_t *f = th_hello();
    msg_info_t i;
    REQUIRE(f && msg_info_decode(&i, f->payload, f->len) == 0);
    CHECK_EQ(i.mech_type[0], MECH_TYPE_DIRECTIONAL_FRICTION);
    CHECK_EQ(i.mech_type[1], MECH_TYPE_VIRTUAL_GRIP);
}

void test_nack_not_supported(void)
{
    fake_boot();
    fake.capabilities = 0; /* a board without encoder inputs */
    fake_reboot();
    CHECK(th_is_nack(th_set_config(CFG_HAS_ENCODER, 1, 1.0f), ERR_NOT_SUPPORTED, 2));
    CHECK(th_set_config(CFG_HAS_ENCODER, 1, 0.0f)->msg_id == MSG_CONFIG_VALUE);
}

void test_nack_not_calibrated(void)
{
    fake_boot();
    fake_run(20);
    CHECK(th_is_nack(th_set_state(1, 0), ERR_NOT_CALIBRATED, 0xFF));
    uint8_t st[2] = {2, 3};
    CHECK(th_is_nack(th_run_gait(st, 2, 1, 0), ERR_NOT_CALIBRATED, 0xFF));
    CHECK_EQ(th_status().motion_commands, 0);
    CHECK_EQ(fake_duty(0), 0);
}

void test_nack_bad_state(void)
{
    REQUIRE(th_boot_calibrated());
    msg_set_state_t m = {3, {1, 0, 1, 0}};
    uint8_t p[8];
    int n = msg_set_state_encode(&m, p, sizeof(p));
    const cap_frame_t *f = th_request(MSG_SET_STATE, p, (size_t)n, 5);
    CHECK(th_is_nack(f, ERR_BAD_STATE, 0));
    CHECK(th_is_nack(th_set_state(2, 0), ERR_BAD_STATE, 0));
    CHECK_EQ(th_nack_of(th_set_state(0, 2)).detail, 2); /* mechanism 2 */
    uint8_t st[3] = {0, 4, 1};
    f = th_run_gait(st, 3, 1, 0);
    CHECK(th_is_nack(f, ERR_BAD_STATE, 0));
    CHECK_EQ(th_nack_of(f).detail, 1); /* index of the bad state */
    CHECK_EQ(th_status().motion_commands, 0);
}

void test_nack_busy(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 1)));
    /* while the transition runs */
    CHECK(th_is_nack(th_set_state(0, 0), ERR_BUSY, 0xFF));
    uint8_t st[2] = {0, 3};
    CHECK(th_is_nack(th_run_gait(st, 2, 1, 0), ERR_BUSY, 0xFF));
    CHECK(th_is_nack(th_set_config(CFG_PSI_STAR, 1, 5.0f), ERR_BUSY, 0xFF));
    CHECK(th_is_nack(th_simple(MSG_SAVE_CONFIG), ERR_BUSY, 0xFF));
    CHECK(th_is_nack(th_simple(MSG_CALIBRATE), ERR_BUSY, 0xFF));
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 10.0f) < 1e-6f); /* reads are fine */
    CHECK_EQ(th_status().motion_commands, 1);
    CHECK(!app_set_param(CFG_PSI_STAR, 1, 5.0f));
}

void test_nack_fault_active_and_estop(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 0)));
    fake_run(20);
    CHECK(fake_duty(0) > 0);
    CHECK(th_is_ack(th_simple(MSG_ESTOP)));
    /* at once: bridge in standby, motors off, FAULT + TRANSITION_DONE stopped */
    CHECK(!fake.pin[HAL_PIN_BRIDGE_STBY]);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_duty(1), 0);
    const cap_frame_t *flt = fake_last(MSG_FAULT);
    REQUIRE(flt != NULL);
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_ESTOP));
    const cap_frame_t *td = fake_last(MSG_TRANSITION_DONE);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_STOPPED);
    const cap_frame_t *f = th_set_state(0, 0);
    CHECK(th_is_nack(f, ERR_FAULT_ACTIVE, 0xFF));
    CHECK(th_nack_of(f).detail & (1u << FAULT_BIT_ESTOP));
    CHECK(th_is_nack(th_simple(MSG_CALIBRATE), ERR_FAULT_ACTIVE, 0xFF));
    msg_status_t s = th_status();
    CHECK_EQ(s.mode, MODE_FAULT);
    /* latched: time does not clear it */
    th_run_fed(1000);
    CHECK(th_status().faults & (1u << FAULT_BIT_ESTOP));
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    s = th_status();
    CHECK_EQ(s.faults, 0);
    CHECK_EQ(s.mode, MODE_IDLE);
    CHECK(fake.pin[HAL_PIN_BRIDGE_STBY]);
    CHECK(th_is_ack(th_set_state(0, 0)));
}

void test_nack_calibration_failed(void)
{
    fake_boot();
    fake.accel[1].present = false;
    fake_reboot();
    fake_run(30);
    const cap_frame_t *f = th_simple(MSG_CALIBRATE);
    CHECK(th_is_nack(f, ERR_CALIBRATION_FAILED, 0xFF));
    CHECK_EQ(th_nack_of(f).detail, 2); /* mask: mechanism 2's sensor */
    /* and motion is refused because the sensor fault is active (fault before calibration) */
    CHECK(th_is_nack(th_set_state(1, 0), ERR_FAULT_ACTIVE, 0xFF));
    /* a noisy (moving) robot fails calibration with the result sensor_fault */
    fake.accel[1].present = true;
    fake_run(300);
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    fake.accel[0].noise_deg = 5.0;
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 2000);
    REQUIRE(d != NULL);
    msg_calibration_done_t c;
    msg_calibration_done_decode(&c, d->payload, d->len);
    CHECK_EQ(c.result, RESULT_SENSOR_FAULT);
    CHECK_EQ(th_status().calibrated, 0);
}

void test_nack_flash_error(void)
{
    fake_boot();
    fake.store_fail = true;
    CHECK(th_is_nack(th_simple(MSG_SAVE_CONFIG), ERR_FLASH_ERROR, 0xFF));
    fake.store_fail = false;
    CHECK(th_is_ack(th_simple(MSG_SAVE_CONFIG)));
    CHECK_EQ(th_status().faults & (1u << FAULT_BIT_CONFIG_DEFAULTED), 0); /* saved: no longer defaulted */
}

void test_calibrate_rest_angles(void)
{
    fake_boot();
    fake.motor[0].rest_deg = 3.0;
    fake.motor[1].rest_deg = -4.5;
    fake_run(20);
    th_hello();
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    CHECK_EQ(th_status().mode, MODE_CALIBRATING);
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 2000);
    REQUIRE(d != NULL);
    msg_calibration_done_t c;
    REQUIRE(msg_calibration_done_decode(&c, d->payload, d->len) == 0);
    CHECK_EQ(c.result, RESULT_OK);
    CHECK_EQ(c.rest_cdeg_count, 2);
    CHECK(abs(c.rest_cdeg[0] - 300) <= 5);
    CHECK(abs(c.rest_cdeg[1] + 450) <= 5);
    msg_status_t s = th_status();
    CHECK_EQ(s.calibrated, 1);
    CHECK_EQ(s.mode, MODE_IDLE);
    /* psi is relative to rest now */
    CHECK(abs(app_psi_cdeg(0)) <= 5 && abs(app_psi_cdeg(1)) <= 5);
}

void test_dedup(void)
{
    REQUIRE(th_boot_calibrated());
    msg_set_state_t m = {2, {1, 0, 0, 0}};
    uint8_t p[8];
    int n = msg_set_state_encode(&m, p, sizeof(p));
    uint8_t seq = th_next_seq();
    const cap_frame_t *a = th_request_seq(MSG_SET_STATE, seq, p, (size_t)n, 5);
    CHECK(th_is_ack(a));
    size_t acks = fake_count(MSG_ACK);
    const cap_frame_t *b = th_request_seq(MSG_SET_STATE, seq, p, (size_t)n, 5); /* the host retries */
    CHECK(th_is_ack(b)); /* the cached ACK, not "busy" */
    CHECK_EQ(fake_count(MSG_ACK), acks + 1);
    th_run_fed(1500);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), 1); /* executed once */
    msg_status_t s = th_status();
    CHECK_EQ(s.rx_duplicates, 1);
    CHECK_EQ(s.motion_commands, 1);
    /* a GET_STATUS repeated with the same seq gets the identical cached bytes */
    uint8_t sq = th_next_seq();
    const cap_frame_t *s1 = th_request_seq(MSG_GET_STATUS, sq, NULL, 0, 5);
    REQUIRE(s1 != NULL);
    cap_frame_t copy = *s1;
    fake_run(50);
    const cap_frame_t *s2 = th_request_seq(MSG_GET_STATUS, sq, NULL, 0, 5);
    REQUIRE(s2 != NULL);
    CHECK(s2->len == copy.len && memcmp(s2->payload, copy.payload, copy.len) == 0);
    /* same seq, another message: executed */
    const cap_frame_t *c = th_request_seq(MSG_STOP, sq, NULL, 0, 5);
    CHECK(th_is_ack(c));
    CHECK_EQ(th_status().rx_duplicates, 2);
    /* same message and seq, another payload: a new request, not a resend */
    uint8_t cs = th_next_seq();
    msg_set_config_t w = {CFG_STALL_MS, 0, 300.0f};
    n = msg_set_config_encode(&w, p, sizeof(p));
    const cap_frame_t *v1 = th_request_seq(MSG_SET_CONFIG, cs, p, (size_t)n, 5);
    REQUIRE(v1 != NULL && v1->msg_id == MSG_CONFIG_VALUE);
    w.value = 777.0f;
    n = msg_set_config_encode(&w, p, sizeof(p));
    const cap_frame_t *v2 = th_request_seq(MSG_SET_CONFIG, cs, p, (size_t)n, 5);
    REQUIRE(v2 != NULL && v2->msg_id == MSG_CONFIG_VALUE);
    msg_config_value_t cv;
    msg_config_value_decode(&cv, v2->payload, v2->len);
    CHECK(fabsf(cv.value - 777.0f) < 1e-6f);
    CHECK(fabsf(th_get_config(CFG_STALL_MS, 0) - 777.0f) < 1e-6f);
    CHECK_EQ(th_status().rx_duplicates, 2);
}

static void store_config_with_psi(float psi)
{
    fake_boot();
    th_set_config(CFG_PSI_STAR, 1, psi);
    th_is_ack(th_simple(MSG_SAVE_CONFIG));
}

void test_config_persist_and_crc_fallback(void)
{
    store_config_with_psi(20.0f);
    CHECK(fake.cfg_present);
    CHECK_EQ(fake.cfg_len, sizeof(config_t));
    fake_reboot();
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 20.0f) < 1e-6f);
    CHECK_EQ(th_status().faults & (1u << FAULT_BIT_CONFIG_DEFAULTED), 0);
    /* one flipped bit in a value: CRC fails, defaults, reported */
    fake.cfg[20] ^= 0x01;
    fake_reboot();
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 10.0f) < 1e-6f);
    msg_status_t s = th_status();
    CHECK(s.faults & (1u << FAULT_BIT_CONFIG_DEFAULTED));
    CHECK_EQ(s.mode, MODE_IDLE); /* informational: motion is not refused for it */
    const cap_frame_t *flt = fake_last(MSG_FAULT);
    REQUIRE(flt != NULL);
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_CONFIG_DEFAULTED));
    /* a record with a good CRC but an older version: defaults too */
    store_config_with_psi(20.0f);
    config_t c;
    memcpy(&c, fake.cfg, sizeof(c));
    c.version = CONFIG_VERSION + 1;
    c.crc = config_crc(&c);
    memcpy(fake.cfg, &c, sizeof(c));
    fake_reboot();
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 10.0f) < 1e-6f);
    /* a good CRC around an out-of-range value: defaults (never trust it) */
    store_config_with_psi(20.0f);
    memcpy(&c, fake.cfg, sizeof(c));
    c.value[0][cfg_param_find(CFG_PSI_STAR) - cfg_params] = 500.0f;
    c.crc = config_crc(&c);
    memcpy(fake.cfg, &c, sizeof(c));
    fake_reboot();
    CHECK(fabsf(th_get_config(CFG_PSI_STAR, 1) - 10.0f) < 1e-6f);
    /* a short record (another firmware's size) */
    fake.cfg_len = 10;
    fake_reboot();
    CHECK(th_status().faults & (1u << FAULT_BIT_CONFIG_DEFAULTED));
    /* CLEAR_FAULT clears the informational bit */
    th_simple(MSG_CLEAR_FAULT);
    CHECK_EQ(th_status().faults, 0);
}

void test_status_counters(void)
{
    fake_boot();
    th_hello();
    uint8_t junk[6] = {0x05, 0x01, 0x02, 0x03, 0x04, 0x00}; /* COBS ok, CRC wrong */
    fake_send_raw(junk, sizeof(junk));
    uint8_t bad_cobs[4] = {0x09, 0x01, 0x02, 0x00};
    fake_send_raw(bad_cobs, sizeof(bad_cobs));
    uint8_t big[300];
    memset(big, 0x11, sizeof(big));
    fake_send_raw(big, sizeof(big));
    uint8_t z = 0;
    fake_send_raw(&z, 1);
    fake_run(3);
    msg_status_t s = th_status();
    CHECK_EQ(s.rx_crc_errors, 1);
    CHECK_EQ(s.rx_cobs_errors, 1);
    CHECK_EQ(s.rx_oversize, 1);
    CHECK_EQ(s.rx_frames, 2); /* HELLO + GET_STATUS */
    CHECK(s.tx_frames >= 3u);
    CHECK_EQ(s.tx_overflow, 0);
    CHECK_EQ(s.state, 0xFF);
    CHECK_EQ(s.target, 0xFF);
}

void test_reset_cause_reported(void)
{
    fake_boot();
    fake.reset_cause = HAL_RESET_WATCHDOG;
    fake_reboot();
    const cap_frame_t *flt = fake_last(MSG_FAULT);
    REQUIRE(flt != NULL);
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_RESET_WATCHDOG));
    fake.reset_cause = HAL_RESET_BROWNOUT;
    fake_reboot();
    flt = fake_last(MSG_FAULT);
    REQUIRE(flt != NULL);
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_BROWNOUT));
    /* the hardware watchdog is kicked every tick */
    uint32_t k = fake.kicks;
    fake_run(100);
    CHECK_EQ(fake.kicks - k, 100);
}

void test_init_resets_all_state(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 1)));
    fake_run(30);
    fake_reboot(); /* app_init again: a simulated reset */
    msg_status_t s = th_status();
    CHECK_EQ(s.calibrated, 0);
    CHECK_EQ(s.mode, MODE_IDLE);
    CHECK_EQ(s.motion_commands, 0);
    CHECK_EQ(s.rx_frames, 1);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_duty(1), 0);
}

void test_heartbeat_no_reply_feeds_watchdog(void)
{
    fake_boot();
    th_hello();
    size_t before = fake_count(MSG_ACK) + fake_count(MSG_NACK);
    for (int i = 0; i < 20; i++) { /* 2 s of heartbeats only */
        fake_send(MSG_HEARTBEAT, th_next_seq(), NULL, 0);
        fake_run(100);
    }
    CHECK_EQ(fake_count(MSG_ACK) + fake_count(MSG_NACK), before);
    CHECK_EQ(g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG), 0);
    /* a HEARTBEAT with a payload is still a bad length */
    uint8_t junk[1] = {1};
    CHECK(th_is_nack(th_request(MSG_HEARTBEAT, junk, 1, 5), ERR_BAD_LENGTH, 0xFF));
}

void test_dedup_repeats_a_nack(void)
{
    fake_boot();
    uint8_t seq = th_next_seq();
    msg_set_config_t m = {CFG_PSI_STAR, 1, 99.0f};
    uint8_t p[16];
    int n = msg_set_config_encode(&m, p, sizeof(p));
    CHECK(th_is_nack(th_request_seq(MSG_SET_CONFIG, seq, p, (size_t)n, 5), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_request_seq(MSG_SET_CONFIG, seq, p, (size_t)n, 5), ERR_OUT_OF_RANGE, 2));
    CHECK_EQ(th_status().rx_duplicates, 1);
    /* HELLO is never deduplicated: a new session gets a fresh INFO (device clock now) */
    msg_hello_t h = {MANDUCA_PROTO_VERSION, MANDUCA_SCHEMA_HASH};
    n = msg_hello_encode(&h, p, sizeof(p));
    const cap_frame_t *a = th_request_seq(MSG_HELLO, 9, p, (size_t)n, 5);
    REQUIRE(a && a->msg_id == MSG_INFO);
    msg_info_t i1, i2;
    msg_info_decode(&i1, a->payload, a->len);
    fake_run(100);
    a = th_request_seq(MSG_HELLO, 9, p, (size_t)n, 5);
    REQUIRE(a && a->msg_id == MSG_INFO);
    msg_info_decode(&i2, a->payload, a->len);
    CHECK(i2.device_us >= i1.device_us + 100000u);
}

void test_sensor_axes_change_needs_calibration(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_SENSOR_AXES, 1, 1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK_EQ(th_status().calibrated, 0);
    CHECK(th_is_nack(th_set_state(1, 0), ERR_NOT_CALIBRATED, 0xFF));
}

/* CALIBRATE right after boot (the LIS3DH are still being probed, no sample
 * yet): accepted; calibration waits for the sensors and calibrates */
void test_calibrate_right_after_boot(void)
{
    fake_boot();
    fake.motor[0].rest_deg = 3.0;
    fake.motor[1].rest_deg = -4.5;
    th_hello();
    CHECK(!g_app.accel[0].ready || !g_app.est[0].primed); /* really before the first sample */
    const cap_frame_t *a = th_simple(MSG_CALIBRATE);
    CHECK(th_is_ack(a));
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 2000);
    REQUIRE(d != NULL);
    msg_calibration_done_t c;
    REQUIRE(msg_calibration_done_decode(&c, d->payload, d->len) == 0);
    CHECK_EQ(c.result, RESULT_OK);
    CHECK(abs(c.rest_cdeg[0] - 300) <= 5);
    CHECK(abs(c.rest_cdeg[1] + 450) <= 5);
    CHECK_EQ(th_status().calibrated, 1);
    CHECK(abs(app_psi_cdeg(0)) <= 5 && abs(app_psi_cdeg(1)) <= 5);
    CHECK(th_is_ack(th_set_state(1, 0)));
}

/* ... but a sensor that is missing fails it: CALIBRATION_DONE sensor_fault
 * once the driver has given up on it (a NACK if it already had) */
void test_calibrate_right_after_boot_missing_sensor(void)
{
    fake_boot();
    fake.accel[1].present = false;
    fake_reboot();
    th_hello();
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 100);
    REQUIRE(d != NULL);
    msg_calibration_done_t c;
    msg_calibration_done_decode(&c, d->payload, d->len);
    CHECK_EQ(c.result, RESULT_SENSOR_FAULT);
    const cap_frame_t *flt = fake_last(MSG_FAULT);
    REQUIRE(flt != NULL);
    CHECK_EQ(th_fault(flt).mech, 2);
    CHECK_EQ(th_status().calibrated, 0);
    const cap_frame_t *f = th_simple(MSG_CALIBRATE);
    CHECK(th_is_nack(f, ERR_CALIBRATION_FAILED, 0xFF));
    CHECK_EQ(th_nack_of(f).detail, 2);
}

/* the per-mechanism parameters the tick uses are cached when the config changes */
static bool cache_matches_config(void)
{
    bool ok = true;
    for (uint8_t m = 0; m < 2; m++) {
        beh_params_t b = app_beh_params(m);
        motor_params_t mo = app_motor_params(m);
        const mech_params_t *c = &g_app.par.mech[m];
        ok = ok && c->beh.mech_type == b.mech_type && c->beh.preferred_dir == b.preferred_dir &&
             c->beh.psi_star == b.psi_star && c->beh.hysteresis == b.hysteresis && c->beh.travel == b.travel &&
             c->beh.timeout_ms == b.timeout_ms;
        ok = ok && c->motor.duty_limit == mo.duty_limit && c->motor.has_encoder == mo.has_encoder &&
             c->motor.open_loop_ms == mo.open_loop_ms && c->motor.travel == mo.travel &&
             c->motor.stall_ms == mo.stall_ms && c->motor.enc_sign == mo.enc_sign &&
             c->motor.polarity == mo.polarity;
        ok = ok && c->sensor_axes == (uint8_t)config_get(&g_app.cfg, CFG_SENSOR_AXES, m);
    }
    return ok && g_app.par.watchdog_ms == (uint32_t)config_get(&g_app.cfg, CFG_WATCHDOG_MS, 0) &&
           g_app.par.telemetry_rate == (uint32_t)config_get(&g_app.cfg, CFG_TELEMETRY_RATE, 0);
}

void test_cached_params_follow_the_config(void)
{
    fake_boot();
    CHECK(cache_matches_config());
    /* every parameter, every mechanism, through SET_CONFIG and app_set_param */
    for (int s = 0; s < CFG_PARAM_COUNT; s++) {
        const cfg_param_desc_t *d = &cfg_params[s];
        float v = d->min + 0.37f * (d->max - d->min);
        if (d->id == CFG_MECH_TYPE || d->id == CFG_PREFERRED_DIR || d->id == CFG_SENSOR_AXES ||
            d->id == CFG_HAS_ENCODER) {
            v = (float)(int)(d->max);
        } else if (d->id == CFG_ENCODER_SIGN || d->id == CFG_MOTOR_POLARITY) {
            v = d->min; /* -1: a sign, 0 is refused */
        } else if (d->integer) {
            v = (float)(int32_t)v; /* ms, Hz */
        }
        if (d->id == CFG_WATCHDOG_MS) {
            v = d->max; /* keep the link alive while the test talks */
        }
        for (uint8_t mech = d->global ? 0 : 1; mech <= (d->global ? 0 : 2); mech++) {
            const cap_frame_t *f = th_set_config(d->id, mech, v);
            CHECK(f != NULL && f->msg_id == MSG_CONFIG_VALUE);
            CHECK(cache_matches_config());
            CHECK(app_set_param(d->id, mech, d->def));
            CHECK(cache_matches_config());
            CHECK(app_set_param(d->id, mech, v));
        }
    }
    CHECK(cache_matches_config());
    /* a stored configuration is cached at boot */
    CHECK(th_is_ack(th_simple(MSG_SAVE_CONFIG)));
    fake_reboot();
    CHECK(cache_matches_config());
    CHECK_EQ(g_app.par.mech[1].beh.travel,
             (int32_t)(config_get(&g_app.cfg, CFG_TENDON_TRAVEL, 1) * (float)MOTOR_COUNTS_PER_MM));
    /* the tick reads the cache, not the record: a value written behind the
     * core's back (not through SET_CONFIG) does not reach the motors */
    REQUIRE(th_boot_calibrated());
    g_app.cfg.value[0][cfg_param_find(CFG_DUTY_LIMIT) - cfg_params] = 0.3f;
    CHECK(th_is_ack(th_set_state(1, 0)));
    int max_duty = 0;
    for (int i = 0; i < 150; i++) {
        th_run_fed(1);
        max_duty = fake_duty(0) > max_duty ? fake_duty(0) : max_duty;
    }
    CHECK(max_duty > 300);
}
