/*
 * hal_sim.c - hal.h for the emulator (see sim_port.h for the emulator side).
 *
 * Time comes from the emulator's tick; the UART is two rings (the emulator
 * fills RX at the baud rate and drains TX at the baud rate); an I2C transfer
 * is answered by a register-level device model and reports BUSY until its bus
 * time (9 clocks per byte plus start/stop) has passed; GPIO and PWM are latched
 * for the plant's H-bridge model; encoders and current come from the plant;
 * the configuration lives in a file (and a RAM copy that survives resets).
 */
#include "sim_port.h"

#include <stdio.h>
#include <string.h>

#include "generated/manduca_proto.h"

/* ------------------------------------------------------------------ state */

typedef struct {
    uint8_t buf[SIMPORT_TX_RING];
    size_t head, tail; /* head = next write, tail = next read; size power of two not needed */
    size_t count;
} ring_t;

static struct {
    uint64_t now_us, boot_us;
    uint32_t reset_cause;
    uint8_t rx_mem[SIMPORT_RX_RING];
    size_t rx_head, rx_tail, rx_count;
    ring_t tx;
    bool pins[HAL_PIN_COUNT];
    uint16_t pwm[SIMPORT_CHANNELS];
    int32_t encoder[SIMPORT_CHANNELS];
    int16_t current_ma[SIMPORT_CHANNELS];
    /* I2C */
    simport_i2c_fn i2c_fn;
    void *i2c_ctx;
    double i2c_hz;
    hal_i2c_status_t i2c_status;
    hal_i2c_status_t i2c_result;
    uint64_t i2c_done_us;
    uint32_t i2c_transfers;
    bool i2c_held;               /* a device holds SDA low (the bus, not the MCU: a reset leaves it) */
    uint8_t i2c_release_clocks;  /* 1..9: it lets go after that many SCL clocks; 0: only when released */
    bool i2c_suspect;            /* the port recovers the bus before its next start (boot, failure) */
    bool i2c_suspect_error;      /* ... after a failure, so the recovery counts */
    uint32_t i2c_recoveries;     /* hal_i2c_recoveries(), since the MCU's reset */
    /* watchdog */
    uint64_t kick_us;
    /* identity */
    char serial[25];
    /* config */
    char config_path[512];
    uint8_t config_ram[SIMPORT_CONFIG_MAX];
    size_t config_len;
    bool config_loaded;
} s;

/* ------------------------------------------------------------------ emulator side */

void simport_reset(uint64_t now_us, uint32_t reset_cause)
{
    s.now_us = s.boot_us = s.kick_us = now_us;
    s.reset_cause = reset_cause;
    s.rx_head = s.rx_tail = s.rx_count = 0;
    s.tx.head = s.tx.tail = s.tx.count = 0;
    memset(s.pins, 0, sizeof s.pins);
    memset(s.pwm, 0, sizeof s.pwm);
    memset(s.encoder, 0, sizeof s.encoder);
    memset(s.current_ma, 0, sizeof s.current_ma);
    s.i2c_status = HAL_I2C_IDLE;
    s.i2c_suspect = true;        /* as the STM32 port: the first start checks the bus */
    s.i2c_suspect_error = false;
    s.i2c_recoveries = 0;
    s.config_loaded = false;
}

void simport_set_time(uint64_t now_us) { s.now_us = now_us; }

void simport_set_i2c(simport_i2c_fn fn, void *ctx, double bus_hz)
{
    s.i2c_fn = fn;
    s.i2c_ctx = ctx;
    s.i2c_hz = bus_hz > 1000.0 ? bus_hz : 1000.0;
}

void simport_set_i2c_stuck(bool stuck, uint8_t release_clocks)
{
    s.i2c_held = stuck;
    s.i2c_release_clocks = stuck && release_clocks <= SIMPORT_I2C_RECOVERY_PULSES ? release_clocks : 0u;
}

bool simport_i2c_held(void) { return s.i2c_held; }

void simport_i2c_step(void)
{
    if (s.i2c_status == HAL_I2C_BUSY && s.now_us >= s.i2c_done_us) s.i2c_status = s.i2c_result;
}

size_t simport_rx_free(void) { return SIMPORT_RX_RING - s.rx_count; }

size_t simport_rx_push(const uint8_t *buf, size_t len)
{
    size_t n = 0;
    while (n < len && s.rx_count < SIMPORT_RX_RING) {
        s.rx_mem[s.rx_head] = buf[n++];
        s.rx_head = (s.rx_head + 1u) % SIMPORT_RX_RING;
        s.rx_count++;
    }
    return n;
}

size_t simport_tx_pop(uint8_t *buf, size_t cap)
{
    size_t n = 0;
    while (n < cap && s.tx.count > 0) {
        buf[n++] = s.tx.buf[s.tx.tail];
        s.tx.tail = (s.tx.tail + 1u) % SIMPORT_TX_RING;
        s.tx.count--;
    }
    return n;
}

bool simport_pin(hal_pin_t pin) { return (unsigned)pin < HAL_PIN_COUNT ? s.pins[pin] : false; }

uint16_t simport_pwm(uint8_t ch) { return ch < SIMPORT_CHANNELS ? s.pwm[ch] : 0; }

void simport_set_encoder(uint8_t ch, int32_t count)
{
    if (ch < SIMPORT_CHANNELS) s.encoder[ch] = count;
}

void simport_set_current_ma(uint8_t ch, int16_t ma)
{
    if (ch < SIMPORT_CHANNELS) s.current_ma[ch] = ma;
}

void simport_set_config_path(const char *path)
{
    if (!path) path = "";
    snprintf(s.config_path, sizeof s.config_path, "%s", path);
}

void simport_clear_config_ram(void) { s.config_len = 0; }

bool simport_config_was_loaded(void) { return s.config_loaded; }

uint32_t simport_watchdog_age_ms(void) { return (uint32_t)((s.now_us - s.kick_us) / 1000u); }

void simport_set_serial(const char *serial) { snprintf(s.serial, sizeof s.serial, "%s", serial); }

uint32_t simport_i2c_transfers(void) { return s.i2c_transfers; }

/* ------------------------------------------------------------------ hal.h: time */

uint32_t hal_millis(void) { return (uint32_t)((s.now_us - s.boot_us) / 1000u); }

uint64_t hal_micros(void) { return s.now_us - s.boot_us; }

/* ------------------------------------------------------------------ hal.h: UART */

size_t hal_uart_read(uint8_t *buf, size_t cap)
{
    size_t n = 0;
    while (n < cap && s.rx_count > 0) {
        buf[n++] = s.rx_mem[s.rx_tail];
        s.rx_tail = (s.rx_tail + 1u) % SIMPORT_RX_RING;
        s.rx_count--;
    }
    return n;
}

size_t hal_uart_tx_free(void) { return SIMPORT_TX_RING - s.tx.count; }

bool hal_uart_write(const uint8_t *buf, size_t len)
{
    if (len > hal_uart_tx_free()) return false;
    for (size_t i = 0; i < len; i++) {
        s.tx.buf[s.tx.head] = buf[i];
        s.tx.head = (s.tx.head + 1u) % SIMPORT_TX_RING;
    }
    s.tx.count += len;
    return true;
}

/* ------------------------------------------------------------------ hal.h: I2C */

/* The STM32 port's bus recovery (ports/stm32f411/i2c.c) at the transfer level: a held
 * SDA is clocked (at most 9 pulses); a device that lets go within them frees the bus. */
static bool bus_recover(void)
{
    bool wrong = s.i2c_suspect_error || s.i2c_held;
    if (s.i2c_held && s.i2c_release_clocks > 0u) s.i2c_held = false;
    if (s.i2c_held) {
        s.i2c_suspect = s.i2c_suspect_error = true;
        return false;
    }
    s.i2c_suspect = s.i2c_suspect_error = false;
    if (wrong) s.i2c_recoveries++;
    return true;
}

uint32_t hal_i2c_recoveries(void) { return s.i2c_recoveries; }

bool hal_i2c_start(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    if (s.i2c_status == HAL_I2C_BUSY) return false;
    s.i2c_status = HAL_I2C_BUSY;
    s.i2c_transfers++;
    uint64_t recovery_us = 0;
    if (s.i2c_suspect || s.i2c_held) { /* BUSY set (SDA held) or in doubt: recover first */
        recovery_us = SIMPORT_I2C_RECOVERY_US;
        if (!bus_recover()) { /* still held: the transfer cannot start */
            s.i2c_done_us = s.now_us + recovery_us;
            s.i2c_result = HAL_I2C_TIMEOUT;
            return true;
        }
    }
    bool ack = s.i2c_fn && addr < 0x80u && s.i2c_fn(s.i2c_ctx, addr, tx, tx_len, rx, rx_len);
    /* bus time: start + address + bytes (9 clocks each), a repeated start +
     * address for the read part, stop; a NACK ends after the address byte */
    double clocks = ack ? 2.0 + 9.0 * (1.0 + (double)tx_len) + (rx_len ? 1.0 + 9.0 * (1.0 + (double)rx_len) : 0.0)
                        : 2.0 + 9.0;
    s.i2c_done_us = s.now_us + recovery_us + (uint64_t)(clocks * 1e6 / s.i2c_hz) + 1u;
    s.i2c_result = ack ? HAL_I2C_DONE : HAL_I2C_NACK;
    return true;
}

hal_i2c_status_t hal_i2c_poll(void)
{
    hal_i2c_status_t st = s.i2c_status;
    if (st == HAL_I2C_DONE || st == HAL_I2C_NACK || st == HAL_I2C_TIMEOUT) s.i2c_status = HAL_I2C_IDLE;
    return st;
}

/* ------------------------------------------------------------------ hal.h: motors */

void hal_gpio_write(hal_pin_t pin, bool level)
{
    if ((unsigned)pin < HAL_PIN_COUNT) s.pins[pin] = level;
}

void hal_pwm_set(uint8_t ch, uint16_t duty_permille)
{
    if (ch < SIMPORT_CHANNELS) s.pwm[ch] = duty_permille > 1000u ? 1000u : duty_permille;
}

int32_t hal_encoder_read(uint8_t ch) { return ch < SIMPORT_CHANNELS ? s.encoder[ch] : 0; }

int16_t hal_motor_current_ma(uint8_t ch) { return ch < SIMPORT_CHANNELS ? s.current_ma[ch] : INT16_MIN; }

/* ------------------------------------------------------------------ hal.h: config */

static bool file_load(void *buf, size_t len)
{
    FILE *f = fopen(s.config_path, "rb");
    if (!f) return false;
    size_t n = fread(buf, 1, len, f);
    fclose(f);
    return n == len;
}

static bool file_store(const void *buf, size_t len)
{
    char tmp[sizeof s.config_path + 8];
    snprintf(tmp, sizeof tmp, "%s.tmp", s.config_path);
    FILE *f = fopen(tmp, "wb");
    if (!f) return false;
    bool ok = fwrite(buf, 1, len, f) == len;
    ok = (fclose(f) == 0) && ok;
    return ok && rename(tmp, s.config_path) == 0;
}

bool hal_config_load(void *buf, size_t len)
{
    bool ok;
    if (s.config_path[0]) ok = file_load(buf, len);
    else {
        ok = s.config_len == len && len <= SIMPORT_CONFIG_MAX;
        if (ok) memcpy(buf, s.config_ram, len);
    }
    s.config_loaded = ok;
    return ok;
}

bool hal_config_store(const void *buf, size_t len)
{
    if (len > SIMPORT_CONFIG_MAX) return false;
    if (s.config_path[0] && !file_store(buf, len)) return false;
    memcpy(s.config_ram, buf, len);
    s.config_len = len;
    return true;
}

/* ------------------------------------------------------------------ hal.h: board */

void hal_watchdog_kick(void) { s.kick_us = s.now_us; }

uint32_t hal_reset_cause(void) { return s.reset_cause; }

const char *hal_board_name(void) { return "hil-sim"; }

void hal_board_serial(char *out, size_t cap)
{
    if (!out || cap == 0) return;
    snprintf(out, cap, "%s", s.serial[0] ? s.serial : "sim-0");
}

uint32_t hal_capabilities(void)
{
    return (1u << CAPABILITY_ENCODERS) | (1u << CAPABILITY_CURRENT_SENSE) | (1u << CAPABILITY_CONFIG_FLASH) |
           (1u << CAPABILITY_TELEMETRY_1KHZ) | (1u << CAPABILITY_EMULATED);
}
