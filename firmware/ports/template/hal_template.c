/*
 * hal_template.c - a port that compiles and does nothing: the porting guide.
 * Copy this file to firmware/ports/<board>/, fill in every function (the
 * comment above each says what a real port must do), and call app_init() and
 * app_tick() from the board's main loop (see main() at the end).
 *
 * Rules for a port (hal.h): interrupt handlers only queue (UART bytes, the
 * millisecond tick, I2C completion); nothing here blocks or busy-waits; the
 * core runs only from app_init()/app_tick() in thread context.
 */
#include "app.h"
#include "hal.h"

/* A 1 kHz timer interrupt increments this (SysTick on a Cortex-M). */
static volatile uint32_t s_ms;

/* Return the millisecond counter (a 32-bit read is atomic on Cortex-M). */
uint32_t hal_millis(void)
{
    return s_ms;
}

/* Return microseconds: a 64-bit software extension of a free-running 32-bit
 * timer (handle the wrap), or ms * 1000 + the SysTick fraction. Monotonic. */
uint64_t hal_micros(void)
{
    return (uint64_t)s_ms * 1000u;
}

/* Copy up to cap bytes from the RX ring that the UART RX interrupt (or DMA)
 * fills; never wait. Count ring overruns somewhere the port can report. */
size_t hal_uart_read(uint8_t *buf, size_t cap)
{
    (void)buf;
    (void)cap;
    return 0;
}

/* Free bytes in the TX ring right now. */
size_t hal_uart_tx_free(void)
{
    return 0;
}

/* Copy all len bytes into the TX ring and enable the TXE interrupt (or start
 * DMA); if they do not all fit, copy nothing and return false. */
bool hal_uart_write(const uint8_t *buf, size_t len)
{
    (void)buf;
    (void)len;
    return false;
}

/* Start a write of tx, then (rx_len > 0) a repeated-start read into rx, at
 * the 7-bit addr, driven by the I2C event/error interrupts or DMA; return
 * false if a transfer is already running. Arm a timeout (e.g. 5 ms): a stuck
 * bus must end as HAL_I2C_TIMEOUT (and the port should recover the bus:
 * nine SCL pulses, peripheral reset). */
bool hal_i2c_start(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    (void)addr;
    (void)tx;
    (void)tx_len;
    (void)rx;
    (void)rx_len;
    return true;
}

/* Report the transfer's state; after DONE/NACK/TIMEOUT has been read once,
 * the bus is IDLE again. A board without the sensors answers NACK. */
hal_i2c_status_t hal_i2c_poll(void)
{
    return HAL_I2C_NACK;
}

/* Count each time the bus was found held (SDA low after a reset, a locked BUSY flag) and
 * freed by clocking SCL and a STOP; see ports/stm32f411/i2c.c for a full recovery. */
uint32_t hal_i2c_recoveries(void)
{
    return 0;
}

/* Drive the H-bridge direction/standby/LED pin (board.h maps hal_pin_t to a GPIO). */
void hal_gpio_write(hal_pin_t pin, bool level)
{
    (void)pin;
    (void)level;
}

/* Set the PWM compare of channel ch (0 = motor 1) to duty/1000 of the period
 * (20 kHz or more, above hearing; the TB6612 takes up to 100 kHz). */
void hal_pwm_set(uint8_t ch, uint16_t duty_permille)
{
    (void)ch;
    (void)duty_permille;
}

/* Quadrature count of motor ch (a timer in encoder mode, extended to 32 bits
 * in software), signed so that + is tendon winding (swap A/B if it is not). */
int32_t hal_encoder_read(uint8_t ch)
{
    (void)ch;
    return 0;
}

/* Motor current from an ADC, or INT16_MIN when the board does not sense it. */
int16_t hal_motor_current_ma(uint8_t ch)
{
    (void)ch;
    return INT16_MIN;
}

/* Copy the stored configuration (a flash sector, a file) into buf; false when
 * nothing is stored. The core checks magic, version and CRC itself. */
bool hal_config_load(void *buf, size_t len)
{
    (void)buf;
    (void)len;
    return false;
}

/* Erase, write and read back len bytes; false on any error. Called only with
 * the motors stopped; keep the hardware watchdog fed if the erase is long. */
bool hal_config_store(const void *buf, size_t len)
{
    (void)buf;
    (void)len;
    return false;
}

/* Reload the hardware watchdog (IWDG: write 0xAAAA to its key register). */
void hal_watchdog_kick(void)
{
}

/* Read (and then clear) the reset flags: HAL_RESET_WATCHDOG, _BROWNOUT, _PIN. */
uint32_t hal_reset_cause(void)
{
    return HAL_RESET_PIN;
}

/* A short board name, e.g. "nucleo-f411re". */
const char *hal_board_name(void)
{
    return "template";
}

/* The MCU's unique id as hex text, NUL-terminated, at most cap - 1 chars. */
void hal_board_serial(char *out, size_t cap)
{
    if (cap > 0u) {
        out[0] = '\0';
    }
}

/* Capability bits (schema enum capability) this board provides. */
uint32_t hal_capabilities(void)
{
    return 0u;
}

/* The port's main loop: clocks, pins, peripherals, then the core. */
int hal_template_main(void)
{
    app_init();
    uint32_t last = hal_millis();
    for (;;) {
        uint32_t now = hal_millis();
        if (now != last) { /* one app_tick per millisecond; sleep (WFI) in between */
            last++;
            app_tick();
        }
    }
}
