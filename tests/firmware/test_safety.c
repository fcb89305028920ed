/*
 * test_safety.c - runaway (reversed encoder, swapped motor leads, the position
 * window), stall at low duty, homing after a reset, JOG and the wiring config
 * parameters (encoder_sign, motor_polarity), through the fake HAL.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app_internal.h"
#include "th.h"

#define TRAVEL_COUNTS (14 * MOTOR_COUNTS_PER_MM) /* default tendon_travel 14 mm */

static const cap_frame_t *jog(uint8_t mech, int16_t delta_um)
{
    msg_jog_t j = {mech, delta_um};
    uint8_t p[8];
    int n = msg_jog_encode(&j, p, sizeof(p));
    return th_request(MSG_JOG, p, (size_t)n, 5);
}

static msg_jog_done_t jog_done(const cap_frame_t *f)
{
    msg_jog_done_t d;
    memset(&d, 0, sizeof(d));
    if (f != NULL) {
        (void)msg_jog_done_decode(&d, f->payload, f->len);
    }
    return d;
}

static uint8_t cal_result(const cap_frame_t *f)
{
    msg_calibration_done_t c;
    if (f == NULL || msg_calibration_done_decode(&c, f->payload, f->len) != 0) {
        return 0xFF;
    }
    return c.result;
}

/* Wiring fault on mechanism 1, then a stroke: runaway within 100 ms, motors off,
 * the tendon (the fake's physical count) never past travel + margin. */
static void check_runaway(void)
{
    CHECK(th_is_ack(th_set_state(1, 0)));
    uint32_t t0 = fake.ms;
    double most = 0.0;
    const cap_frame_t *flt = NULL;
    for (int i = 0; i < 1000 && flt == NULL; i++) {
        th_run_fed(1);
        most = fake.motor[0].enc > most ? fake.motor[0].enc : most;
        flt = fake_last(MSG_FAULT);
        if (flt != NULL && !(th_fault(flt).raised & (1u << FAULT_BIT_RUNAWAY))) {
            flt = NULL;
        }
    }
    REQUIRE(flt != NULL);
    msg_fault_t f = th_fault(flt);
    CHECK_EQ(f.mech, 1);
    CHECK(fake.ms - t0 <= 100u);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_duty(1), 0);
    th_run_fed(200);
    CHECK(fake.motor[0].enc < TRAVEL_COUNTS + MOTOR_RUNAWAY_MARGIN);
    CHECK(most < TRAVEL_COUNTS + MOTOR_RUNAWAY_MARGIN);
    const cap_frame_t *td = fake_last(MSG_TRANSITION_DONE);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_RUNAWAY);
    CHECK(th_status().faults & (1u << FAULT_BIT_RUNAWAY));
    CHECK(th_is_nack(th_set_state(1, 0), ERR_FAULT_ACTIVE, 0xFF)); /* latched */
}

void test_runaway_encoder_reversed(void)
{
    REQUIRE(th_boot_calibrated());
    fake.motor[0].enc_reversed = true;
    g_app.motor[0].enc_offset = -g_app.motor[0].enc_offset; /* the same position, read reversed */
    check_runaway();
}

void test_runaway_motor_reversed(void)
{
    REQUIRE(th_boot_calibrated());
    fake.motor[0].leads_swapped = true;
    check_runaway();
}

void test_runaway_position_window(void)
{
    fake_boot();
    motor_t mo;
    motor_params_t p = {.duty_limit = 900, .has_encoder = true, .open_loop_ms = 400, .travel = 1000,
                        .stall_ms = 250, .enc_sign = 1, .polarity = 1};
    motor_init(&mo, 0, fake.ms);
    motor_window(&mo, true);
    motor_goto(&mo, 1000 + MOTOR_RUNAWAY_MARGIN + 300, fake.ms); /* beyond the window */
    int i = 0;
    for (; i < 2000 && !mo.runaway; i++) {
        fake.ms++;
        fake.motor[0].enc += 20.0 * mo.duty / 1000.0;
        motor_step(&mo, &p, fake.ms);
    }
    CHECK(mo.runaway);
    CHECK(mo.pos > 1000 + MOTOR_RUNAWAY_MARGIN && mo.pos < 1000 + MOTOR_RUNAWAY_MARGIN + 40);
    /* braked (as the fault does), then driven back in from outside: not a runaway */
    motor_off(&mo, false);
    motor_goto(&mo, 500, fake.ms);
    for (i = 0; i < 300; i++) {
        fake.ms++;
        fake.motor[0].enc += 20.0 * mo.duty / 1000.0;
        motor_step(&mo, &p, fake.ms);
        CHECK(!mo.runaway);
    }
    CHECK(motor_at(&mo, 500));
    /* without a known zero the window is not checked */
    motor_window(&mo, false);
    motor_goto(&mo, 1000 + MOTOR_RUNAWAY_MARGIN + 100, fake.ms);
    for (i = 0; i < 300; i++) {
        fake.ms++;
        fake.motor[0].enc += 20.0 * mo.duty / 1000.0;
        motor_step(&mo, &p, fake.ms);
        CHECK(!mo.runaway);
    }
}

void test_stall_at_low_duty(void)
{
    REQUIRE(th_boot_calibrated());
    fake.motor[1].stalled = true;
    CHECK(th_is_ack(jog(2, 150))); /* 30 counts: the law's lowest duty, 15 % */
    uint32_t t0 = fake.ms;
    int most = 0;
    const cap_frame_t *flt = NULL;
    for (int i = 0; i < 1000 && flt == NULL; i++) {
        th_run_fed(1);
        most = abs(fake_duty(1)) > most ? abs(fake_duty(1)) : most;
        flt = fake_last(MSG_FAULT);
        if (flt != NULL && !(th_fault(flt).raised & (1u << FAULT_BIT_STALL))) {
            flt = NULL; /* the boot's config_defaulted */
        }
    }
    REQUIRE(flt != NULL);
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_STALL));
    CHECK_EQ(th_fault(flt).mech, 2);
    CHECK(fake.ms - t0 >= 250u && fake.ms - t0 <= 270u);
    CHECK(most > MOTOR_DEAD_BAND && most <= 200);
    CHECK_EQ(fake_duty(1), 0);
    CHECK_EQ(jog_done(fake_last(MSG_JOG_DONE)).result, RESULT_STALL);
}

/* mid-stroke reset: CALIBRATE homes; the new zero is the fake tendon's slack end */
void test_homing_after_reset_mid_stroke(void)
{
    REQUIRE(th_boot_calibrated());
    for (int m = 0; m < 2; m++) {
        fake.motor[m].counts_per_ms = 4.0; /* 20 mm/s at full duty: the emulator's pace */
    }
    CHECK(th_is_ack(th_set_state(1, 1)));
    th_run_fed(700); /* mid-stroke */
    CHECK(fake.motor[0].enc > 4 * MOTOR_COUNTS_PER_MM && fake.motor[1].enc > 4 * MOTOR_COUNTS_PER_MM);
    fake.reset_cause = HAL_RESET_BROWNOUT;
    fake_reboot();
    fake_run(20);
    CHECK(th_hello() != NULL);
    CHECK_EQ(th_status().calibrated, 0);
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 8000);
    REQUIRE(d != NULL);
    CHECK_EQ(cal_result(d), RESULT_OK);
    for (int m = 0; m < 2; m++) {
        double zero = fake.motor[m].enc - g_app.motor[m].pos; /* physical count of position 0 */
        CHECK(fabs(zero) <= 0.2 * MOTOR_COUNTS_PER_MM);
    }
    CHECK(g_app.homed);
    /* calibrated since the reset: the next CALIBRATE does not home again (fast) */
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    uint32_t t0 = fake.ms;
    REQUIRE(th_wait(MSG_CALIBRATION_DONE, 2000) != NULL);
    CHECK(fake.ms - t0 <= APP_CAL_SETTLE_MS + APP_CAL_AVERAGE_MS + 50u);
}

void test_homing_fails_when_the_angle_never_rises(void)
{
    fake_boot();
    fake.motor[0].deg_per_mm = 0.0; /* tendon not attached to the sensor's capsule */
    fake_run(20);
    CHECK(th_hello() != NULL);
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 8000);
    REQUIRE(d != NULL);
    CHECK_EQ(cal_result(d), RESULT_TRAVEL_LIMIT);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(th_status().calibrated, 0);
    bool logged = false;
    for (size_t i = 0; i < fake_nframes; i++) {
        logged = logged || (fake_frames[i].msg_id == MSG_LOG &&
                            strstr((const char *)fake_frames[i].payload + 6, "homing failed: mech 1") != NULL);
    }
    CHECK(logged);
    /* it never unwound or wound more than the bound */
    CHECK(fabs(fake.motor[0].enc) <= TRAVEL_COUNTS + APP_HOME_PLATEAU + APP_HOME_EXTRA + 40);
}

void test_nack_cannot_home(void)
{
    fake_boot();
    fake_run(20);
    CHECK(th_set_config(CFG_HAS_ENCODER, 2, 0.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_nack(th_simple(MSG_CALIBRATE), ERR_CANNOT_HOME, 0xFF));
    CHECK_EQ(fake_duty(0), 0);
    /* homed before the encoder was switched off: CALIBRATE is allowed */
    CHECK(th_set_config(CFG_HAS_ENCODER, 2, 1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    CHECK_EQ(cal_result(th_wait(MSG_CALIBRATION_DONE, 3000)), RESULT_OK);
    CHECK(th_set_config(CFG_HAS_ENCODER, 2, 0.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
}

void test_jog(void)
{
    fake_boot();
    fake_run(20);
    CHECK(th_hello() != NULL);
    /* before CALIBRATE (bring-up): allowed, no stroke check */
    CHECK(th_is_ack(jog(1, 2000)));
    const cap_frame_t *d = th_wait(MSG_JOG_DONE, 2000);
    REQUIRE(d != NULL);
    msg_jog_done_t j = jog_done(d);
    CHECK_EQ(j.mech, 1);
    CHECK_EQ(j.result, RESULT_OK);
    CHECK(abs(j.moved - 400) <= MOTOR_POS_TOL);
    CHECK(j.psi_end_cdeg - j.psi_start_cdeg > 300); /* 2 deg/mm x 2 mm, filtered */
    CHECK_EQ(fake_duty(0), 0);
    CHECK(th_is_ack(jog(1, -2000)));
    CHECK_EQ(jog_done(th_wait(MSG_JOG_DONE, 2000)).result, RESULT_OK);
    /* bad arguments */
    CHECK(th_is_nack(jog(3, 1000), ERR_OUT_OF_RANGE, 0));       /* M = 2 */
    CHECK(th_is_nack(jog(5, 1000), ERR_OUT_OF_RANGE, 0));       /* schema max 4 */
    CHECK(th_is_nack(jog(1, 0), ERR_OUT_OF_RANGE, 1));
    CHECK(th_is_nack(jog(1, 10001), ERR_OUT_OF_RANGE, 1));
    CHECK(th_is_nack(jog(1, -10001), ERR_OUT_OF_RANGE, 1));
    /* busy while one runs */
    CHECK(th_is_ack(jog(2, 3000)));
    CHECK(th_is_nack(jog(1, 1000), ERR_BUSY, 0xFF));
    CHECK_EQ(th_status().mode, MODE_JOG);
    REQUIRE(th_wait(MSG_JOG_DONE, 2000) != NULL);
    /* once homed the end must lie in [0, travel] */
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    REQUIRE(th_wait(MSG_CALIBRATION_DONE, 5000) != NULL);
    CHECK(th_is_nack(jog(1, -500), ERR_OUT_OF_RANGE, 1));
    CHECK(th_is_ack(jog(1, 500)));
    REQUIRE(th_wait(MSG_JOG_DONE, 2000) != NULL);
    /* STOP ends it at once */
    CHECK(th_is_ack(jog(1, 5000)));
    th_run_fed(20);
    CHECK(th_is_ack(th_simple(MSG_STOP)));
    CHECK_EQ(jog_done(fake_last(MSG_JOG_DONE)).result, RESULT_STOPPED);
    CHECK_EQ(fake_duty(0), 0);
    /* a fault refuses it */
    CHECK(th_is_ack(th_simple(MSG_ESTOP)));
    CHECK(th_is_nack(jog(1, 500), ERR_FAULT_ACTIVE, 0xFF));
}

void test_wiring_config_params(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_nack(th_set_config(CFG_ENCODER_SIGN, 1, 0.0f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_MOTOR_POLARITY, 1, 0.0f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_ENCODER_SIGN, 1, 0.5f), ERR_OUT_OF_RANGE, 2));
    CHECK(th_is_nack(th_set_config(CFG_MOTOR_POLARITY, 2, -2.0f), ERR_OUT_OF_RANGE, 2));
    /* swapped leads, fixed by motor_polarity = -1: the stroke works (no re-calibration) */
    fake.motor[0].leads_swapped = true;
    CHECK(th_set_config(CFG_MOTOR_POLARITY, 1, -1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK_EQ(th_status().calibrated, 1);
    double enc0 = fake.motor[0].enc;
    CHECK(th_is_ack(th_set_state(1, 0)));
    CHECK_EQ(th_td(th_wait(MSG_TRANSITION_DONE, 3000)).result, RESULT_OK);
    CHECK(fake.motor[0].enc - enc0 > TRAVEL_COUNTS - 2 * MOTOR_POS_TOL); /* it wound the stroke */
    CHECK(th_is_ack(th_set_state(0, 0)));
    CHECK_EQ(th_td(th_wait(MSG_TRANSITION_DONE, 3000)).result, RESULT_OK);
    /* a reversed encoder, fixed by encoder_sign = -1: the zero is gone, CALIBRATE homes again */
    fake.motor[1].enc_reversed = true;
    CHECK(th_set_config(CFG_ENCODER_SIGN, 2, -1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK_EQ(th_status().calibrated, 0);
    CHECK(!g_app.homed);
    CHECK(th_is_nack(th_set_state(0, 1), ERR_NOT_CALIBRATED, 0xFF));
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    CHECK_EQ(cal_result(th_wait(MSG_CALIBRATION_DONE, 5000)), RESULT_OK);
    CHECK(th_is_ack(th_set_state(0, 1)));
    CHECK_EQ(th_td(th_wait(MSG_TRANSITION_DONE, 3000)).result, RESULT_OK);
    CHECK(abs(g_app.motor[1].pos - TRAVEL_COUNTS) <= MOTOR_POS_TOL);
    CHECK(fake.motor[1].enc > TRAVEL_COUNTS - 100); /* physically wound: the zero is its slack end */
    CHECK_EQ(th_status().faults & APP_BLOCKING_FAULTS, 0);
    /* saved with the rest of the configuration */
    CHECK(th_is_ack(th_simple(MSG_SAVE_CONFIG)));
    fake_reboot();
    CHECK(th_get_config(CFG_ENCODER_SIGN, 2) == -1.0f);
    CHECK(th_get_config(CFG_MOTOR_POLARITY, 1) == -1.0f);
    CHECK(th_get_config(CFG_ENCODER_SIGN, 1) == 1.0f);
}
