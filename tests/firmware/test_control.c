/*
 * test_control.c - behaviour controller, motor control, gait sequencer and
 * the safety supervisor, driven through the protocol against the fake plant
 * (fake_hal.c: 0.1 mm of tendon per ms at full duty, psi = rest + 2 deg/mm).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app_internal.h"
#include "th.h"

#define TRAVEL_COUNTS (14 * MOTOR_COUNTS_PER_MM) /* default tendon_travel 14 mm */

static float psi_rel(int m)
{
    return estimator_psi(&g_app.est[m]);
}

void test_clean_crossing_and_hold(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 0))); /* state "10" = index 2 */
    const cap_frame_t *td = th_wait(MSG_TRANSITION_DONE, 3000);
    REQUIRE(td != NULL);
    msg_transition_done_t t = th_td(td);
    CHECK_EQ(t.result, RESULT_OK);
    CHECK_EQ(t.to_state, 2);
    CHECK_EQ(t.from_state, 0xFF);
    CHECK_EQ(t.gait_step, 0xFFFF);
    CHECK_EQ(t.psi_cdeg_count, 2);
    /* mechanism 1 crossed psi* + h = 11.5 deg, mechanism 2 stays below psi* - h */
    CHECK(t.psi_cdeg[0] > 1150);
    CHECK(t.psi_cdeg[1] < 850);
    CHECK(t.duration_ms > 20u && t.duration_ms < 2000u);
    int32_t hold = g_app.motor[0].pos;
#if BEHAVIOUR_VG_FULL_STROKE
    CHECK(abs(hold - TRAVEL_COUNTS) <= MOTOR_POS_TOL); /* past the band, then on to the stroke end */
    CHECK(t.psi_cdeg[0] > 2500);                        /* rest + 2 deg/mm x 14 mm */
#else
    CHECK(t.psi_cdeg[0] < 1500); /* stopped near the crossing, not at the travel end */
    CHECK(hold > 0 && hold < TRAVEL_COUNTS);
#endif
    /* holds: position kept, no duty once settled, no more events */
    th_run_fed(500);
    CHECK(abs(g_app.motor[0].pos - hold) <= 2 * MOTOR_POS_TOL);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), 1);
    CHECK_EQ(g_app.beh[0].measured, 1);
    CHECK_EQ(g_app.beh[1].measured, 0);
    msg_status_t s = th_status();
    CHECK_EQ(s.state, 2);
    CHECK_EQ(s.mode, MODE_IDLE);
    /* and back: 10 -> 00 unwinds until psi < psi* - h */
    CHECK(th_is_ack(th_set_state(0, 0)));
    td = th_wait(MSG_TRANSITION_DONE, 3000);
    t = th_td(td);
    CHECK_EQ(t.result, RESULT_OK);
    CHECK_EQ(t.from_state, 2);
    CHECK_EQ(t.to_state, 0);
    CHECK(t.psi_cdeg[0] < 850);
    CHECK(abs(g_app.motor[0].pos) <= MOTOR_POS_TOL); /* behaviour 0 ends with the tendon at rest */
    th_run_fed(300);
    CHECK(abs(g_app.motor[0].pos) <= MOTOR_POS_TOL);
    CHECK_EQ(g_app.beh[0].measured, 0);
}

/* behaviour 0 from a tendon left part-wound below the band (after a STOP):
 * it still unwinds to rest before the transition is done */
void test_behaviour0_relaxes_to_rest(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 0)));
    fake_run(40); /* ~2 mm wound, psi ~4 deg < psi* - h */
    CHECK(th_is_ack(th_simple(MSG_STOP)));
    th_run_fed(50);
    int32_t part = g_app.motor[0].pos;
    CHECK(part > 150 && part < 900);
    CHECK(psi_rel(0) < 8.5f);
    CHECK(th_is_ack(th_set_state(0, 0)));
    const cap_frame_t *td = th_wait(MSG_TRANSITION_DONE, 2000);
    REQUIRE(td != NULL);
    msg_transition_done_t t = th_td(td);
    CHECK_EQ(t.result, RESULT_OK);
    CHECK(t.duration_ms >= 20u); /* not done at once: it unwound first */
    CHECK(abs(g_app.motor[0].pos) <= MOTOR_POS_TOL);
}

void test_shorter_travel_moves_the_hold(void)
{
    REQUIRE(th_boot_calibrated());
    fake.motor[0].deg_per_mm = 0.5; /* travel limit: holds the end, 14 mm */
    CHECK(th_is_ack(th_set_state(1, 0)));
    REQUIRE(th_wait(MSG_TRANSITION_DONE, 3000) != NULL);
    CHECK(g_app.motor[0].target >= TRAVEL_COUNTS - MOTOR_POS_TOL);
    CHECK(th_set_config(CFG_TENDON_TRAVEL, 1, 5.0f)->msg_id == MSG_CONFIG_VALUE);
    th_run_fed(300);
    CHECK(g_app.motor[0].target <= 5 * MOTOR_COUNTS_PER_MM);
    CHECK(abs(g_app.motor[0].pos - 5 * MOTOR_COUNTS_PER_MM) <= MOTOR_POS_TOL);
}

void test_travel_never_exceeded(void)
{
    REQUIRE(th_boot_calibrated());
    fake.motor[0].deg_per_mm = 0.5; /* psi* + h needs 23 mm, travel is 14 */
    CHECK(th_is_ack(th_set_state(1, 0)));
    int32_t max_pos = 0;
    const cap_frame_t *td = NULL;
    size_t from = fake_nframes;
    for (int i = 0; i < 3000 && td == NULL; i++) {
        th_run_fed(1);
        max_pos = g_app.motor[0].pos > max_pos ? g_app.motor[0].pos : max_pos;
        for (size_t k = from; k < fake_nframes; k++) {
            if (fake_frames[k].msg_id == MSG_TRANSITION_DONE) {
                td = &fake_frames[k];
            }
        }
    }
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_TRAVEL_LIMIT);
    CHECK(max_pos <= TRAVEL_COUNTS + 2 * MOTOR_POS_TOL);
    CHECK(max_pos >= TRAVEL_COUNTS - MOTOR_POS_TOL);
    CHECK_EQ(th_status().faults & APP_BLOCKING_FAULTS, 0); /* travel_limit is a result, not a fault */
}

/* psi chatters inside the band: the measured behaviour never flips and the
 * motor does not move; across psi* (still inside the band) the hold corrects,
 * the behaviour still never flips. */
void test_hysteresis_chatter_no_flapping(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_TELEMETRY_RATE, 0, 1000.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_ack(th_set_state(1, 0)));
    REQUIRE(th_wait(MSG_TRANSITION_DONE, 3000) != NULL);
    th_run_fed(100);
    int32_t hold = g_app.motor[0].target;
    /* inside the band, above psi*: 10.2 .. 11.4 deg (rest 2 deg absolute) */
    fake.accel[0].psi_override = true;
    fake_clear_frames();
    for (int i = 0; i < 600; i++) {
        fake.accel[0].psi_abs_deg = 2.0 + ((i / 7) % 2 ? 10.2 : 11.4);
        th_run_fed(1);
    }
    CHECK_EQ(g_app.motor[0].target, hold);
    CHECK_EQ(g_app.beh[0].corrections, 0);
    size_t samples = 0, flips = 0;
    for (size_t k = 0; k < fake_nframes; k++) {
        if (fake_frames[k].msg_id != MSG_TELEMETRY) {
            continue;
        }
        msg_telemetry_t tm;
        REQUIRE(msg_telemetry_decode(&tm, fake_frames[k].payload, fake_frames[k].len) == 0);
        samples++;
        flips += tm.mech[0].behaviour != 1;
        CHECK_EQ(tm.mech[0].target, 1);
    }
    CHECK(samples > 550u);
    CHECK_EQ(flips, 0);
    /* now chatter across psi* but inside the band (9.0 .. 11.0): the hold winds
     * a little (corrections), the measured behaviour stays 1 */
    fake_clear_frames();
    for (int i = 0; i < 600; i++) {
        fake.accel[0].psi_abs_deg = 2.0 + ((i / 7) % 2 ? 9.0 : 11.0);
        th_run_fed(1);
    }
    CHECK(g_app.beh[0].corrections > 0u);
    CHECK_EQ(g_app.beh[0].measured, 1);
    flips = 0;
    for (size_t k = 0; k < fake_nframes; k++) {
        if (fake_frames[k].msg_id == MSG_TELEMETRY) {
            msg_telemetry_t tm;
            msg_telemetry_decode(&tm, fake_frames[k].payload, fake_frames[k].len);
            flips += tm.mech[0].behaviour != 1;
        }
    }
    CHECK_EQ(flips, 0);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), 0); /* holding is not a transition */
}

/* sensor noise while driving: exactly one crossing is reported */
void test_noisy_crossing_single_transition(void)
{
    REQUIRE(th_boot_calibrated());
    fake.accel[0].noise_deg = 1.0;
    fake.accel[1].noise_deg = 1.0;
    CHECK(th_is_ack(th_set_state(1, 1)));
    const cap_frame_t *td = th_wait(MSG_TRANSITION_DONE, 3000);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_OK);
    th_run_fed(1000);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), 1);
    CHECK_EQ(g_app.beh[0].measured, 1);
    CHECK_EQ(g_app.beh[1].measured, 1);
}

/* hold, closed loop: the body relaxes (angle drops below psi*), the
 * controller winds again until past the band */
void test_hold_corrects_drift(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 0)));
    REQUIRE(th_wait(MSG_TRANSITION_DONE, 3000) != NULL);
    th_run_fed(50);
    int32_t hold = g_app.motor[0].target;
    fake.motor[0].rest_deg = BEHAVIOUR_VG_FULL_STROKE ? -20.0 : -3.0; /* creep: less angle at the same tendon length */
    th_run_fed(20);
    CHECK(psi_rel(0) < 10.0f);
    th_run_fed(500);
    CHECK(g_app.beh[0].corrections >= 1u);
#if BEHAVIOUR_VG_FULL_STROKE
    /* already at the stroke end: nothing more to wind, the loss is flagged and
     * the measured behaviour follows psi; the tendon never passes T */
    CHECK_EQ(g_app.beh[0].phase, BEH_HOLD_POS); /* lost: logged once, then holds the end */
    CHECK_EQ(g_app.motor[0].target, hold);
    CHECK(g_app.motor[0].target <= TRAVEL_COUNTS);
#else
    CHECK(psi_rel(0) > 11.5f);
    CHECK(g_app.motor[0].target > hold);
    CHECK(g_app.motor[0].target <= TRAVEL_COUNTS);
#endif
}

void test_sensor_dies_mid_transition(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 1)));
    fake_run(15);
    CHECK(fake_duty(0) > 0);
    fake.accel[0].nack = true; /* the wire comes off */
    const cap_frame_t *flt = th_wait(MSG_FAULT, 30);
    REQUIRE(flt != NULL);
    msg_fault_t f = th_fault(flt);
    CHECK(f.raised & (1u << FAULT_BIT_SENSOR));
    CHECK_EQ(f.mech, 1);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_duty(1), 0);
    const cap_frame_t *td = fake_last(MSG_TRANSITION_DONE);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_SENSOR_FAULT);
    CHECK(fake_count(MSG_LOG) >= 1u);
    th_run_fed(200);
    CHECK_EQ(fake_duty(0), 0); /* stays stopped */
    CHECK(th_is_nack(th_set_state(0, 0), ERR_FAULT_ACTIVE, 0xFF));
    /* CLEAR_FAULT while the cause persists: raised again */
    size_t faults_before = fake_count(MSG_FAULT);
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    fake_run(2);
    CHECK_EQ(fake_count(MSG_FAULT), faults_before + 1);
    CHECK(th_status().faults & (1u << FAULT_BIT_SENSOR));
    /* fixed: re-probed, then CLEAR_FAULT sticks */
    fake.accel[0].nack = false;
    th_run_fed(300);
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    CHECK_EQ(th_status().faults, 0);
    CHECK(th_is_ack(th_set_state(0, 0)));
}

void test_stall(void)
{
    REQUIRE(th_boot_calibrated());
    fake.motor[1].stalled = true; /* tendon jammed */
    CHECK(th_is_ack(th_set_state(0, 1)));
    uint32_t t0 = fake.ms;
    const cap_frame_t *flt = th_wait(MSG_FAULT, 1000);
    REQUIRE(flt != NULL);
    uint32_t dt = fake.ms - t0;
    msg_fault_t f = th_fault(flt);
    CHECK(f.raised & (1u << FAULT_BIT_STALL));
    CHECK_EQ(f.mech, 2);
    CHECK(dt >= 250u && dt <= 320u); /* stall_ms 250 after the duty passed the 10 % dead band */
    CHECK_EQ(fake_duty(1), 0);
    CHECK_EQ(fake_duty(0), 0);
    const cap_frame_t *td = fake_last(MSG_TRANSITION_DONE);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_STALL);
    CHECK(th_status().faults & (1u << FAULT_BIT_STALL));
    CHECK(th_is_nack(th_set_state(0, 0), ERR_FAULT_ACTIVE, 0xFF));
    /* cleared: the stall cannot persist with the motor off */
    fake.motor[1].stalled = false;
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    CHECK_EQ(th_status().faults, 0);
    CHECK(th_is_ack(th_set_state(0, 1)));
    CHECK_EQ(th_td(th_wait(MSG_TRANSITION_DONE, 3000)).result, RESULT_OK);
}

/* after a state request: mechanism mech's 60 ms timeout is the fault, at 60-65 ms,
 * the transition ends with result timeout and both motors are off */
static bool timed_out_at_60_ms(uint8_t mech)
{
    uint32_t t0 = fake.ms;
    const cap_frame_t *flt = th_wait(MSG_FAULT, 500);
    if (flt == NULL) {
        return false;
    }
    CHECK(th_fault(flt).raised & (1u << FAULT_BIT_TRANSITION_TIMEOUT));
    CHECK_EQ(th_fault(flt).mech, mech);
    CHECK(fake.ms - t0 >= 60u && fake.ms - t0 <= 65u);
    const cap_frame_t *td = fake_last(MSG_TRANSITION_DONE);
    if (td == NULL) {
        return false;
    }
    CHECK_EQ(th_td(td).result, RESULT_TIMEOUT);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_duty(1), 0);
    return true;
}

void test_transition_timeout(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_TRANSITION_TIMEOUT, 1, 60.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_ack(th_set_state(1, 0))); /* needs ~80 ms of winding */
    REQUIRE(timed_out_at_60_ms(1));
    CHECK(th_status().faults & (1u << FAULT_BIT_TRANSITION_TIMEOUT));
    CHECK(th_is_nack(th_set_state(1, 0), ERR_FAULT_ACTIVE, 0xFF));
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    CHECK_EQ(th_status().faults, 0);
}

/* the timeout is per mechanism: the front's own expires while the rear is still
 * winding. It must be caught then (not when both are done), stop both motors and
 * stay the result (a later psi crossing must not turn it into ok) */
void test_transition_timeout_one_mechanism(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_TRANSITION_TIMEOUT, 1, 3000.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_set_config(CFG_TRANSITION_TIMEOUT, 2, 60.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_is_ack(th_set_state(1, 1))); /* both wind, ~80 ms each */
    REQUIRE(timed_out_at_60_ms(2));
    size_t answers = fake_count(MSG_TRANSITION_DONE);
    th_run_fed(300);
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(fake_duty(1), 0);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), answers); /* no second answer */
    CHECK(th_status().faults & (1u << FAULT_BIT_TRANSITION_TIMEOUT));
}

/* SAVE_CONFIG brakes the motors for the flash store; the holds resume after it,
 * whether the store succeeded or was refused (a NACK changes nothing) */
void test_save_config_keeps_the_hold(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 0)));
    REQUIRE(th_wait(MSG_TRANSITION_DONE, 3000) != NULL);
    th_run_fed(300);
    beh_phase_t phase = g_app.beh[0].phase;
    int32_t target = g_app.motor[0].target;
    CHECK(phase == BEH_HOLD || phase == BEH_HOLD_POS);
    size_t faults = fake_count(MSG_FAULT); /* config_defaulted, at boot */
    for (int fail = 1; fail >= 0; fail--) {
        fake.store_fail = fail != 0;
        const cap_frame_t *a = th_simple(MSG_SAVE_CONFIG);
        CHECK(fail ? th_is_nack(a, ERR_FLASH_ERROR, 0xFF) : th_is_ack(a));
        CHECK_EQ(g_app.beh[0].phase, phase);
        CHECK_EQ(g_app.beh[0].target, 1);
        CHECK_EQ(g_app.motor[0].mode, MOTOR_POSITION);
        CHECK_EQ(g_app.motor[0].target, target);
        CHECK_EQ(th_status().state, 2);
    }
    fake.store_fail = false;
    /* the hold still acts: tendon slips back, the hold corrects it */
    fake.motor[0].enc -= 600.0;
    th_run_fed(500);
    CHECK(abs(g_app.motor[0].pos - target) <= 2 * MOTOR_POS_TOL);
    CHECK_EQ(fake_count(MSG_FAULT), faults); /* none raised since */
}

/* a store that stalls the core longer than the link watchdog and the sensors'
 * staleness limit (a flash erase on the board: up to 0.5 s) is neither the host
 * going silent nor a sensor fault */
void test_save_config_stall_is_not_silence(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_WATCHDOG_MS, 0, 200.0f)->msg_id == MSG_CONFIG_VALUE);
    size_t faults = fake_count(MSG_FAULT);
    fake.store_stall_ms = 500;
    CHECK(th_is_ack(th_simple(MSG_SAVE_CONFIG)));
    fake.store_stall_ms = 0;
    fake_run(150); /* silent, but for less than 200 ms since the store ended */
    fake_collect();
    CHECK_EQ(fake_count(MSG_FAULT), faults); /* (any frame would clear the bit) */
}

static bool motors_off(void)
{
    return fake_duty(0) == 0 && fake_duty(1) == 0;
}

/* the host goes silent mid-gait: the motors stop within the watchdog timeout
 * (device time) and the gait ends with result watchdog */
void test_link_watchdog_mid_gait(void)
{
    REQUIRE(th_boot_calibrated());
    uint8_t inch[4] = {2, 3, 1, 0}; /* 10 11 01 00 */
    CHECK(th_is_ack(th_run_gait(inch, 4, 0, 0)));
    th_run_fed(1000);
    CHECK_EQ(th_status().mode, MODE_GAIT);
    /* wait until a motor is driving, then go silent */
    for (int i = 0; i < 500 && motors_off(); i++) {
        fake_run(1);
    }
    REQUIRE(!motors_off());
    uint32_t last_rx = g_app.last_rx_ms;
    uint32_t stopped_at = 0;
    for (int i = 0; i < 2000; i++) {
        fake_run(1);
        if (stopped_at == 0u && g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG)) {
            stopped_at = fake.ms;
            CHECK(motors_off()); /* in the same tick as the fault */
        }
        if (stopped_at != 0u) {
            CHECK(motors_off()); /* and they stay off */
        }
    }
    REQUIRE(stopped_at != 0u);
    CHECK(stopped_at - last_rx <= 500u + 1u);
    CHECK(stopped_at - last_rx >= 500u);
    const cap_frame_t *gd = fake_last(MSG_GAIT_DONE);
    REQUIRE(gd != NULL);
    msg_gait_done_t g;
    msg_gait_done_decode(&g, gd->payload, gd->len);
    CHECK_EQ(g.result, RESULT_WATCHDOG);
    CHECK_EQ(th_td(fake_last(MSG_TRANSITION_DONE)).result, RESULT_WATCHDOG);
    CHECK(th_fault(fake_last(MSG_FAULT)).raised & (1u << FAULT_BIT_LINK_WATCHDOG));
    /* the host is back: the fault clears itself, motion is accepted again */
    msg_status_t s = th_status();
    CHECK_EQ(s.faults & (1u << FAULT_BIT_LINK_WATCHDOG), 0);
    CHECK_EQ(s.mode, MODE_IDLE);
    CHECK(th_is_ack(th_set_state(0, 0)));
}

void test_watchdog_not_armed_before_first_frame(void)
{
    fake_boot();
    fake_run(2000);
    CHECK_EQ(g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG), 0);
    th_hello();
    fake_run(499);
    CHECK_EQ(g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG), 0);
    fake_run(5);
    CHECK(g_app.faults & (1u << FAULT_BIT_LINK_WATCHDOG));
}

void test_gait_cycles(void)
{
    REQUIRE(th_boot_calibrated());
    uint8_t inch[4] = {2, 3, 1, 0};
    CHECK(th_is_ack(th_run_gait(inch, 4, 2, 20)));
    const cap_frame_t *gd = NULL;
    size_t from = fake_nframes;
    for (int i = 0; i < 20000 && gd == NULL; i++) {
        th_run_fed(1);
        for (size_t k = from; k < fake_nframes; k++) {
            if (fake_frames[k].msg_id == MSG_GAIT_DONE) {
                gd = &fake_frames[k];
            }
        }
    }
    REQUIRE(gd != NULL);
    msg_gait_done_t g;
    msg_gait_done_decode(&g, gd->payload, gd->len);
    CHECK_EQ(g.result, RESULT_OK);
    CHECK_EQ(g.cycles_done, 2);
    CHECK_EQ(g.transitions, 9); /* entry to 10, then 2 x (11 01 00 10) */
    /* TRANSITION_DONE per transition, gait_step 0..8, states in order */
    uint8_t expect_to[9] = {2, 3, 1, 0, 2, 3, 1, 0, 2};
    int n = 0;
    for (size_t k = from; k < fake_nframes; k++) {
        if (fake_frames[k].msg_id != MSG_TRANSITION_DONE) {
            continue;
        }
        msg_transition_done_t t = th_td(&fake_frames[k]);
        if (n < 9) {
            CHECK_EQ(t.result, RESULT_OK);
            CHECK_EQ(t.gait_step, n);
            CHECK_EQ(t.to_state, expect_to[n]);
            if (n > 0) {
                CHECK_EQ(t.from_state, expect_to[n - 1]);
            }
        }
        n++;
    }
    CHECK_EQ(n, 9);
    CHECK_EQ(th_status().motion_commands, 1);
    CHECK_EQ(th_status().state, 2);
}

void test_gait_stop_ends_at_next_state(void)
{
    REQUIRE(th_boot_calibrated());
    uint8_t inch[4] = {2, 3, 1, 0};
    CHECK(th_is_ack(th_run_gait(inch, 4, 0, 0)));
    th_run_fed(300);
    for (int i = 0; i < 500 && motors_off(); i++) {
        fake_run(1);
    }
    REQUIRE(g_app.tr.active);
    size_t td_before = fake_count(MSG_TRANSITION_DONE);
    CHECK(th_is_ack(th_simple(MSG_STOP)));
    CHECK_EQ(fake_count(MSG_GAIT_DONE), 0); /* not yet: the running transition finishes */
    const cap_frame_t *gd = th_wait(MSG_GAIT_DONE, 3000);
    REQUIRE(gd != NULL);
    msg_gait_done_t g;
    msg_gait_done_decode(&g, gd->payload, gd->len);
    CHECK_EQ(g.result, RESULT_STOPPED);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), td_before + 1);
    CHECK_EQ(th_td(fake_last(MSG_TRANSITION_DONE)).result, RESULT_OK);
    th_run_fed(300);
    CHECK_EQ(fake_count(MSG_TRANSITION_DONE), td_before + 1);
    CHECK_EQ(th_status().mode, MODE_IDLE);
}

void test_gait_estop_at_once(void)
{
    REQUIRE(th_boot_calibrated());
    uint8_t crawl[3] = {2, 1, 0};
    CHECK(th_is_ack(th_run_gait(crawl, 3, 0, 0)));
    th_run_fed(200);
    for (int i = 0; i < 500 && motors_off(); i++) {
        fake_run(1);
    }
    CHECK(th_is_ack(th_simple(MSG_ESTOP)));
    CHECK(motors_off());
    const cap_frame_t *gd = fake_last(MSG_GAIT_DONE);
    REQUIRE(gd != NULL);
    msg_gait_done_t g;
    msg_gait_done_decode(&g, gd->payload, gd->len);
    CHECK_EQ(g.result, RESULT_STOPPED);
}

void test_stop_transition_holds(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_is_ack(th_set_state(1, 0)));
    fake_run(30);
    CHECK(th_is_ack(th_simple(MSG_STOP)));
    const cap_frame_t *td = fake_last(MSG_TRANSITION_DONE);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_STOPPED);
    int32_t at = g_app.motor[0].pos;
    th_run_fed(300);
    CHECK(abs(g_app.motor[0].pos - at) <= 3 * MOTOR_POS_TOL); /* held where it stopped */
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(th_status().state, 0xFF);
    CHECK(th_is_ack(th_simple(MSG_STOP))); /* STOP when idle: accepted, nothing to do */
}

void test_directional_friction_strokes(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_MECH_TYPE, 1, 1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_set_config(CFG_MECH_TYPE, 2, 1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_set_config(CFG_PREFERRED_DIR, 2, 1.0f)->msg_id == MSG_CONFIG_VALUE); /* front: relaxation */
    CHECK(th_set_config(CFG_TENDON_TRAVEL, 1, 10.0f)->msg_id == MSG_CONFIG_VALUE);
    /* 10: rear behaviour 1 = tension -> wound to its travel; front behaviour 0 =
     * against its preferred relaxation -> wound to its travel too */
    CHECK(th_is_ack(th_set_state(1, 0)));
    const cap_frame_t *td = th_wait(MSG_TRANSITION_DONE, 3000);
    REQUIRE(td != NULL);
    CHECK_EQ(th_td(td).result, RESULT_OK);
    CHECK(abs(g_app.motor[0].pos - 10 * MOTOR_COUNTS_PER_MM) <= MOTOR_POS_TOL);
    CHECK(abs(g_app.motor[1].pos - TRAVEL_COUNTS) <= MOTOR_POS_TOL);
    /* 01: rear back to rest, front behaviour 1 = relaxation -> 0 */
    CHECK(th_is_ack(th_set_state(0, 1)));
    td = th_wait(MSG_TRANSITION_DONE, 3000);
    CHECK_EQ(th_td(td).result, RESULT_OK);
    CHECK(abs(g_app.motor[0].pos) <= MOTOR_POS_TOL);
    CHECK(abs(g_app.motor[1].pos) <= MOTOR_POS_TOL);
    CHECK_EQ(g_app.beh[0].measured, 0);
    CHECK_EQ(g_app.beh[1].measured, 1);
    /* a stroke to where it already is: done at once */
    CHECK(th_is_ack(th_set_state(0, 1)));
    td = th_wait(MSG_TRANSITION_DONE, 20);
    REQUIRE(td != NULL);
    CHECK(th_td(td).duration_ms <= 2u);
}

void test_open_loop_fallback(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_MECH_TYPE, 1, 1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_set_config(CFG_HAS_ENCODER, 1, 0.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(th_set_config(CFG_OPEN_LOOP_MS, 1, 300.0f)->msg_id == MSG_CONFIG_VALUE);
    fake.motor[0].stalled = true; /* no encoder: a jam cannot be seen, time bounds the stroke */
    CHECK(th_is_ack(th_set_state(1, 0)));
    const cap_frame_t *td = th_wait(MSG_TRANSITION_DONE, 3000);
    REQUIRE(td != NULL);
    msg_transition_done_t t = th_td(td);
    CHECK_EQ(t.result, RESULT_OK);
    CHECK(t.duration_ms >= 300u && t.duration_ms <= 360u); /* open_loop_ms + the slew ramp */
    CHECK_EQ(fake_duty(0), 0);
    CHECK_EQ(th_status().faults & APP_BLOCKING_FAULTS, 0);
    /* back: the same time the other way */
    CHECK(th_is_ack(th_set_state(0, 0)));
    t = th_td(th_wait(MSG_TRANSITION_DONE, 3000));
    CHECK_EQ(t.result, RESULT_OK);
    CHECK(t.duration_ms >= 300u && t.duration_ms <= 360u);
}

void test_motor_duty_limit_and_slew(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_DUTY_LIMIT, 1, 0.5f)->msg_id == MSG_CONFIG_VALUE);
    fake.motor[0].deg_per_mm = 0.1; /* never crosses: drives the whole travel */
    CHECK(th_is_ack(th_set_state(1, 0)));
    int prev = fake_duty(0), max_step = prev, max_duty = 0; /* the first tick already ran */
    for (int i = 0; i < 400; i++) {
        th_run_fed(1);
        int d = fake_duty(0);
        if (abs(d) > abs(prev)) { /* growth is slewed; a drop is immediate */
            max_step = abs(d) - abs(prev) > max_step ? abs(d) - abs(prev) : max_step;
        }
        max_duty = d > max_duty ? d : max_duty;
        prev = d;
    }
    CHECK_EQ(max_duty, 500);
    CHECK(max_step <= MOTOR_SLEW);
}

void test_telemetry_rate_and_skip(void)
{
    REQUIRE(th_boot_calibrated());
    CHECK(th_set_config(CFG_TELEMETRY_RATE, 0, 100.0f)->msg_id == MSG_CONFIG_VALUE);
    fake_clear_frames();
    th_run_fed(1000);
    size_t n = fake_count(MSG_TELEMETRY);
    CHECK(n >= 99u && n <= 101u);
    /* 1 kHz into a UART that has room for only some frames: skipped, counted, seq gaps */
    CHECK(th_set_config(CFG_TELEMETRY_RATE, 0, 1000.0f)->msg_id == MSG_CONFIG_VALUE);
    fake_clear_frames();
    uint32_t overflow0 = th_status().tx_overflow;
    for (int i = 0; i < 500; i++) {
        fake.tx_free_limit = (i % 3 == 0) ? FAKE_TX_CAP : 10;
        fake_run(1);
    }
    fake.tx_free_limit = FAKE_TX_CAP;
    fake_collect();
    uint16_t last = 0;
    size_t got = 0, gaps = 0;
    for (size_t k = 0; k < fake_nframes; k++) {
        if (fake_frames[k].msg_id != MSG_TELEMETRY) {
            continue;
        }
        msg_telemetry_t tm;
        REQUIRE(msg_telemetry_decode(&tm, fake_frames[k].payload, fake_frames[k].len) == 0);
        CHECK_EQ(tm.mech_count, 2);
        if (got > 0 && (uint16_t)(tm.stream_seq - last) != 1u) {
            gaps++;
        }
        last = tm.stream_seq;
        got++;
    }
    CHECK(got > 100u && got < 400u);
    CHECK(gaps > 50u);
    CHECK(th_status().tx_overflow - overflow0 >= 300u);
}

/* both accelerometers missing: each mechanism's sensor fault is reported with
 * its own FAULT (mech names it) and LOG, at boot and again after CLEAR_FAULT */
static void count_sensor_faults(size_t from, size_t *by_mech)
{
    fake_collect();
    by_mech[0] = by_mech[1] = by_mech[2] = 0;
    for (size_t k = from; k < fake_nframes; k++) {
        if (fake_frames[k].msg_id == MSG_FAULT) {
            msg_fault_t f = th_fault(&fake_frames[k]);
            if ((f.raised & (1u << FAULT_BIT_SENSOR)) && f.mech <= 2u) {
                by_mech[f.mech]++;
            }
        }
    }
}

void test_sensor_fault_reported_per_mechanism(void)
{
    fake_boot();
    fake.accel[0].present = false;
    fake.accel[1].present = false;
    fake_reboot();
    th_hello();
    th_run_fed(50);
    size_t n[3];
    count_sensor_faults(0, n);
    CHECK_EQ(n[1], 1);
    CHECK_EQ(n[2], 1);
    CHECK_EQ(n[0], 0);
    CHECK(th_status().faults & (1u << FAULT_BIT_SENSOR));
    size_t logs = fake_count(MSG_LOG);
    size_t from = fake_nframes;
    CHECK(th_is_ack(th_simple(MSG_CLEAR_FAULT)));
    fake_run(2);
    count_sensor_faults(from, n);
    CHECK_EQ(n[1], 1);
    CHECK_EQ(n[2], 1);
    CHECK(fake_count(MSG_LOG) >= logs + 3u); /* "faults cleared" + one line per mechanism */
    /* the last FAULT carries the full fault word with the sensor bit */
    CHECK(th_fault(fake_last(MSG_FAULT)).faults & (1u << FAULT_BIT_SENSOR));
    /* still missing: time alone does not repeat the events */
    from = fake_nframes;
    th_run_fed(300);
    count_sensor_faults(from, n);
    CHECK_EQ(n[1] + n[2], 0);
    /* mechanism 2's sensor comes back, then fails again: reported again, as mech 2 */
    fake.accel[1].present = true;
    th_run_fed(300);
    CHECK(!g_app.sensor_bad[1]);
    from = fake_nframes;
    fake.accel[1].present = false;
    th_run_fed(50);
    count_sensor_faults(from, n);
    CHECK_EQ(n[2], 1);
    CHECK_EQ(n[1], 0);
}
