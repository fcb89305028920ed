/*
 * motor.c - H-bridge pins, PWM (TIM1 CH1/CH2) and quadrature encoders (TIM3,
 * TIM5 in encoder mode 3) of the Nucleo-F411RE (pin map in board.h).
 *
 * The encoder timers count 16 bits; port_encoder_update() (main loop, every tick)
 * and hal_encoder_read() extend them to 32 bits by adding the signed 16-bit
 * difference, which is exact while a motor moves less than 32767 counts per
 * tick. QEMU build: QEMU has no encoder mode and no TIM1, and its TIM2..5
 * count on their own, so the encoder timers are left off and read 0.
 */
#include "gpio.h"
#include "hal.h"
#include "port.h"

#define PWM_CHANNELS 2u
#define ENC_CHANNELS 2u

static const board_pin_t g_out_pins[HAL_PIN_COUNT] = BOARD_OUTPUT_PINS;
static uint32_t g_pwm_period;                  /* TIM1 ARR + 1 */
static uint16_t g_enc_last[ENC_CHANNELS];
static int32_t g_enc_count[ENC_CHANNELS];
#ifdef MANDUCA_QEMU
static const bool g_enc_present = false;
#else
static const bool g_enc_present = true;
#endif

static void outputs_init(void)
{
    RCC->AHB1ENR |= RCC_AHB1ENR_GPIOAEN | RCC_AHB1ENR_GPIOBEN | RCC_AHB1ENR_GPIOCEN;
    for (uint32_t i = 0; i < HAL_PIN_COUNT; i++) {
        gpio_output_low(g_out_pins[i]);        /* bridge in standby, both motors coasting */
    }
}

static void pwm_init(void)
{
    static const board_pin_t pins[PWM_CHANNELS] = BOARD_PWM_PINS;
    tim_regs_t *tim = BOARD_PWM_TIM;
    RCC->APB2ENR |= RCC_APB2ENR_TIM1EN;
    g_pwm_period = port_clock_info()->tim_apb2_hz / BOARD_PWM_HZ;
    tim->CR1 = 0;
    tim->PSC = 0;
    tim->ARR = g_pwm_period - 1u;
    tim->CCR[0] = 0;
    tim->CCR[1] = 0;
    tim->CCMR1 = TIM_CCMR1_OC1M_PWM1 | TIM_CCMR1_OC1PE | TIM_CCMR1_OC2M_PWM1 | TIM_CCMR1_OC2PE;
    tim->CCER = TIM_CCER_CC1E | TIM_CCER_CC2E;
    tim->BDTR = TIM_BDTR_MOE;                  /* advanced timer: main output enable */
    tim->EGR = TIM_EGR_UG;
    tim->CR1 = TIM_CR1_ARPE | TIM_CR1_CEN;
    for (uint32_t i = 0; i < PWM_CHANNELS; i++) {
        gpio_alternate(pins[i], BOARD_PWM_AF, false, GPIO_PULL_DOWN);
    }
}

static void encoders_init(void)
{
    if (!g_enc_present) {
        return;
    }
    static const board_pin_t pins[2u * ENC_CHANNELS] = BOARD_ENC_PINS;
    tim_regs_t *const tims[ENC_CHANNELS] = BOARD_ENC_TIMS;
    RCC->APB1ENR |= RCC_APB1ENR_TIM3EN | RCC_APB1ENR_TIM5EN;
    for (uint32_t i = 0; i < 2u * ENC_CHANNELS; i++) {
        gpio_alternate(pins[i], BOARD_ENC_AF, false, GPIO_PULL_UP);
    }
    for (uint32_t ch = 0; ch < ENC_CHANNELS; ch++) {
        tim_regs_t *tim = tims[ch];
        tim->CR1 = 0;
        tim->SMCR = TIM_SMCR_SMS_ENC3;
        tim->CCMR1 = TIM_CCMR1_CC1S_TI1 | TIM_CCMR1_CC2S_TI2 |
                     TIM_CCMR1_IC1F(BOARD_ENC_FILTER) | TIM_CCMR1_IC2F(BOARD_ENC_FILTER);
        tim->CCER = 0;                         /* both inputs non-inverted */
        tim->PSC = 0;
        tim->ARR = 0xFFFFu;                    /* TIM5 is 32-bit: wrap at 16 bits like TIM3 */
        tim->CNT = 0;
        tim->CR1 = TIM_CR1_CEN;
        g_enc_last[ch] = 0;
    }
}

void port_motor_init(void)
{
    outputs_init();
    pwm_init();
    encoders_init();
}

void port_motor_safe(void)
{
    tim_regs_t *tim = BOARD_PWM_TIM;
    tim->CCR[0] = 0;
    tim->CCR[1] = 0;
    tim->BDTR &= ~TIM_BDTR_MOE;
    for (uint32_t i = 0; i < HAL_PIN_COUNT; i++) {
        gpio_set(g_out_pins[i], false);
    }
}

void hal_gpio_write(hal_pin_t pin, bool level)
{
    if ((uint32_t)pin < HAL_PIN_COUNT) {
        gpio_set(g_out_pins[pin], level);
    }
}

void hal_pwm_set(uint8_t ch, uint16_t duty_permille)
{
    if (ch >= PWM_CHANNELS) {
        return;
    }
    uint32_t duty = duty_permille > 1000u ? 1000u : duty_permille;
    BOARD_PWM_TIM->CCR[ch] = (duty * g_pwm_period) / 1000u;
}

void port_encoder_update(void)
{
    if (!g_enc_present) {
        return;
    }
    tim_regs_t *const tims[ENC_CHANNELS] = BOARD_ENC_TIMS;
    for (uint32_t ch = 0; ch < ENC_CHANNELS; ch++) {
        uint16_t now = (uint16_t)tims[ch]->CNT;
        int16_t delta = (int16_t)(uint16_t)(now - g_enc_last[ch]);
        g_enc_last[ch] = now;
        g_enc_count[ch] += (int32_t)delta; /* the direction is the config's encoder_sign */
    }
}

int32_t hal_encoder_read(uint8_t ch)
{
    if (ch >= ENC_CHANNELS) {
        return 0;
    }
    port_encoder_update();
    return g_enc_count[ch];
}

int16_t hal_motor_current_ma(uint8_t ch)
{
    (void)ch;
    return INT16_MIN;                          /* the TB6612FNG board senses no current */
}
