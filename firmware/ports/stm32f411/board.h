/*
 * board.h - the whole pin map and clock plan of the Nucleo-F411RE build.
 *
 * Wiring (Arduino header names of the Nucleo-64 in brackets):
 *
 *   ST-Link VCP   USART2 TX PA2, RX PA3 (AF7), 921600 baud 8N1
 *   LED LD2       PA5 [D13]
 *   LIS3DH x2     I2C1 SCL PB8 [D15], SDA PB9 [D14] (AF4, open drain, 4.7k pull-ups
 *                 on the sensor boards); rear (mechanism 1) SDO=0 -> 0x18,
 *                 front (mechanism 2) SDO=1 -> 0x19
 *   TB6612FNG     PWMA  PA8  [D7]  TIM1_CH1 (AF1)   motor 1 (rear)
 *                 PWMB  PA9  [D8]  TIM1_CH2 (AF1)   motor 2 (front)
 *                 AIN1  PA10 [D2], AIN2 PC7 [D9]    motor 1 direction
 *                 BIN1  PB5  [D4], BIN2 PB4 [D5]    motor 2 direction
 *                 STBY  PB10 [D6]                   low = both outputs off
 *   encoder 1     TIM3 CH1 PA6 [D12], CH2 PA7 [D11] (AF2), motor 1
 *   encoder 2     TIM5 CH1 PA0 [A0],  CH2 PA1 [A1]  (AF2), motor 2
 *
 * Positive duty (IN1 high, IN2 low) winds the tendon and the encoders count
 * as wired. Motor leads or encoder A/B wired the other way are fixed in the
 * configuration, not here: mechN.motor_polarity / mechN.encoder_sign = -1
 * (`manduca selftest` says which; the core applies them, motor.h).
 *
 * Clocks: HSE bypass 8 MHz from the ST-Link MCO -> PLL (M=4, N=100, P=2) ->
 * SYSCLK 100 MHz, AHB 100, APB1 50 (timers 100), APB2 100. If HSE does not
 * come up in time the PLL runs from HSI 16 MHz (M=8) to the same 100 MHz; if
 * the PLL does not lock, the core runs on HSI 16 MHz with APB1 = APB2 = 16 MHz.
 *
 * Config storage: flash sector 1 (16 KiB at 0x08004000) is reserved for the
 * configuration; see stm32f411re.ld and flash_config.c.
 */
#ifndef MANDUCA_STM32F411_BOARD_H
#define MANDUCA_STM32F411_BOARD_H

#include "regs.h"

#define BOARD_NAME "nucleo-f411re"

/* ------------------------------------------------------------------ clocks */
#define BOARD_HSE_HZ        8000000u
#define BOARD_HSI_HZ        16000000u
#define BOARD_SYSCLK_HZ     100000000u
#define BOARD_PLL_N         100u          /* VCO = 2 MHz * 100 = 200 MHz */
#define BOARD_PLL_P         2u            /* SYSCLK = VCO / 2 = 100 MHz */
#define BOARD_PLL_Q         5u            /* 40 MHz, unused (no USB) */
#define BOARD_PLL_M_HSE     4u            /* 8 MHz / 4 = 2 MHz */
#define BOARD_PLL_M_HSI     8u            /* 16 MHz / 8 = 2 MHz */
#define BOARD_FLASH_WS      3u            /* RM0383 table 5: 90 < HCLK <= 100 MHz at 2.7-3.6 V */
#define BOARD_CLOCK_SPINS   200000u       /* bound of every oscillator/PLL ready wait */

#ifdef MANDUCA_QEMU
/* QEMU's netduinoplus2 clocks the core (and SysTick) at a fixed 168 MHz and models no RCC. */
#define BOARD_SYSTICK_HZ_OVERRIDE 168000000u
#endif

/* ------------------------------------------------------------------ pins */
typedef struct {
    gpio_regs_t *port;
    uint8_t pin;
} board_pin_t;

#define GPIOA ((gpio_regs_t *)(uintptr_t)GPIOA_BASE)
#define GPIOB ((gpio_regs_t *)(uintptr_t)GPIOB_BASE)
#define GPIOC ((gpio_regs_t *)(uintptr_t)GPIOC_BASE)

/* host link */
#define BOARD_UART_TX       { GPIOA, 2 }
#define BOARD_UART_RX       { GPIOA, 3 }
#define BOARD_UART_AF       7u
#define BOARD_UART_BAUD     921600u

/* accelerometers */
#define BOARD_I2C_SCL       { GPIOB, 8 }
#define BOARD_I2C_SDA       { GPIOB, 9 }
#define BOARD_I2C_AF        4u
#define BOARD_I2C_HZ        400000u
#define BOARD_I2C_TIMEOUT_MS 3u           /* a 7-byte LIS3DH read takes ~0.2 ms at 400 kHz */
#define BOARD_I2C_RECOVERY_HALF_US 5u     /* bus recovery clocks SCL at 100 kHz */
#define BOARD_I2C_RECOVERY_PULSES 9u      /* a slave cut off mid-byte lets go within 9 clocks */
#define BOARD_I2C_LINE_WAIT_US 100u       /* longest wait for a line to follow (clock stretching) */
#define BOARD_I2C_EV_STORM 64u            /* event interrupts in a row without progress = a storm */

/* H-bridge: the order is hal_pin_t's (M1_IN1, M1_IN2, M2_IN1, M2_IN2, STBY, LED) */
#define BOARD_OUTPUT_PINS { \
    { GPIOA, 10 },  /* HAL_PIN_M1_IN1 = AIN1 */ \
    { GPIOC, 7 },   /* HAL_PIN_M1_IN2 = AIN2 */ \
    { GPIOB, 5 },   /* HAL_PIN_M2_IN1 = BIN1 */ \
    { GPIOB, 4 },   /* HAL_PIN_M2_IN2 = BIN2 */ \
    { GPIOB, 10 },  /* HAL_PIN_BRIDGE_STBY */ \
    { GPIOA, 5 },   /* HAL_PIN_LED = LD2 */ \
}

/* PWM: TIM1 (APB2 timer clock), channel 1 = motor 1, channel 2 = motor 2 */
#define BOARD_PWM_TIM       ((tim_regs_t *)(uintptr_t)TIM1_BASE)
#define BOARD_PWM_PINS      { { GPIOA, 8 }, { GPIOA, 9 } }
#define BOARD_PWM_AF        1u
#define BOARD_PWM_HZ        20000u        /* above hearing, below the TB6612's 100 kHz */

/* encoders: motor 1 on TIM3, motor 2 on TIM5 (APB1 timers), both in encoder mode 3 */
#define BOARD_ENC_TIMS      { (tim_regs_t *)(uintptr_t)TIM3_BASE, (tim_regs_t *)(uintptr_t)TIM5_BASE }
#define BOARD_ENC_PINS      { { GPIOA, 6 }, { GPIOA, 7 }, { GPIOA, 0 }, { GPIOA, 1 } }
#define BOARD_ENC_AF        2u
#define BOARD_ENC_FILTER    3u            /* IC filter: fCK_INT, N=8 */

/* ------------------------------------------------------------------ watchdog, config */
#define BOARD_IWDG_PRESCALER 3u           /* LSI / 32 = 1 kHz nominal (LSI 17..47 kHz) */
#define BOARD_IWDG_RELOAD    1000u        /* 1 s nominal, >= 0.68 s: above a 16 KiB erase (<= 0.5 s) */
#define BOARD_CONFIG_SECTOR  1u
#define BOARD_CONFIG_ADDR    0x08004000u
#define BOARD_CONFIG_SIZE    (16u * 1024u)

/* ------------------------------------------------------------------ interrupt priorities (0 = highest) */
#define BOARD_PRIO_USART2   1u            /* one byte every 10.9 us at 921600 baud, no FIFO */
#define BOARD_PRIO_I2C      2u
#define BOARD_PRIO_SYSTICK  3u

#endif /* MANDUCA_STM32F411_BOARD_H */
