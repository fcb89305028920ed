/*
 * test_drivers.c - LIS3DH driver, estimator, H-bridge, formatter.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app_internal.h"
#include "estimator.h"
#include "hbridge.h"
#include "lis3dh.h"
#include "link.h"
#include "th.h"

void test_lis3dh_configures_registers(void)
{
    fake_boot();
    fake_run(20);
    for (int m = 0; m < 2; m++) {
        const fake_accel_t *a = &fake.accel[m];
        CHECK_EQ(a->regs[LIS3DH_REG_CTRL_REG1], 0x77); /* ODR 400 Hz, XYZ on */
        CHECK_EQ(a->regs[LIS3DH_REG_CTRL_REG4], 0x88); /* BDU, +-2 g, HR */
        CHECK_EQ(a->regs[LIS3DH_REG_CTRL_REG2], 0x00);
        CHECK(g_app.accel[m].ready);
        CHECK_EQ(g_app.accel[m].fault, LIS3DH_FAULT_NONE);
        CHECK(g_app.est[m].samples > 3u);
    }
    CHECK_EQ(g_app.faults & (1u << FAULT_BIT_SENSOR), 0);
}

void test_lis3dh_one_transfer_at_a_time_never_blocks(void)
{
    fake_boot();
    uint32_t before = fake.i2c_starts;
    for (int i = 0; i < 100; i++) {
        fake_run(1);
        /* the fake refuses a second start while busy; the driver never tries */
    }
    uint32_t xfers = fake.i2c_starts - before;
    CHECK(xfers >= 90u && xfers <= 101u); /* about one transfer per tick, shared */
    CHECK(fake.accel[0].reads > 20u && fake.accel[1].reads > 20u); /* both get the bus */
    CHECK(g_app.bus.errors == 0u);
}

void test_lis3dh_sample_scaling(void)
{
    fake_boot();
    fake.accel[0].psi_override = true;
    fake.accel[0].psi_abs_deg = 30.0;
    fake_run(30);
    /* x = sin 30 = 500 mg, z = cos 30 = 866 mg */
    CHECK(abs(g_app.accel[0].sample_mg[0] - 500) <= 1);
    CHECK(abs(g_app.accel[0].sample_mg[2] - 866) <= 1);
    fake.accel[0].psi_abs_deg = -30.0;
    fake_run(30);
    CHECK(abs(g_app.accel[0].sample_mg[0] + 500) <= 1); /* negative: two's complement, sign kept */
}

void test_lis3dh_wrong_who_am_i(void)
{
    fake_boot();
    fake.accel[1].who_am_i = 0x32; /* a LIS331 or anything else */
    fake_reboot();
    fake_run(20);
    CHECK_EQ(g_app.accel[1].fault, LIS3DH_FAULT_WHO_AM_I);
    CHECK(g_app.faults & (1u << FAULT_BIT_SENSOR));
    const cap_frame_t *f = fake_last(MSG_FAULT);
    REQUIRE(f != NULL);
    CHECK_EQ(th_fault(f).mech, 2);
    CHECK(th_fault(f).raised & (1u << FAULT_BIT_SENSOR));
    CHECK(g_app.accel[0].ready);
    /* the LOG line names the chip, what it said and what was expected */
    bool found = false;
    for (size_t k = 0; k < fake_nframes; k++) {
        msg_log_t lg;
        if (fake_frames[k].msg_id == MSG_LOG && msg_log_decode(&lg, fake_frames[k].payload, fake_frames[k].len) == 0 &&
            strstr(lg.text, "LIS3DH 0x19: WHO_AM_I 0x32, expected 0x33") != NULL) {
            found = lg.level == LOG_LEVEL_ERROR;
        }
    }
    CHECK(found);
}

void test_lis3dh_missing_and_hung_bus(void)
{
    fake_boot();
    fake.accel[0].present = false;
    fake.accel[1].hang = true;
    fake_reboot();
    fake_run(100);
    CHECK_EQ(g_app.accel[0].fault, LIS3DH_FAULT_NACK);
    CHECK_EQ(g_app.accel[1].fault, LIS3DH_FAULT_TIMEOUT);
    CHECK(g_app.sensor_bad[0] && g_app.sensor_bad[1]);
    /* the sensor comes back: re-probed, OK again (the fault bit stays latched) */
    fake.accel[0].present = true;
    fake.accel[1].hang = false;
    fake_run(300);
    CHECK(g_app.accel[0].ready && g_app.accel[1].ready);
    CHECK(!g_app.sensor_bad[0] && !g_app.sensor_bad[1]);
    CHECK(g_app.faults & (1u << FAULT_BIT_SENSOR));
}

void test_lis3dh_single_glitch_tolerated(void)
{
    fake_boot();
    fake_run(20);
    fake.accel[0].nack = true;
    fake_run(2); /* one failed read of sensor 0 at most, maybe two */
    fake.accel[0].nack = false;
    fake_run(20);
    CHECK(g_app.accel[0].ready);
    CHECK_EQ(g_app.faults & (1u << FAULT_BIT_SENSOR), 0);
}

void test_estimator_axes_and_angle(void)
{
    /* every sensor_axes choice recovers the angle it was built with */
    for (uint8_t axes = 0; axes < 8; axes++) {
        for (int deg = -80; deg <= 80; deg += 20) {
            estimator_t e;
            estimator_reset(&e);
            int ua, wa;
            float us, ws;
            estimator_axes(axes, &ua, &us, &wa, &ws);
            int16_t mg[3] = {0, 0, 0};
            double r = deg * 3.14159265358979 / 180.0;
            mg[ua] = (int16_t)lround(us * 1000.0 * sin(r));
            mg[wa] = (int16_t)lround(ws * 1000.0 * cos(r));
            CHECK(estimator_update(&e, mg, axes));
            CHECK(fabsf(estimator_psi(&e) - (float)deg) < 0.1f);
        }
    }
}

void test_estimator_atan2_accuracy(void)
{
    float worst = 0.0f;
    for (int i = 0; i < 3600; i++) {
        double a = (i - 1800) * 0.1 * 3.14159265358979 / 180.0;
        float u = (float)(sin(a) * 1000.0), w = (float)(cos(a) * 1000.0);
        float err = fabsf(estimator_angle_deg(u, w) - (float)(atan2(u, w) * 180.0 / 3.14159265358979));
        if (err > 180.0f) {
            err = 360.0f - err;
        }
        worst = err > worst ? err : worst;
    }
    CHECK(worst < 0.002f);
}

void test_estimator_filter_and_implausible(void)
{
    estimator_t e;
    estimator_reset(&e);
    int16_t flat[3] = {0, 0, 1000};
    int16_t tilt[3] = {174, 0, 985}; /* 10 deg */
    CHECK(estimator_update(&e, flat, 0));
    CHECK(estimator_update(&e, tilt, 0));
    float one = estimator_psi(&e);
    CHECK(one > 1.0f && one < 3.0f); /* low-pass: one sample moves it ~alpha of the way */
    for (int i = 0; i < 60; i++) {
        estimator_update(&e, tilt, 0);
    }
    CHECK(fabsf(estimator_psi(&e) - 10.0f) < 0.1f);
    int16_t shock[3] = {0, 0, 2000}; /* 2 g: a knock, not gravity */
    int16_t freefall[3] = {0, 0, 100};
    int16_t sideways[3] = {0, 1000, 0}; /* |a| fine, but nothing in the bending plane */
    CHECK(!estimator_update(&e, shock, 0));
    CHECK(!estimator_update(&e, freefall, 0));
    CHECK(!estimator_update(&e, sideways, 0));
    CHECK(fabsf(estimator_psi(&e) - 10.0f) < 0.1f); /* ignored */
    CHECK(!estimator_faulty(&e));
    for (unsigned i = 0; i < ESTIMATOR_IMPLAUSIBLE_RUN; i++) {
        estimator_update(&e, shock, 0);
    }
    CHECK(estimator_faulty(&e));
    CHECK(estimator_update(&e, tilt, 0));
    CHECK(!estimator_faulty(&e));
    /* noise: three implausible samples to one plausible never make a run of 25, but the
     * leaky count climbs by 2 every 4 samples and faults; a plausible majority never does */
    estimator_reset(&e);
    for (int i = 0; i < 60; i++) {
        estimator_update(&e, tilt, 0);
    }
    unsigned n = 0;
    while (!estimator_faulty(&e) && n < 400) {
        estimator_update(&e, (n % 4 == 3) ? tilt : shock, 0);
        n++;
    }
    CHECK(estimator_faulty(&e));
    CHECK(n <= 60);
    estimator_reset(&e);
    for (int i = 0; i < 400; i++) {
        estimator_update(&e, (i % 2 == 0) ? shock : tilt, 0);
        CHECK(!estimator_faulty(&e));
    }
}

/* a sample of angle deg and magnitude g_mg, axes 0 (+x, +z) */
static void tilt_sample(int16_t mg[3], double deg, double g_mg)
{
    double r = deg * 3.14159265358979 / 180.0;
    mg[0] = (int16_t)lround(g_mg * sin(r));
    mg[1] = 0;
    mg[2] = (int16_t)lround(g_mg * cos(r));
}

/* acceleration gate: a plausible sample that is not gravity alone (|a| off the
 * rest magnitude) moves psi much less; it is not implausible (no fault), and a
 * sensor that keeps reading off still converges (the weight is never 0) */
void test_estimator_acceleration_gate(void)
{
    int16_t mg[3];
    estimator_t e;
    estimator_reset(&e);
    tilt_sample(mg, 0.0, 1000.0);
    for (int i = 0; i < 40; i++) {
        estimator_update(&e, mg, 0);
    }
    /* one clean 20 deg sample moves psi by ~alpha x 20 = 4 deg */
    estimator_t clean = e;
    tilt_sample(mg, 20.0, 1000.0);
    CHECK(estimator_update(&clean, mg, 0));
    float step_clean = estimator_psi(&clean);
    CHECK(step_clean > 3.0f && step_clean < 5.0f);
    CHECK_EQ(clean.gated_total, 0);
    /* the same angle while the capsule accelerates: |a| = 1.15 g */
    estimator_t shaken = e;
    tilt_sample(mg, 20.0, 1150.0);
    CHECK(estimator_update(&shaken, mg, 0)); /* plausible: used, only weighted down */
    float step_shaken = estimator_psi(&shaken);
    CHECK(step_shaken > 0.0f && step_shaken < 0.1f * step_clean); /* weight (30/150)^2 = 0.04 */
    CHECK_EQ(shaken.gated_total, 1);
    CHECK(!estimator_faulty(&shaken));
    /* inside the gate (|a| 1.02 g, within 30 mg): full weight */
    estimator_t near = e;
    tilt_sample(mg, 20.0, 1020.0);
    estimator_update(&near, mg, 0);
    CHECK_EQ(near.weight, 1.0f);
    CHECK_EQ(near.gated_total, 0);
    CHECK(fabsf(estimator_psi(&near) - step_clean) < 0.15f); /* the longer vector: 0.06 deg more */
    /* a sensor that keeps reading 1.2 g (uncalibrated) still gets there, just slower:
     * weight (30/200)^2, time constant ~220 samples instead of 5 */
    tilt_sample(mg, 20.0, 1200.0);
    for (int i = 0; i < 2000; i++) {
        estimator_update(&shaken, mg, 0);
    }
    CHECK(fabsf(estimator_psi(&shaken) - 20.0f) < 0.2f);
    CHECK(!estimator_faulty(&shaken));
    /* weights: 1 inside the gate, (gate/d)^2 beyond, symmetric */
    CHECK(estimator_gate_weight(&e, 1000.0f * 1000.0f) == 1.0f);
    CHECK(fabsf(estimator_gate_weight(&e, 1060.0f * 1060.0f) - 0.25f) < 0.02f);
    CHECK(fabsf(estimator_gate_weight(&e, 940.0f * 940.0f) - 0.25f) < 0.02f);
}

/* the gate's reference is the sensor's own |a| at rest, from CALIBRATE: a
 * LIS3DH reading 6 % high is not "accelerating" after calibration */
void test_estimator_gate_reference_from_calibration(void)
{
    fake_boot();
    fake.accel[0].scale_g = 1.06;
    fake_run(20);
    th_hello();
    CHECK(th_is_ack(th_simple(MSG_CALIBRATE)));
    const cap_frame_t *d = th_wait(MSG_CALIBRATION_DONE, 2000);
    REQUIRE(d != NULL);
    CHECK(fabsf(g_app.est[0].g2_ref - 1060.0f * 1060.0f) < 2.0f * 1060.0f * 3.0f); /* within 3 mg */
    CHECK(fabsf(g_app.est[1].g2_ref - 1000.0f * 1000.0f) < 2.0f * 1000.0f * 3.0f);
    uint32_t gated = g_app.est[0].gated_total;
    th_run_fed(200);
    CHECK_EQ(g_app.est[0].gated_total, gated);
    CHECK_EQ(g_app.est[0].weight, 1.0f);
    /* and a new sensor_axes resets the reference to 1 g with the rest angle */
    CHECK(th_set_config(CFG_SENSOR_AXES, 1, 1.0f)->msg_id == MSG_CONFIG_VALUE);
    CHECK(fabsf(g_app.est[0].g2_ref - 1.0e6f) < 1.0f);
}

void test_implausible_data_raises_sensor_fault(void)
{
    fake_boot();
    fake_run(20);
    fake.accel[0].scale_g = 1.8;
    fake_run(200);
    CHECK(g_app.faults & (1u << FAULT_BIT_SENSOR));
    CHECK(g_app.sensor_bad[0]);
    CHECK(!g_app.sensor_bad[1]);
}

void test_hbridge_pins(void)
{
    fake_boot();
    hbridge_set(0, 500);
    CHECK(fake.pin[HAL_PIN_M1_IN1] && !fake.pin[HAL_PIN_M1_IN2]);
    CHECK_EQ(fake.pwm[0], 500);
    CHECK_EQ(fake_duty(0), 500);
    hbridge_set(0, -300);
    CHECK(!fake.pin[HAL_PIN_M1_IN1] && fake.pin[HAL_PIN_M1_IN2]);
    CHECK_EQ(fake_duty(0), -300);
    hbridge_set(0, 0); /* brake: both high */
    CHECK(fake.pin[HAL_PIN_M1_IN1] && fake.pin[HAL_PIN_M1_IN2]);
    CHECK_EQ(fake.pwm[0], 0);
    hbridge_coast(1);
    CHECK(!fake.pin[HAL_PIN_M2_IN1] && !fake.pin[HAL_PIN_M2_IN2]);
    hbridge_set(1, 2000); /* clamped */
    CHECK_EQ(fake.pwm[1], 1000);
    hbridge_standby();
    CHECK(!fake.pin[HAL_PIN_BRIDGE_STBY]);
    CHECK_EQ(fake_duty(1), 0);
    hbridge_enable();
    CHECK(fake.pin[HAL_PIN_BRIDGE_STBY]);
}

void test_link_format(void)
{
    char buf[64];
    link_format(buf, sizeof(buf), "a %d b %u c %x %s %c %%", (int32_t)-42, (uint32_t)7, (uint32_t)0x33, "ok", 'z');
    CHECK(strcmp(buf, "a -42 b 7 c 33 ok z %") == 0);
    link_format(buf, sizeof(buf), "%d", (int32_t)INT32_MIN);
    CHECK(strcmp(buf, "-2147483648") == 0);
    size_t n = link_format(buf, 5, "%s", "truncate me");
    CHECK(n == 4 && strcmp(buf, "trun") == 0);
}
