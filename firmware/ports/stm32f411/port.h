/*
 * port.h - what the files of the STM32F411 port share (not seen by the core).
 */
#ifndef MANDUCA_STM32F411_PORT_H
#define MANDUCA_STM32F411_PORT_H

#include <stdbool.h>
#include <stdint.h>

#include "board.h"

/* Which clock the tree ended up on (clock.c). */
typedef enum {
    CLOCK_HSI = 0,      /* PLL failed: HSI 16 MHz directly */
    CLOCK_PLL_HSI,      /* HSE missing: PLL from HSI */
    CLOCK_PLL_HSE,      /* the plan: PLL from the ST-Link's 8 MHz */
} clock_source_t;

typedef struct {
    clock_source_t source;
    uint32_t sysclk_hz;
    uint32_t pclk1_hz;     /* APB1: USART2, I2C1 */
    uint32_t tim_apb1_hz;  /* timers on APB1: TIM3, TIM5 */
    uint32_t tim_apb2_hz;  /* timers on APB2: TIM1 */
} clock_info_t;

/* reset, before anything else: clock tree with bounded waits and fallbacks. */
void port_clock_init(void);
const clock_info_t *port_clock_info(void);

/* reset: SysTick at 1 kHz; the handler counts milliseconds and raises the tick flag. */
void port_systick_init(void);
/* main loop: true once per elapsed millisecond (consumes the flag); *missed = ticks lost. */
bool port_tick_take(uint32_t *missed);
/* flash_config: add milliseconds that passed while the flash stalled the core. */
void port_time_add_stalled_ms(uint32_t ms);

void port_uart_init(void);
/* main loop, QEMU build only: move queued TX bytes to the data register (no TXE IRQ there). */
void port_uart_tx_pump(void);

void port_i2c_init(void);

/* What the I2C1 recovery did since reset (i2c.c; read with a debugger or the host tests). */
typedef struct {
    uint32_t recoveries;         /* bus found held (or after a timeout/error) and freed: STATUS */
    uint32_t recovery_failures;  /* SDA or SCL still held after the recovery sequence */
    uint32_t spurious_berr;      /* BERR flags cleared and ignored (ES0287) */
    uint32_t ev_storms;          /* event-interrupt storms ended (BTF held with SCL low) */
} port_i2c_stats_t;
extern volatile port_i2c_stats_t g_port_i2c_stats;

void port_motor_init(void);
/* main loop, every tick: extend the 16-bit encoder counters. */
void port_encoder_update(void);
/* faults: PWM off, bridge in standby; callable from any context. */
void port_motor_safe(void);

void port_watchdog_init(void);
/* reset: latch RCC_CSR's reset flags and clear them. */
void port_reset_cause_latch(void);

/* cycle counter: DWT on the board, SysTick counts in the QEMU build (see clock.c). */
void port_cycles_init(void);
uint32_t port_cycles_now(void);
uint32_t port_cycles_per_ms(void);

/* How long app_tick() takes, in port_cycles_now() units (read with a debugger, or
 * with QEMU's monitor by tests/bench/bench_firmware.py). */
typedef struct {
    uint32_t ticks;      /* app_tick() calls measured */
    uint32_t last;       /* cycles of the last call */
    uint32_t max;        /* longest call */
    uint32_t sum_lo;     /* sum of all calls, 64-bit */
    uint32_t sum_hi;
    uint32_t overruns;   /* ticks that passed while app_tick() ran */
} port_tick_stats_t;
extern volatile port_tick_stats_t g_port_tick_stats;

#endif /* MANDUCA_STM32F411_PORT_H */
