/*
 * fake_hal.c - the test port (see fake_hal.h).
 */
#include "fake_hal.h"

#include <math.h>
#include <string.h>

#include "app.h"
#include "frame.h"

fake_t fake;
cap_frame_t fake_frames[FAKE_MAX_FRAMES];
size_t fake_nframes;
static frame_decoder_t s_host_dec;
static size_t s_tx_seen;

#define COUNTS_PER_MM 200.0

/* ------------------------------------------------------------------ plant */

static double urand(void)
{
    fake.rng = fake.rng * 1664525u + 1013904223u;
    return (double)(fake.rng >> 8) / (double)(1u << 24);
}

int fake_duty(int ch)
{
    if (!fake.pin[HAL_PIN_BRIDGE_STBY]) {
        return 0;
    }
    bool in1 = fake.pin[ch == 0 ? HAL_PIN_M1_IN1 : HAL_PIN_M2_IN1];
    bool in2 = fake.pin[ch == 0 ? HAL_PIN_M1_IN2 : HAL_PIN_M2_IN2];
    if (in1 && !in2) {
        return fake.pwm[ch];
    }
    if (!in1 && in2) {
        return -(int)fake.pwm[ch];
    }
    return 0;
}

double fake_psi_abs(int m)
{
    const fake_accel_t *a = &fake.accel[m];
    if (a->psi_override) {
        return a->psi_abs_deg;
    }
    const fake_motor_t *mo = &fake.motor[m];
    double mm = mo->enc / COUNTS_PER_MM;
    return mo->rest_deg + mo->deg_per_mm * (mm > 0 ? mm : 0);
}

static void plant_step(void)
{
    for (int ch = 0; ch < 2; ch++) {
        fake_motor_t *mo = &fake.motor[ch];
        if (!mo->stalled) {
            mo->enc += (mo->leads_swapped ? -1.0 : 1.0) * mo->counts_per_ms * fake_duty(ch) / 1000.0;
        }
    }
}

/* ------------------------------------------------------------------ LIS3DH model */

static void accel_fill_out(fake_accel_t *a, int m)
{
    double psi = fake_psi_abs(m) + (a->noise_deg > 0 ? (2 * urand() - 1) * a->noise_deg : 0);
    double r = psi * 3.14159265358979 / 180.0;
    double g = 1000.0 * a->scale_g;
    int16_t v[3] = {(int16_t)lround(g * sin(r)), 0, (int16_t)lround(g * cos(r))};
    for (int i = 0; i < 3; i++) {
        uint16_t raw = (uint16_t)(int16_t)(v[i] * 16); /* 12-bit left-justified */
        a->regs[0x28 + 2 * i] = (uint8_t)(raw & 0xFF);
        a->regs[0x29 + 2 * i] = (uint8_t)(raw >> 8);
    }
    a->regs[0x27] = 0x08 | 0x07; /* ZYXDA, XYZ new */
}

static void accel_transfer(int m)
{
    fake_accel_t *a = &fake.accel[m];
    if (fake.i2c_tx_len == 0) {
        return;
    }
    uint8_t sub = fake.i2c_tx[0];
    bool inc = (sub & 0x80) != 0;
    uint8_t reg = sub & 0x7F;
    a->regs[0x0F] = a->who_am_i;
    for (size_t i = 1; i < fake.i2c_tx_len; i++) { /* writes */
        if (reg < 64) {
            a->regs[reg] = fake.i2c_tx[i];
        }
        a->writes++;
        if (inc) {
            reg++;
        }
    }
    if (fake.i2c_rx_len > 0) {
        a->reads++;
        accel_fill_out(a, m);
        for (size_t i = 0; i < fake.i2c_rx_len; i++) {
            fake.i2c_rx[i] = reg < 64 ? a->regs[reg] : 0;
            if (inc) {
                reg++;
            }
        }
    }
}

/* ------------------------------------------------------------------ HAL */

uint32_t hal_millis(void) { return fake.ms; }
uint64_t hal_micros(void) { return (uint64_t)fake.ms * 1000u; }

size_t hal_uart_read(uint8_t *buf, size_t cap)
{
    size_t n = 0;
    while (n < cap && fake.rx_head < fake.rx_len) {
        buf[n++] = fake.rx[fake.rx_head++];
    }
    if (fake.rx_head == fake.rx_len) {
        fake.rx_head = fake.rx_len = 0;
    }
    return n;
}

size_t hal_uart_tx_free(void)
{
    size_t room = FAKE_TX_CAP - fake.tx_len;
    return room < fake.tx_free_limit ? room : fake.tx_free_limit;
}

bool hal_uart_write(const uint8_t *buf, size_t len)
{
    if (len > hal_uart_tx_free()) {
        return false;
    }
    memcpy(fake.tx + fake.tx_len, buf, len);
    fake.tx_len += len;
    return true;
}

bool hal_i2c_start(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    if (fake.i2c_state == HAL_I2C_BUSY) {
        return false;
    }
    fake.i2c_starts++;
    fake.i2c_dev = (addr == 0x18) ? 0 : (addr == 0x19) ? 1 : -1;
    fake.i2c_tx = tx;
    fake.i2c_tx_len = tx_len;
    fake.i2c_rx = rx;
    fake.i2c_rx_len = rx_len;
    fake.i2c_start_ms = fake.ms;
    fake.i2c_state = HAL_I2C_BUSY;
    return true;
}

uint32_t hal_i2c_recoveries(void)
{
    return fake.i2c_recoveries;
}

hal_i2c_status_t hal_i2c_poll(void)
{
    if (fake.i2c_state != HAL_I2C_BUSY) {
        return HAL_I2C_IDLE;
    }
    int d = fake.i2c_dev;
    fake.i2c_state = HAL_I2C_IDLE;
    if (d < 0 || !fake.accel[d].present || fake.accel[d].nack) {
        return HAL_I2C_NACK;
    }
    if (fake.accel[d].hang) {
        if (fake.ms - fake.i2c_start_ms < 5u) {
            fake.i2c_state = HAL_I2C_BUSY;
            return HAL_I2C_BUSY;
        }
        return HAL_I2C_TIMEOUT;
    }
    accel_transfer(d);
    return HAL_I2C_DONE;
}

void hal_gpio_write(hal_pin_t pin, bool level)
{
    if (pin < HAL_PIN_COUNT) {
        fake.pin[pin] = level;
    }
}

void hal_pwm_set(uint8_t ch, uint16_t duty_permille)
{
    if (ch < 2) {
        fake.pwm[ch] = duty_permille;
    }
}

int32_t hal_encoder_read(uint8_t ch)
{
    if (ch >= 2) {
        return 0;
    }
    long c = lround(fake.motor[ch].enc);
    return (int32_t)(fake.motor[ch].enc_reversed ? -c : c);
}

int16_t hal_motor_current_ma(uint8_t ch)
{
    (void)ch;
    return INT16_MIN;
}

bool hal_config_load(void *buf, size_t len)
{
    if (!fake.cfg_present || fake.cfg_len != len) {
        return false;
    }
    memcpy(buf, fake.cfg, len);
    return true;
}

bool hal_config_store(const void *buf, size_t len)
{
    fake.stores++;
    fake.ms += fake.store_stall_ms;
    if (fake.store_fail || len > sizeof(fake.cfg)) {
        return false;
    }
    memcpy(fake.cfg, buf, len);
    fake.cfg_len = len;
    fake.cfg_present = true;
    return true;
}

void hal_watchdog_kick(void) { fake.kicks++; }
uint32_t hal_reset_cause(void) { return fake.reset_cause; }
const char *hal_board_name(void) { return "unit-test"; }

void hal_board_serial(char *out, size_t cap)
{
    strncpy(out, "fake-0001", cap);
    if (cap) {
        out[cap - 1] = '\0';
    }
}

uint32_t hal_capabilities(void) { return fake.capabilities; }

/* ------------------------------------------------------------------ harness */

extern size_t th_mark;

void fake_clear_frames(void)
{
    fake_nframes = 0;
    th_mark = 0;
}

static void fake_defaults(void)
{
    memset(&fake, 0, sizeof(fake));
    fake.ms = 1000;
    fake.tx_free_limit = FAKE_TX_CAP;
    fake.i2c_dev = -1;
    fake.rng = 12345u;
    fake.capabilities = 1u << 0; /* encoders */
    fake.reset_cause = HAL_RESET_PIN;
    for (int m = 0; m < 2; m++) {
        fake.accel[m].present = true;
        fake.accel[m].who_am_i = 0x33;
        fake.accel[m].scale_g = 1.0;
        fake.motor[m].counts_per_ms = 20.0; /* 0.1 mm/ms at full duty */
        fake.motor[m].rest_deg = 2.0;
        fake.motor[m].deg_per_mm = 2.0;
    }
}

void fake_reboot(void)
{
    fake.tx_len = 0;
    fake.rx_len = fake.rx_head = 0;
    s_tx_seen = 0;
    frame_decoder_init(&s_host_dec);
    fake_clear_frames();
    fake.i2c_state = HAL_I2C_IDLE;
    app_init();
}

void fake_boot(void)
{
    fake_defaults();
    fake_reboot();
}

void fake_run(uint32_t n)
{
    for (uint32_t i = 0; i < n; i++) {
        fake.ms++;
        plant_step();
        app_tick();
    }
}

void fake_send_raw(const uint8_t *bytes, size_t len)
{
    if (fake.rx_len + len <= FAKE_RX_CAP) {
        memcpy(fake.rx + fake.rx_len, bytes, len);
        fake.rx_len += len;
    }
}

void fake_send(uint8_t msg_id, uint8_t seq, const uint8_t *payload, size_t len)
{
    uint8_t out[FRAME_MAX_ENCODED];
    size_t n = frame_encode(msg_id, seq, 0, payload, len, out, sizeof(out));
    fake_send_raw(out, n);
}

size_t fake_collect(void)
{
    size_t got = 0;
    frame_t f;
    for (; s_tx_seen < fake.tx_len; s_tx_seen++) {
        if (frame_decoder_feed(&s_host_dec, fake.tx[s_tx_seen], &f) && fake_nframes < FAKE_MAX_FRAMES) {
            cap_frame_t *c = &fake_frames[fake_nframes++];
            c->msg_id = f.msg_id;
            c->seq = f.seq;
            c->flags = f.flags;
            c->len = f.len;
            memcpy(c->payload, f.payload, f.len);
            c->ms = fake.ms;
            got++;
        }
    }
    if (s_tx_seen == fake.tx_len && fake.tx_len > FAKE_TX_CAP / 2) { /* keep room */
        fake.tx_len = 0;
        s_tx_seen = 0;
    }
    return got;
}

const cap_frame_t *fake_last(uint8_t msg_id)
{
    fake_collect();
    for (size_t i = fake_nframes; i > 0; i--) {
        if (fake_frames[i - 1].msg_id == msg_id) {
            return &fake_frames[i - 1];
        }
    }
    return NULL;
}

size_t fake_count(uint8_t msg_id)
{
    fake_collect();
    size_t n = 0;
    for (size_t i = 0; i < fake_nframes; i++) {
        n += fake_frames[i].msg_id == msg_id;
    }
    return n;
}
