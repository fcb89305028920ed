/*
 * hal.h - the contract between the portable firmware core and a port.
 *
 * The core (firmware/core, firmware/drivers) includes this header and nothing
 * vendor-specific. A port (firmware/ports/stm32f411, firmware/ports/sim,
 * firmware/ports/template) implements every function below.
 *
 * Execution model
 *   - The port calls app_init() once after reset, then app_tick() once per
 *     millisecond from thread context (its main loop), never from an interrupt.
 *   - Interrupt handlers only queue: UART bytes into the RX ring, the tick
 *     counter, I2C transfer completion. The core drains the queues in app_tick().
 *   - No function here blocks or busy-waits. Everything that takes time on the
 *     bus (I2C) is started, then polled from a later tick.
 *
 * Each prototype is preceded by one line saying who calls it, when, and from
 * which context ("core, tick" = from app_init()/app_tick() in thread context).
 */
#ifndef MANDUCA_HAL_H
#define MANDUCA_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------------ core entry points */

/* port, once after reset and clock setup, thread context: initialise the core. */
void app_init(void);

/* port, every 1 ms, thread context: run one control step of the core. */
void app_tick(void);

/* ------------------------------------------------------------------ time */

/* core, any context: milliseconds since reset (wraps after 49.7 days). */
uint32_t hal_millis(void);

/* core, any context: microseconds since reset, monotonic, 64-bit. */
uint64_t hal_micros(void);

/* ------------------------------------------------------------------ host link (UART) */

/* core, tick: move up to cap bytes that the RX interrupt queued into buf; returns the count. */
size_t hal_uart_read(uint8_t *buf, size_t cap);

/* core, tick: bytes of free space in the TX queue right now. */
size_t hal_uart_tx_free(void);

/* core, tick: queue len bytes for transmission; all or nothing, false if they do not fit. */
bool hal_uart_write(const uint8_t *buf, size_t len);

/* ------------------------------------------------------------------ I2C (accelerometers) */

typedef enum {
    HAL_I2C_IDLE = 0,  /* no transfer started since the last result was read */
    HAL_I2C_BUSY,      /* transfer in progress */
    HAL_I2C_DONE,      /* transfer finished, rx holds the data */
    HAL_I2C_NACK,      /* the address or a byte was not acknowledged */
    HAL_I2C_TIMEOUT,   /* the bus did not finish in time (stuck SDA, no pull-ups) */
} hal_i2c_status_t;

/* core, tick: start a write of tx_len bytes then (if rx_len > 0) a repeated-start read of
 * rx_len bytes at 7-bit address addr; buffers must stay valid until the transfer ends.
 * Returns false if a transfer is already in progress. */
bool hal_i2c_start(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len);

/* core, tick: state of the last started transfer; reading DONE/NACK/TIMEOUT returns the bus to IDLE. */
hal_i2c_status_t hal_i2c_poll(void);

/* core, tick (GET_STATUS): bus recoveries since reset, i.e. times the port found the bus held
 * (SDA low, BUSY locked) at a start or after a timeout and freed it (STATUS.i2c_recoveries). */
uint32_t hal_i2c_recoveries(void);

/* ------------------------------------------------------------------ motors (H-bridge pins) */

typedef enum {
    HAL_PIN_M1_IN1 = 0, /* H-bridge channel A direction input 1 (mechanism 1, rear) */
    HAL_PIN_M1_IN2,     /* H-bridge channel A direction input 2 */
    HAL_PIN_M2_IN1,     /* H-bridge channel B direction input 1 (mechanism 2, front) */
    HAL_PIN_M2_IN2,     /* H-bridge channel B direction input 2 */
    HAL_PIN_BRIDGE_STBY,/* H-bridge standby: low = both outputs off */
    HAL_PIN_LED,        /* status LED */
    HAL_PIN_COUNT
} hal_pin_t;

/* core, tick: drive an output pin high (true) or low. */
void hal_gpio_write(hal_pin_t pin, bool level);

/* core, tick: set PWM channel ch (0 = motor 1, 1 = motor 2) to duty in 0..1000 per mille. */
void hal_pwm_set(uint8_t ch, uint16_t duty_permille);

/* core, tick: quadrature count of motor ch (0 = motor 1) since reset; + = tendon winding. */
int32_t hal_encoder_read(uint8_t ch);

/* core, tick: motor ch current in mA, or INT16_MIN when the board does not sense current. */
int16_t hal_motor_current_ma(uint8_t ch);

/* ------------------------------------------------------------------ configuration storage */

/* core, app_init: copy len bytes of the stored configuration into buf; false if none is stored. */
bool hal_config_load(void *buf, size_t len);

/* core, tick (only while the motors are stopped): store len bytes; false on a write/verify error. */
bool hal_config_store(const void *buf, size_t len);

/* ------------------------------------------------------------------ board */

/* core, tick: feed the hardware watchdog (IWDG on the board, a counter in the sim). */
void hal_watchdog_kick(void);

/* core, app_init: why the last reset happened (HAL_RESET_* bits). */
uint32_t hal_reset_cause(void);
#define HAL_RESET_WATCHDOG (1u << 0) /* the hardware watchdog expired */
#define HAL_RESET_BROWNOUT (1u << 1) /* supply dipped below the brownout threshold */
#define HAL_RESET_PIN      (1u << 2) /* reset pin or power-on */

/* core, app_init: board name, e.g. "nucleo-f411re" or "hil-sim". */
const char *hal_board_name(void);

/* core, app_init: unique board id as text (at most cap-1 chars, NUL-terminated). */
void hal_board_serial(char *out, size_t cap);

/* core, app_init: capability bits the port provides (schema enum capability). */
uint32_t hal_capabilities(void);

#ifdef __cplusplus
}
#endif

#endif /* MANDUCA_HAL_H */
