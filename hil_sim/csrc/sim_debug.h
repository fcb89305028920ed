/* sim_debug.h - test-only entry points of libmanduca_sim.so (not part of the
 * runner's API in sim_api.h): talk to the sensor models on the emulated I2C bus
 * directly, and read what a sensor feels. tests/hil_sim/test_plant_lis3dh.py uses
 * them to check the LIS3DH model register by register. */
#ifndef HIL_SIM_SIM_DEBUG_H
#define HIL_SIM_SIM_DEBUG_H

#include <stddef.h>
#include <stdint.h>

/* One I2C transfer on the emulated bus, at once (no bus timing): 0 = ACK, -1 = NACK,
 * SIM_E_STATE before sim_init, SIM_E_ARG on bad buffers. */
int sim_debug_i2c(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len);

/* Specific force at mechanism m's accelerometer (sensor axes, g), before noise. */
int sim_debug_accel(int mech, double out[3]);

/* The firmware hangs for ms: app_tick is not called (nor the watchdog kicked); the
 * emulated IWDG resets the MCU after watchdog_ms. 0 = no hang. */
int sim_debug_hang(uint32_t ms);

/* Samples the LIS3DH model of mechanism m has latched since sim_init. */
uint32_t sim_debug_accel_samples(int mech);

/* Internal plant state for history studies: fills out[0..n) with, in order,
 * s_mm[2], tendon_mode[2], tension_a[2], tension_m[2], wound_mm[2], psi_deg[2],
 * normal[2], alpha[2], pending chord change, qhat[0][3], qhat[1][3], plan_dy (mm),
 * plan_dphi (rad); returns how many were written (<= 25), SIM_E_STATE before sim_init. */
int sim_debug_plant(double *out, int n);

#endif
