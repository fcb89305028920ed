/*
 * bench_firmware_tick.c - the firmware core on a small fake port, for counting
 * the instructions of app_tick() with callgrind (tests/bench/bench_firmware.py).
 *
 * The fake port is just enough for the core to run its real code paths: a UART
 * fed with host frames, two register-level LIS3DH responders on I2C whose
 * gravity vector tilts with the tendon (contact angle proportional to the
 * encoder), motors whose encoders follow the PWM duty and the H-bridge pins,
 * RAM config storage, a 1 ms tick clock. It is not the emulator's plant.
 *
 * Script: HELLO, telemetry at 1 kHz, CALIBRATE, then "idle" ticks (telemetry
 * only) and "loaded" ticks (telemetry at 1 kHz while SET_STATE transitions run
 * back and forth). callgrind collects inside bench_idle_tick / bench_loaded_tick
 * (each calls app_tick once). Prints what happened, so the bench can check that
 * transitions really ran.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "callgrind_compat.h"

#include "app.h"
#include "frame.h"
#include "hal.h"
#include "manduca_proto.h"

#define MECHS 2
#define PI_F 3.14159265f

/* ------------------------------------------------------------------ fake port */
static uint64_t s_us;
static uint8_t s_rx[4096];
static size_t s_rx_head, s_rx_tail;
static bool s_pins[HAL_PIN_COUNT];
static uint16_t s_pwm[MECHS];
static float s_enc[MECHS];
static uint8_t s_cfg[512];
static size_t s_cfg_len;
static frame_decoder_t s_host_dec;
static uint8_t s_tx[8192];
static size_t s_tx_len;
static uint32_t s_tx_bytes, s_telemetry, s_transitions_ok, s_transitions_bad, s_nacks, s_cal_ok;

typedef struct { uint8_t reg[0x40]; } accel_t;
static accel_t s_accel[MECHS];
static struct { bool busy; hal_i2c_status_t result; } s_i2c;

uint32_t hal_millis(void) { return (uint32_t)(s_us / 1000u); }
uint64_t hal_micros(void) { return s_us; }

size_t hal_uart_read(uint8_t *buf, size_t cap)
{
    size_t per_tick = 92;   /* 921600 baud: 92 bytes per ms */
    size_t n = 0;
    while (n < cap && n < per_tick && s_rx_tail < s_rx_head) {
        buf[n++] = s_rx[s_rx_tail++];
    }
    if (s_rx_tail == s_rx_head) {
        s_rx_tail = s_rx_head = 0;
    }
    return n;
}

size_t hal_uart_tx_free(void) { return 512; }

static void host_receive(const frame_t *f)
{
    if (f->msg_id == MSG_TELEMETRY) {
        s_telemetry++;
    } else if (f->msg_id == MSG_NACK) {
        s_nacks++;
        if (getenv("BENCH_DEBUG")) {
            fprintf(stderr, "NACK code %u request 0x%02x detail %u at %u ms\n", f->payload[0], f->payload[1],
                    (unsigned)(f->payload[3] | f->payload[4] << 8), hal_millis());
        }
    } else if (f->msg_id == MSG_LOG && getenv("BENCH_DEBUG")) {
        fprintf(stderr, "LOG %.*s\n", (int)f->payload[5], (const char *)&f->payload[6]);
    } else if (f->msg_id == MSG_CALIBRATION_DONE) {
        s_cal_ok += f->len > 0 && f->payload[0] == RESULT_OK;
    } else if (f->msg_id == MSG_TRANSITION_DONE) {
        if (f->len > 2 && f->payload[2] == RESULT_OK) {
            s_transitions_ok++;
        } else {
            s_transitions_bad++;
        }
    }
}

bool hal_uart_write(const uint8_t *buf, size_t len)
{
    if (s_tx_len + len > sizeof s_tx) {
        return false;
    }
    memcpy(&s_tx[s_tx_len], buf, len);
    s_tx_len += len;
    return true;
}

/* The host reads what the tick sent (outside app_tick, so not counted in it). */
static void host_read(void)
{
    frame_t f;
    s_tx_bytes += (uint32_t)s_tx_len;
    for (size_t i = 0; i < s_tx_len; i++) {
        if (frame_decoder_feed(&s_host_dec, s_tx[i], &f)) {
            host_receive(&f);
        }
    }
    s_tx_len = 0;
}

static void accel_sample(accel_t *a, float psi_deg)
{
    float r = psi_deg * PI_F / 180.0f;
    int16_t mg[3] = { (int16_t)lroundf(1000.0f * sinf(r)), 0, (int16_t)lroundf(1000.0f * cosf(r)) };
    a->reg[0x27] = 0x08;    /* STATUS_REG: ZYXDA */
    for (int i = 0; i < 3; i++) {
        uint16_t raw = (uint16_t)(int16_t)(mg[i] * 16);   /* HR +-2 g: 1 mg/digit, left-justified */
        a->reg[0x28 + 2 * i] = (uint8_t)raw;
        a->reg[0x29 + 2 * i] = (uint8_t)(raw >> 8);
    }
}

bool hal_i2c_start(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    if (s_i2c.busy) {
        return false;
    }
    s_i2c.busy = true;
    if (addr < 0x18 || addr > 0x19 || tx_len == 0) {
        s_i2c.result = HAL_I2C_NACK;
        return true;
    }
    accel_t *a = &s_accel[addr - 0x18];
    uint8_t sub = tx[0] & 0x7Fu;
    bool inc = (tx[0] & 0x80u) != 0;
    for (size_t i = 1; i < tx_len; i++) {
        a->reg[(sub + (inc ? i - 1 : 0)) & 0x3Fu] = tx[i];
    }
    for (size_t i = 0; i < rx_len; i++) {
        rx[i] = a->reg[(sub + (inc ? i : 0)) & 0x3Fu];
    }
    s_i2c.result = HAL_I2C_DONE;
    return true;
}

uint32_t hal_i2c_recoveries(void)
{
    return 0;
}

hal_i2c_status_t hal_i2c_poll(void)
{
    if (!s_i2c.busy) {
        return HAL_I2C_IDLE;
    }
    s_i2c.busy = false;
    return s_i2c.result;
}

void hal_gpio_write(hal_pin_t pin, bool level) { s_pins[pin] = level; }
void hal_pwm_set(uint8_t ch, uint16_t duty) { s_pwm[ch] = duty; }
int32_t hal_encoder_read(uint8_t ch) { return (int32_t)lroundf(s_enc[ch]); }
int16_t hal_motor_current_ma(uint8_t ch) { (void)ch; return INT16_MIN; }

bool hal_config_load(void *buf, size_t len)
{
    if (s_cfg_len != len) {
        return false;
    }
    memcpy(buf, s_cfg, len);
    return true;
}

bool hal_config_store(const void *buf, size_t len)
{
    if (len > sizeof s_cfg) {
        return false;
    }
    memcpy(s_cfg, buf, len);
    s_cfg_len = len;
    return true;
}

void hal_watchdog_kick(void) { }
uint32_t hal_reset_cause(void) { return HAL_RESET_PIN; }
const char *hal_board_name(void) { return "bench-fake"; }
void hal_board_serial(char *out, size_t cap) { snprintf(out, cap, "bench"); }
uint32_t hal_capabilities(void) { return 1u << CAPABILITY_ENCODERS; }

/* ------------------------------------------------------------------ fake plant */
static const hal_pin_t k_in1[MECHS] = { HAL_PIN_M1_IN1, HAL_PIN_M2_IN1 };
static const hal_pin_t k_in2[MECHS] = { HAL_PIN_M1_IN2, HAL_PIN_M2_IN2 };

static void plant_step(void)
{
    for (int m = 0; m < MECHS; m++) {
        int dir = (s_pins[k_in1[m]] && !s_pins[k_in2[m]]) ? 1 :
                  (!s_pins[k_in1[m]] && s_pins[k_in2[m]]) ? -1 : 0;
        if (!s_pins[HAL_PIN_BRIDGE_STBY]) {
            dir = 0;
        }
        s_enc[m] += (float)dir * (float)s_pwm[m] / 1000.0f * 10.0f;  /* counts per ms */
        float psi = s_enc[m] / 2800.0f * 30.0f;                      /* 30 deg over the stroke */
        accel_sample(&s_accel[m], psi);
    }
}

/* ------------------------------------------------------------------ host side */
static uint8_t s_seq;

static void host_send(uint8_t id, const uint8_t *payload, int len)
{
    uint8_t wire[FRAME_MAX_ENCODED];
    size_t n = frame_encode(id, ++s_seq, 0, payload, len < 0 ? 0u : (size_t)len, wire, sizeof wire);
    if (n > 0 && s_rx_head + n <= sizeof s_rx) {
        memcpy(&s_rx[s_rx_head], wire, n);
        s_rx_head += n;
    }
}

static void send_hello(void)
{
    msg_hello_t m = { MANDUCA_PROTO_VERSION, MANDUCA_SCHEMA_HASH };
    uint8_t p[MANDUCA_MAX_PAYLOAD];
    host_send(MSG_HELLO, p, msg_hello_encode(&m, p, sizeof p));
}

static void send_set_config(uint8_t param, uint8_t mech, float value)
{
    msg_set_config_t m = { param, mech, value };
    uint8_t p[MANDUCA_MAX_PAYLOAD];
    host_send(MSG_SET_CONFIG, p, msg_set_config_encode(&m, p, sizeof p));
}

static void send_set_state(uint8_t b1, uint8_t b2)
{
    msg_set_state_t m = { 2, { b1, b2, 0, 0 } };
    uint8_t p[MANDUCA_MAX_PAYLOAD];
    host_send(MSG_SET_STATE, p, msg_set_state_encode(&m, p, sizeof p));
}

/* ------------------------------------------------------------------ ticks */
static void step(void)
{
    s_us += 1000u;
    plant_step();
    if (s_us % 100000u == 0) {
        host_send(MSG_HEARTBEAT, NULL, 0);
    }
}

__attribute__((noinline)) void bench_setup_tick(void) { step(); app_tick(); host_read(); }
__attribute__((noinline)) void bench_idle_tick(void) { step(); app_tick(); host_read(); }

/* Under callgrind each loaded tick ends a profile part of its own. */
__attribute__((noinline)) void bench_loaded_tick(void)
{
    step();
    app_tick();
    CALLGRIND_DUMP_STATS;
    host_read();
}

int main(int argc, char **argv)
{
    int idle = argc > 1 ? atoi(argv[1]) : 500;
    int loaded = argc > 2 ? atoi(argv[2]) : 2000;
    frame_decoder_init(&s_host_dec);
    for (int m = 0; m < MECHS; m++) {
        s_accel[m].reg[0x0F] = 0x33;   /* WHO_AM_I */
    }
    app_init();
    send_hello();
    send_set_config(CFG_TELEMETRY_RATE, 0, 1000.0f);
    for (int i = 0; i < 3000; i++) {
        if (i == 300) {
            host_send(MSG_CALIBRATE, NULL, 0);   /* once the sensors have data */
        }
        bench_setup_tick();
    }
    CALLGRIND_DUMP_STATS;
    for (int i = 0; i < idle; i++) {
        bench_idle_tick();
    }
    CALLGRIND_DUMP_STATS;
    uint32_t tel_idle = s_telemetry;
    uint32_t done = 0;
    send_set_state(1, 1);
    for (int i = 0; i < loaded; i++) {
        if (s_transitions_ok + s_transitions_bad != done) {
            done = s_transitions_ok + s_transitions_bad;
            send_set_state(done % 2 ? 0 : 1, done % 2 ? 0 : 1);   /* back and forth */
        }
        bench_loaded_tick();
    }
    printf("calibrated=%u telemetry_before=%u telemetry_loaded=%u transitions_ok=%u "
           "transitions_failed=%u nacks=%u tx_bytes=%u idle_ticks=%d loaded_ticks=%d\n",
           s_cal_ok, tel_idle, s_telemetry - tel_idle, s_transitions_ok, s_transitions_bad,
           s_nacks, s_tx_bytes, idle, loaded);
    return 0;
}
