/*
 * lis3dh.c - LIS3DH accelerometer driver: a per-sensor state machine
 * (PROBE -> CONFIGURE -> VERIFY -> RUN, RETRY_WAIT after a fault) and a bus
 * scheduler that runs one I2C transfer at a time. Never blocks: a transfer is
 * started in one tick and its result is read in a later one.
 */
#include "lis3dh.h"

#include "hal.h"

static const uint8_t k_ctrl[4] = {
    LIS3DH_CTRL1_ODR_400HZ | LIS3DH_CTRL1_XYZ_EN, /* CTRL_REG1 */
    0x00u,                                         /* CTRL_REG2: high-pass off */
    0x00u,                                         /* CTRL_REG3: no interrupts */
    LIS3DH_CTRL4_BDU | LIS3DH_CTRL4_FS_2G | LIS3DH_CTRL4_HR, /* CTRL_REG4 */
};

void lis3dh_init(lis3dh_t *s, uint8_t addr, uint32_t now_ms)
{
    *s = (lis3dh_t){0};
    s->addr = addr;
    s->state = LIS3DH_ST_PROBE;
    s->next_ms = now_ms;
    s->last_sample_ms = now_ms;
}

void lis3dh_bus_init(lis3dh_bus_t *bus, lis3dh_t *devs, uint8_t count)
{
    *bus = (lis3dh_bus_t){0};
    bus->dev = devs;
    bus->count = count;
    bus->owner = -1;
}

static bool due(uint32_t now_ms, uint32_t at_ms)
{
    return (int32_t)(now_ms - at_ms) >= 0;
}

static void enter_fault(lis3dh_t *s, lis3dh_fault_t f, uint32_t now_ms)
{
    s->fault = f;
    s->ready = false;
    s->have_sample = false;
    s->errors = 0;
    s->state = LIS3DH_ST_RETRY_WAIT;
    s->next_ms = now_ms + LIS3DH_RETRY_MS;
}

static void on_error(lis3dh_t *s, lis3dh_fault_t f, uint32_t now_ms)
{
    if (s->fault != LIS3DH_FAULT_NONE || ++s->errors >= LIS3DH_ERR_FAULT_LIMIT) {
        enter_fault(s, f, now_ms);
        return;
    }
    s->next_ms = now_ms; /* retry at once: one glitch is tolerated */
}

static void on_sample(lis3dh_t *s, uint32_t now_ms)
{
    if ((s->rx[0] & LIS3DH_STATUS_ZYXDA) == 0u) {
        return;
    }
    for (int i = 0; i < 3; i++) {
        int16_t raw = (int16_t)(uint16_t)((uint16_t)s->rx[2 + 2 * i] << 8 | s->rx[1 + 2 * i]);
        s->sample_mg[i] = (int16_t)(raw / 16); /* 12-bit left-justified, 1 mg/digit */
    }
    s->have_sample = true;
    s->last_sample_ms = now_ms;
}

static void on_done(lis3dh_t *s, uint32_t now_ms)
{
    s->errors = 0;
    switch (s->state) {
    case LIS3DH_ST_PROBE:
        s->who_am_i = s->rx[0];
        if (s->who_am_i != LIS3DH_WHO_AM_I_VALUE) {
            enter_fault(s, LIS3DH_FAULT_WHO_AM_I, now_ms);
            return;
        }
        s->state = LIS3DH_ST_CONFIGURE;
        s->next_ms = now_ms;
        return;
    case LIS3DH_ST_CONFIGURE:
        s->state = LIS3DH_ST_VERIFY;
        s->next_ms = now_ms;
        return;
    case LIS3DH_ST_VERIFY:
        for (int i = 0; i < 4; i++) {
            if (s->rx[i] != k_ctrl[i]) {
                enter_fault(s, LIS3DH_FAULT_CONFIG, now_ms);
                return;
            }
        }
        s->state = LIS3DH_ST_RUN;
        s->fault = LIS3DH_FAULT_NONE;
        s->ready = true;
        s->last_sample_ms = now_ms;
        s->next_ms = now_ms;
        return;
    case LIS3DH_ST_RUN:
        on_sample(s, now_ms);
        return;
    case LIS3DH_ST_RETRY_WAIT:
        return;
    }
}

/* Build the transfer the sensor's state needs; returns the rx length. */
static size_t prepare(lis3dh_t *s, size_t *tx_len)
{
    if (s->state == LIS3DH_ST_RETRY_WAIT) {
        s->state = LIS3DH_ST_PROBE;
    }
    switch (s->state) {
    case LIS3DH_ST_PROBE:
        s->tx[0] = LIS3DH_REG_WHO_AM_I;
        *tx_len = 1;
        return 1;
    case LIS3DH_ST_CONFIGURE:
        s->tx[0] = LIS3DH_REG_CTRL_REG1 | LIS3DH_AUTO_INCREMENT;
        for (int i = 0; i < 4; i++) {
            s->tx[1 + i] = k_ctrl[i];
        }
        *tx_len = 5;
        return 0;
    case LIS3DH_ST_VERIFY:
        s->tx[0] = LIS3DH_REG_CTRL_REG1 | LIS3DH_AUTO_INCREMENT;
        *tx_len = 1;
        return 4;
    default: /* RUN */
        s->tx[0] = LIS3DH_REG_STATUS | LIS3DH_AUTO_INCREMENT;
        *tx_len = 1;
        return 7;
    }
}

static void finish_transfer(lis3dh_bus_t *bus, uint32_t now_ms)
{
    hal_i2c_status_t st = hal_i2c_poll();
    lis3dh_t *s = &bus->dev[bus->owner];
    if (st == HAL_I2C_BUSY || st == HAL_I2C_IDLE) {
        if (now_ms - bus->started_ms < LIS3DH_XFER_TIMEOUT_MS) {
            return;
        }
        st = HAL_I2C_TIMEOUT; /* the HAL never finished it */
    }
    bus->owner = -1;
    if (st == HAL_I2C_DONE) {
        on_done(s, now_ms);
        return;
    }
    bus->errors++;
    on_error(s, st == HAL_I2C_NACK ? LIS3DH_FAULT_NACK : LIS3DH_FAULT_TIMEOUT, now_ms);
}

static void check_stale(lis3dh_t *s, uint32_t now_ms)
{
    if (s->state == LIS3DH_ST_RUN && now_ms - s->last_sample_ms > LIS3DH_STALE_MS) {
        enter_fault(s, LIS3DH_FAULT_STALE, now_ms);
    }
}

static void start_next(lis3dh_bus_t *bus, uint32_t now_ms)
{
    for (uint8_t k = 0; k < bus->count; k++) {
        uint8_t i = (uint8_t)((bus->next + k) % bus->count);
        lis3dh_t *s = &bus->dev[i];
        if (!due(now_ms, s->next_ms)) {
            continue;
        }
        size_t tx_len = 0;
        size_t rx_len = prepare(s, &tx_len);
        bus->next = (uint8_t)((i + 1u) % bus->count);
        if (!hal_i2c_start(s->addr, s->tx, tx_len, rx_len ? s->rx : NULL, rx_len)) {
            bus->errors++;
            on_error(s, LIS3DH_FAULT_TIMEOUT, now_ms); /* bus still held by a lost transfer */
            return;
        }
        bus->owner = (int8_t)i;
        bus->started_ms = now_ms;
        if (s->state == LIS3DH_ST_RUN) {
            s->next_ms = now_ms + LIS3DH_SAMPLE_PERIOD_MS; /* period from start to start */
        }
        bus->xfers++;
        return;
    }
}

void lis3dh_bus_step(lis3dh_bus_t *bus, uint32_t now_ms)
{
    if (bus->owner >= 0) {
        finish_transfer(bus, now_ms);
    }
    for (uint8_t i = 0; i < bus->count; i++) {
        check_stale(&bus->dev[i], now_ms);
    }
    if (bus->owner < 0) {
        start_next(bus, now_ms);
    }
}

void lis3dh_bus_resume(lis3dh_bus_t *bus, uint32_t now_ms)
{
    for (uint8_t i = 0; i < bus->count; i++) {
        lis3dh_t *s = &bus->dev[i];
        s->last_sample_ms = now_ms;
        if (s->state == LIS3DH_ST_RUN && due(now_ms, s->next_ms)) {
            s->next_ms = now_ms;
        }
    }
    if (bus->owner >= 0) {
        bus->started_ms = now_ms; /* its own timeout, from now */
    }
}

bool lis3dh_take_sample(lis3dh_t *s, int16_t out_mg[3])
{
    if (!s->have_sample) {
        return false;
    }
    for (int i = 0; i < 3; i++) {
        out_mg[i] = s->sample_mg[i];
    }
    s->have_sample = false;
    return true;
}

const char *lis3dh_fault_name(lis3dh_fault_t f)
{
    switch (f) {
    case LIS3DH_FAULT_NONE: return "ok";
    case LIS3DH_FAULT_NACK: return "I2C NACK";
    case LIS3DH_FAULT_TIMEOUT: return "I2C timeout";
    case LIS3DH_FAULT_WHO_AM_I: return "wrong WHO_AM_I";
    case LIS3DH_FAULT_CONFIG: return "config readback";
    case LIS3DH_FAULT_STALE: return "no new data";
    }
    return "?";
}
