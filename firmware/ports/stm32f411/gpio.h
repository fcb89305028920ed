/*
 * gpio.h - pin setup helpers of the STM32F411 port (RM0383 8.4).
 */
#ifndef MANDUCA_STM32F411_GPIO_H
#define MANDUCA_STM32F411_GPIO_H

#include <stdbool.h>

#include "board.h"

static inline void gpio_field2(volatile uint32_t *reg, uint8_t pin, uint32_t value)
{
    uint32_t shift = 2u * pin;
    *reg = (*reg & ~(3u << shift)) | ((value & 3u) << shift);
}

/* Alternate function af on p; open_drain for I2C; pull = GPIO_PULL_*. */
static inline void gpio_alternate(board_pin_t p, uint8_t af, bool open_drain, uint32_t pull)
{
    volatile uint32_t *afr = &p.port->AFR[p.pin >> 3];
    uint32_t shift = 4u * (p.pin & 7u);
    *afr = (*afr & ~(0xFu << shift)) | ((uint32_t)af << shift);
    if (open_drain) {
        p.port->OTYPER |= 1u << p.pin;
    } else {
        p.port->OTYPER &= ~(1u << p.pin);
    }
    gpio_field2(&p.port->OSPEEDR, p.pin, 2u);      /* fast */
    gpio_field2(&p.port->PUPDR, p.pin, pull);
    gpio_field2(&p.port->MODER, p.pin, GPIO_MODE_AF);
}

/* Push-pull output, driven low first so that nothing glitches high. */
static inline void gpio_output_low(board_pin_t p)
{
    p.port->BSRR = 1u << (p.pin + 16u);
    p.port->OTYPER &= ~(1u << p.pin);
    gpio_field2(&p.port->PUPDR, p.pin, GPIO_PULL_NONE);
    gpio_field2(&p.port->MODER, p.pin, GPIO_MODE_OUTPUT);
}

/* Open-drain output released (high, the pull-up's level) or driving low: I2C bus recovery. */
static inline void gpio_open_drain(board_pin_t p, bool level)
{
    p.port->BSRR = level ? (1u << p.pin) : (1u << (p.pin + 16u));
    p.port->OTYPER |= 1u << p.pin;
    gpio_field2(&p.port->MODER, p.pin, GPIO_MODE_OUTPUT);
}

/* The level on the pin (IDR), whatever drives it. */
static inline bool gpio_read(board_pin_t p)
{
    return ((p.port->IDR >> p.pin) & 1u) != 0u;
}

static inline void gpio_set(board_pin_t p, bool level)
{
    p.port->BSRR = level ? (1u << p.pin) : (1u << (p.pin + 16u));
}

#endif /* MANDUCA_STM32F411_GPIO_H */
