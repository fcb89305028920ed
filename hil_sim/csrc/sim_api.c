/*
 * sim_api.c - the emulator loop: plant + sensors + sim port + the real firmware
 * core, in lockstep at 1 kHz (API and units in sim_api.h).
 */
#include "sim_api.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "app.h"
#include "generated/manduca_proto.h"
#include "hal.h"
#include "lis3dh_model.h"
#include "plant.h"
#include "sim_debug.h"
#include "sim_port.h"

#define LIS3DH_ADDR_REAR 0x18u
#define LIS3DH_ADDR_FRONT 0x19u

typedef struct {
    uint8_t buf[SIM_WIRE_CAP];
    size_t head, tail, count;
} wire_t;

static struct {
    bool ready;
    sim_params_t p;
    uint64_t seed;
    uint64_t t_us;
    uint64_t ticks;
    plant_t plant;
    lis3dh_model_t accel[SIM_MECHS];
    wire_t to_dev, to_host;
    double byte_budget;
    uint32_t brownout_left_ms;
    uint32_t hang_left_ms;     /* test hook: the firmware is stuck (no app_tick) */
    uint32_t faults;
    uint32_t resets;
    uint32_t reset_cause;
    uint32_t rx_overruns, tx_dropped;
} g;

/* ------------------------------------------------------------------ wires */

static size_t wire_put(wire_t *w, const uint8_t *buf, size_t len)
{
    size_t n = 0;
    while (n < len && w->count < SIM_WIRE_CAP) {
        w->buf[w->head] = buf[n++];
        w->head = (w->head + 1u) % SIM_WIRE_CAP;
        w->count++;
    }
    return n;
}

static size_t wire_get(wire_t *w, uint8_t *buf, size_t cap)
{
    size_t n = 0;
    while (n < cap && w->count > 0) {
        buf[n++] = w->buf[w->tail];
        w->tail = (w->tail + 1u) % SIM_WIRE_CAP;
        w->count--;
    }
    return n;
}

static void wire_clear(wire_t *w) { w->head = w->tail = w->count = 0; }

/* ------------------------------------------------------------------ devices on the I2C bus */

static bool i2c_devices(void *ctx, uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    (void)ctx;
    if (addr == LIS3DH_ADDR_REAR) return lis3dh_model_transfer(&g.accel[0], tx, tx_len, rx, rx_len);
    if (addr == LIS3DH_ADDR_FRONT) return lis3dh_model_transfer(&g.accel[1], tx, tx_len, rx, rx_len);
    return false;
}

/* ------------------------------------------------------------------ reset */

static void apply_factory_defaults(void)
{
    for (uint8_t m = 0; m < SIM_MECHS; m++) {
        uint8_t mech = (uint8_t)(m + 1u);
        (void)app_set_param(CFG_MECH_TYPE, mech, (float)g.p.mech_type[m]);
        (void)app_set_param(CFG_PSI_STAR, mech, (float)g.p.psi_star_deg[m]);
        (void)app_set_param(CFG_PREFERRED_DIR, mech, (float)g.p.preferred_dir[m]);
        (void)app_set_param(CFG_TENDON_TRAVEL, mech, (float)g.p.tendon_travel_mm[m]);
    }
}

/* the MCU boots: port state cleared, encoder counters restart, the core starts */
static void mcu_boot(uint32_t cause)
{
    simport_reset(g.t_us, cause);
    plant_encoder_reset(&g.plant);
    g.reset_cause = cause;
    app_init();
    if (g.p.apply_factory_defaults && !simport_config_was_loaded()) apply_factory_defaults();
}

/* ------------------------------------------------------------------ API */

void sim_default_params(sim_params_t *p)
{
    if (p) plant_default_params(p);
}

size_t sim_params_size(void) { return sizeof(sim_params_t); }

size_t sim_truth_size(void) { return sizeof(sim_truth_t); }

int sim_init(const sim_params_t *p, uint64_t seed)
{
    if (!p || plant_check_params(p) != SIM_OK) return SIM_E_ARG;
    g.ready = false;
    g.p = *p;
    g.seed = seed;
    g.t_us = 0;
    g.ticks = 0;
    g.byte_budget = 0.0;
    g.brownout_left_ms = 0;
    g.hang_left_ms = 0;
    g.faults = 0;
    g.resets = 0;
    g.rx_overruns = g.tx_dropped = 0;
    wire_clear(&g.to_dev);
    wire_clear(&g.to_host);
    plant_init(&g.plant, p, seed);
    for (int m = 0; m < SIM_MECHS; m++)
        lis3dh_model_init(&g.accel[m], seed ^ (0x4C495333ull + (uint64_t)m * 0x1000193ull), p->accel_noise_g);
    simport_set_i2c(i2c_devices, NULL, p->i2c_hz);
    simport_set_i2c_stuck(false, 0);
    simport_clear_config_ram(); /* a new robot: nothing stored unless the config file has it */
    char serial[25];
    snprintf(serial, sizeof serial, "sim-%016llx", (unsigned long long)seed);
    simport_set_serial(serial);
    mcu_boot(HAL_RESET_PIN);
    g.ready = true;
    return SIM_OK;
}

static void drive_from_pins(plant_drive_t *d)
{
    d->stby = simport_pin(HAL_PIN_BRIDGE_STBY);
    d->in1[0] = simport_pin(HAL_PIN_M1_IN1);
    d->in2[0] = simport_pin(HAL_PIN_M1_IN2);
    d->in1[1] = simport_pin(HAL_PIN_M2_IN1);
    d->in2[1] = simport_pin(HAL_PIN_M2_IN2);
    for (uint8_t ch = 0; ch < SIM_MECHS; ch++) d->pwm_permille[ch] = simport_pwm(ch);
}

static void sensors_step(void)
{
    for (int m = 0; m < SIM_MECHS; m++) {
        double a[3];
        plant_accel_g(&g.plant, m, a);
        lis3dh_model_update(&g.accel[m], g.t_us, a);
    }
}

/* bytes move at the baud rate: 10 bits per byte (8N1) */
static void uart_step(bool mcu_running)
{
    g.byte_budget += g.p.baud / 10.0 / 1000.0;
    size_t n = (size_t)g.byte_budget;
    g.byte_budget -= (double)n;
    uint8_t chunk[256];
    size_t left = n;
    while (left > 0) {
        size_t k = wire_get(&g.to_dev, chunk, left < sizeof chunk ? left : sizeof chunk);
        if (k == 0) break;
        size_t took = mcu_running ? simport_rx_push(chunk, k) : 0;
        g.rx_overruns += (uint32_t)(k - took);
        left -= k;
    }
    left = n;
    while (mcu_running && left > 0) {
        size_t k = simport_tx_pop(chunk, left < sizeof chunk ? left : sizeof chunk);
        if (k == 0) break;
        size_t put = wire_put(&g.to_host, chunk, k);
        g.tx_dropped += (uint32_t)(k - put);
        left -= k;
    }
}

static void encoders_to_port(void)
{
    for (uint8_t m = 0; m < SIM_MECHS; m++) {
        simport_set_encoder(m, g.plant.motor[m].count_read);
        double ma = g.plant.motor[m].current_a * 1000.0;
        if (ma > 32767.0) ma = 32767.0;
        if (ma < -32767.0) ma = -32767.0;
        simport_set_current_ma(m, (int16_t)lround(ma));
    }
}

static void tick_in_reset(void)
{
    plant_drive_t off;
    memset(&off, 0, sizeof off); /* GPIO reset state: inputs low, STBY low = coast */
    plant_step(&g.plant, &off);
    sensors_step();
    uart_step(false);
    if (--g.brownout_left_ms == 0) {
        g.faults &= ~SIM_FAULT_BROWNOUT;
        g.resets++;
        for (int m = 0; m < SIM_MECHS; m++) lis3dh_model_reset_regs(&g.accel[m]); /* they browned out too */
        mcu_boot(HAL_RESET_BROWNOUT);
    }
}

static void tick_running(void)
{
    plant_drive_t d;
    drive_from_pins(&d);
    plant_step(&g.plant, &d);
    encoders_to_port();
    sensors_step();
    uart_step(true);
    simport_i2c_step();
    if (g.hang_left_ms > 0) g.hang_left_ms--;
    else app_tick();
    if (simport_watchdog_age_ms() > (uint32_t)g.p.watchdog_ms) {
        g.resets++;
        g.hang_left_ms = 0;
        mcu_boot(HAL_RESET_WATCHDOG);
    }
}

int64_t sim_run(uint32_t ticks)
{
    if (!g.ready) return SIM_E_STATE;
    for (uint32_t i = 0; i < ticks; i++) {
        g.t_us += 1000u;
        g.ticks++;
        simport_set_time(g.t_us);
        if (g.brownout_left_ms > 0) tick_in_reset();
        else tick_running();
    }
    return (int64_t)ticks;
}

uint64_t sim_time_us(void) { return g.t_us; }

size_t sim_host_write(const uint8_t *buf, size_t len)
{
    if (!buf) return 0;
    return wire_put(&g.to_dev, buf, len);
}

size_t sim_host_read(uint8_t *buf, size_t cap)
{
    if (!buf) return 0;
    return wire_get(&g.to_host, buf, cap);
}

int sim_truth(sim_truth_t *out)
{
    if (!out) return SIM_E_ARG;
    if (!g.ready) return SIM_E_STATE;
    memset(out, 0, sizeof *out);
    plant_truth(&g.plant, out);
    out->t_s = (double)g.t_us * 1e-6;
    out->device_t_s = g.brownout_left_ms > 0 ? 0.0 : (double)hal_micros() * 1e-6;
    out->faults = g.faults | (simport_i2c_held() ? SIM_FAULT_I2C_STUCK : 0u);
    out->resets = g.resets;
    out->reset_cause = g.reset_cause;
    out->ticks = g.ticks;
    out->uart_rx_overruns = g.rx_overruns;
    out->uart_tx_dropped = g.tx_dropped;
    out->i2c_transfers = simport_i2c_transfers();
    out->led = simport_pin(HAL_PIN_LED) ? 1 : 0;
    return SIM_OK;
}

static void clear_mech_faults(int m)
{
    lis3dh_model_t *a = &g.accel[m];
    a->nack = a->stuck = false;
    a->bias_g = a->extra_noise_g = 0.0;
    g.plant.motor[m].loss_fraction = 0.0;
    g.plant.motor[m].stalled = false;
    g.plant.motor[m].leads_swapped = false;
    g.plant.motor[m].encoder_reversed = false;
    g.faults &= ~(0xFFu << (8 * m));
}

int sim_inject(int kind, int mech, double value)
{
    if (!g.ready) return SIM_E_STATE;
    bool needs_mech = (kind >= SIM_INJ_ACCEL_NACK && kind <= SIM_INJ_MOTOR_STALL) ||
                      kind == SIM_INJ_ENCODER_REVERSED || kind == SIM_INJ_MOTOR_REVERSED;
    if (needs_mech && (mech < 0 || mech >= SIM_MECHS)) return SIM_E_ARG;
    if (!isfinite(value)) return SIM_E_ARG;
    switch (kind) {
    case SIM_INJ_ACCEL_NACK: g.accel[mech].nack = true; g.faults |= SIM_FAULT_ACCEL_NACK(mech); break;
    case SIM_INJ_ACCEL_STUCK: g.accel[mech].stuck = true; g.faults |= SIM_FAULT_ACCEL_STUCK(mech); break;
    case SIM_INJ_ACCEL_BIAS:
        if (fabs(value) > 16.0) return SIM_E_ARG;
        g.accel[mech].bias_g = value;
        g.faults |= SIM_FAULT_ACCEL_BIAS(mech);
        break;
    case SIM_INJ_ACCEL_NOISE:
        if (value < 0.0 || value > 16.0) return SIM_E_ARG;
        g.accel[mech].extra_noise_g = value;
        g.faults |= SIM_FAULT_ACCEL_NOISE(mech);
        break;
    case SIM_INJ_ENCODER_LOSS:
        if (value < 0.0 || value > 1.0) return SIM_E_ARG;
        g.plant.motor[mech].loss_fraction = value;
        g.faults |= SIM_FAULT_ENCODER_LOSS(mech);
        break;
    case SIM_INJ_MOTOR_STALL: g.plant.motor[mech].stalled = true; g.faults |= SIM_FAULT_MOTOR_STALL(mech); break;
    case SIM_INJ_ENCODER_REVERSED:
        g.plant.motor[mech].encoder_reversed = true;
        g.faults |= SIM_FAULT_ENCODER_REVERSED(mech);
        break;
    case SIM_INJ_MOTOR_REVERSED:
        g.plant.motor[mech].leads_swapped = true;
        g.faults |= SIM_FAULT_MOTOR_REVERSED(mech);
        break;
    case SIM_INJ_BROWNOUT:
        g.brownout_left_ms = (uint32_t)g.p.brownout_ms;
        g.faults |= SIM_FAULT_BROWNOUT;
        break;
    case SIM_INJ_I2C_STUCK: /* value = SCL clocks until the device lets go (0 = until clear) */
        if (value < 0.0 || value > SIMPORT_I2C_RECOVERY_PULSES || value != floor(value)) return SIM_E_ARG;
        simport_set_i2c_stuck(true, (uint8_t)value);
        break;
    case SIM_INJ_CLEAR:
        if (mech >= SIM_MECHS) return SIM_E_ARG;
        if (mech < 0) {
            for (int m = 0; m < SIM_MECHS; m++) clear_mech_faults(m);
            simport_set_i2c_stuck(false, 0);
        } else {
            clear_mech_faults(mech);
        }
        break;
    default: return SIM_E_ARG;
    }
    return SIM_OK;
}

int sim_set_surface(int surface, const double mu[SIM_MAT_COUNT], double mu_lateral_df)
{
    if (!g.ready) return SIM_E_STATE;
    if (!mu || surface < 0 || surface > SIM_SURFACE_CUSTOM || !(mu_lateral_df >= 0 && mu_lateral_df <= 3))
        return SIM_E_ARG;
    for (int i = 0; i < SIM_MAT_COUNT; i++)
        if (!(mu[i] >= 0 && mu[i] <= 3)) return SIM_E_ARG;
    for (int i = 0; i < SIM_MAT_COUNT; i++) g.p.mu[i] = g.plant.p.mu[i] = mu[i];
    g.p.mu_lateral_df = g.plant.p.mu_lateral_df = mu_lateral_df;
    g.p.surface = g.plant.p.surface = surface;
    return SIM_OK;
}

int sim_set_supply(double volts)
{
    if (!g.ready) return SIM_E_STATE;
    if (!(volts > 0.0 && volts <= 30.0)) return SIM_E_ARG;
    g.p.supply_v = g.plant.p.supply_v = volts;
    return SIM_OK;
}

int sim_set_config_path(const char *path)
{
    if (path && strlen(path) >= 500) return SIM_E_ARG;
    simport_set_config_path(path);
    return SIM_OK;
}

int sim_set_param(uint8_t param, uint8_t mech, float value)
{
    if (!g.ready) return SIM_E_STATE;
    if (g.brownout_left_ms > 0) return SIM_E_STATE;
    return app_set_param(param, mech, value) ? SIM_OK : SIM_E_PARAM;
}

/* ------------------------------------------------------------------ test-only (sim_debug.h) */

int sim_debug_i2c(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    if (!g.ready) return SIM_E_STATE;
    if ((tx_len && !tx) || (rx_len && !rx) || tx_len > 64 || rx_len > 64) return SIM_E_ARG;
    return i2c_devices(NULL, addr, tx, tx_len, rx, rx_len) ? 0 : -1;
}

int sim_debug_accel(int mech, double out[3])
{
    if (!g.ready) return SIM_E_STATE;
    if (mech < 0 || mech >= SIM_MECHS || !out) return SIM_E_ARG;
    plant_accel_g(&g.plant, mech, out);
    return SIM_OK;
}

int sim_debug_hang(uint32_t ms)
{
    if (!g.ready) return SIM_E_STATE;
    g.hang_left_ms = ms;
    return SIM_OK;
}

uint32_t sim_debug_accel_samples(int mech)
{
    return (g.ready && mech >= 0 && mech < SIM_MECHS) ? g.accel[mech].samples : 0u;
}

int sim_debug_plant(double *out, int n)
{
    if (!g.ready) return SIM_E_STATE;
    if (!out || n < 0) return SIM_E_ARG;
    const plant_t *pl = &g.plant;
    double v[25];
    int k = 0;
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->s_mm[m];
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->tendon_mode[m];
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->tension_a[m];
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->tension_m[m];
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->wound_mm[m];
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->psi[m] * 57.29577951308232;
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->normal[m];
    for (int m = 0; m < SIM_MECHS; m++) v[k++] = pl->alpha[m];
    v[k++] = pl->pending_rel[0];
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 3; j++) v[k++] = pl->qhat[i][j];
    v[k++] = pl->plan_dy;
    v[k++] = pl->plan_dphi;
    int w = n < k ? n : k;
    for (int i = 0; i < w; i++) out[i] = v[i];
    return w;
}
