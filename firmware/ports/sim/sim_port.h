/*
 * sim_port.h - the emulator side of the sim port (firmware/ports/sim).
 *
 * hal_sim.c implements hal.h for the firmware core; this header is what the
 * emulator (hil_sim/csrc/sim_api.c) uses to play the hardware around it:
 * the tick and clock, the UART "wire" (RX ring filled by the emulated RX
 * interrupt, TX ring drained at the baud rate), the I2C bus (transfers are
 * handed to a device callback and complete after their bus time), the pin and
 * PWM levels the H-bridge sees, the encoder and current the plant reports,
 * the config storage file, the watchdog counter and the reset cause.
 *
 * Everything is static state sized at compile time; nothing allocates.
 */
#ifndef MANDUCA_SIM_PORT_H
#define MANDUCA_SIM_PORT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal.h"

#define SIMPORT_RX_RING 1024u   /* device RX ring (what the RX interrupt fills) */
#define SIMPORT_TX_RING 4096u   /* device TX ring (hal_uart_write) */
#define SIMPORT_CONFIG_MAX 1024u
#define SIMPORT_CHANNELS 2u

/* An I2C device model: perform the transfer at once; false = NACK. */
typedef bool (*simport_i2c_fn)(void *ctx, uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx,
                               size_t rx_len);

/* MCU reset: clear rings, pins, PWM, the I2C bus and the watchdog; the device
 * clock restarts at 0 (boot_us = the emulator's time now). */
void simport_reset(uint64_t now_us, uint32_t reset_cause);

/* Emulator time now (us since sim_init); the device clock is now - boot. */
void simport_set_time(uint64_t now_us);

/* Complete an I2C transfer whose bus time has passed (call each tick before app_tick). */
void simport_i2c_step(void);
void simport_set_i2c(simport_i2c_fn fn, void *ctx, double bus_hz);

/* A stuck bus (a device holds SDA low). The port recovers the bus as the STM32 port does
 * (9 SCL clocks, STOP, re-initialise) at its first start after reset, at a start that finds
 * the bus held, and after a failure; a recovery takes SIMPORT_I2C_RECOVERY_US. A device
 * with release_clocks 1..9 lets go within those clocks (a read cut short by a reset): the
 * recovery frees the bus and the transfer goes on. With 0 it holds SDA until released
 * (stuck = false): until then every transfer ends with HAL_I2C_TIMEOUT after the failed
 * recovery. It is the bus, not the MCU: an MCU reset leaves it held. */
#define SIMPORT_I2C_RECOVERY_PULSES 9u
#define SIMPORT_I2C_RECOVERY_US 130u   /* 9 clocks at 100 kHz, START + STOP, re-initialise */
void simport_set_i2c_stuck(bool stuck, uint8_t release_clocks);
/* The device still holds SDA (a recovery frees one with release_clocks). */
bool simport_i2c_held(void);

/* Emulated RX interrupt: queue host bytes into the RX ring; returns bytes taken
 * (the rest would be an overrun: the caller counts them). */
size_t simport_rx_push(const uint8_t *buf, size_t len);
size_t simport_rx_free(void);

/* Emulated TX shift register: take up to cap bytes that the UART has sent. */
size_t simport_tx_pop(uint8_t *buf, size_t cap);

/* Pin / PWM levels the H-bridge sees. */
bool simport_pin(hal_pin_t pin);
uint16_t simport_pwm(uint8_t ch);

/* Plant -> port: encoder counter registers and current sense. */
void simport_set_encoder(uint8_t ch, int32_t count);
void simport_set_current_ma(uint8_t ch, int16_t ma);

/* Config storage: file path (NULL/"" = RAM only). The RAM copy survives resets. */
void simport_set_config_path(const char *path);
void simport_clear_config_ram(void);
bool simport_config_was_loaded(void);  /* hal_config_load found a stored blob since reset */

/* Watchdog: ms since the last kick (or since reset). */
uint32_t simport_watchdog_age_ms(void);

/* Identity. */
void simport_set_serial(const char *serial);

uint32_t simport_i2c_transfers(void);

#endif /* MANDUCA_SIM_PORT_H */
