/*
 * regs.h - the few STM32F411 / Cortex-M4 registers this port touches.
 *
 * Written from RM0383 (STM32F411xC/E reference manual) and the ARMv7-M
 * architecture manual; no vendor header. Only the port includes this file.
 * Register blocks are structs laid out at the documented offsets; bit names
 * follow the reference manual (RCC_CR_HSEON = RCC_CR bit HSEON).
 */
#ifndef MANDUCA_STM32F411_REGS_H
#define MANDUCA_STM32F411_REGS_H

#include <stdint.h>

#define REG volatile uint32_t

/* ------------------------------------------------------------------ memory map (RM0383 2.3) */
#define FLASH_BASE_ADDR   0x08000000u
#define SRAM_BASE_ADDR    0x20000000u
#define TIM2_BASE         0x40000000u
#define TIM3_BASE         0x40000400u
#define TIM4_BASE         0x40000800u
#define TIM5_BASE         0x40000C00u
#define IWDG_BASE         0x40003000u
#define USART2_BASE       0x40004400u
#define I2C1_BASE         0x40005400u
#define PWR_BASE          0x40007000u
#define TIM1_BASE         0x40010000u
#define GPIOA_BASE        0x40020000u
#define GPIOB_BASE        0x40020400u
#define GPIOC_BASE        0x40020800u
#define RCC_BASE          0x40023800u
#define FLASHIF_BASE      0x40023C00u
#define UID_BASE          0x1FFF7A10u  /* 96-bit unique device ID (RM0383 24.1) */
#define DBGMCU_APB1_FZ    (*(REG *)(uintptr_t)0xE0042008u)
#define DBGMCU_APB1_FZ_DBG_IWDG_STOP (1u << 12)

/* ------------------------------------------------------------------ RCC (RM0383 6.3) */
typedef struct {
    REG CR;          /* 0x00 */
    REG PLLCFGR;     /* 0x04 */
    REG CFGR;        /* 0x08 */
    REG CIR;         /* 0x0C */
    REG AHB1RSTR;    /* 0x10 */
    REG AHB2RSTR;    /* 0x14 */
    REG RES0[2];
    REG APB1RSTR;    /* 0x20 */
    REG APB2RSTR;    /* 0x24 */
    REG RES1[2];
    REG AHB1ENR;     /* 0x30 */
    REG AHB2ENR;     /* 0x34 */
    REG RES2[2];
    REG APB1ENR;     /* 0x40 */
    REG APB2ENR;     /* 0x44 */
    REG RES3[2];
    REG AHB1LPENR;   /* 0x50 */
    REG AHB2LPENR;   /* 0x54 */
    REG RES4[2];
    REG APB1LPENR;   /* 0x60 */
    REG APB2LPENR;   /* 0x64 */
    REG RES5[2];
    REG BDCR;        /* 0x70 */
    REG CSR;         /* 0x74 */
} rcc_regs_t;
#define RCC ((rcc_regs_t *)(uintptr_t)RCC_BASE)

#define RCC_CR_HSION        (1u << 0)
#define RCC_CR_HSIRDY       (1u << 1)
#define RCC_CR_HSEON        (1u << 16)
#define RCC_CR_HSERDY       (1u << 17)
#define RCC_CR_HSEBYP       (1u << 18)
#define RCC_CR_CSSON        (1u << 19)
#define RCC_CR_PLLON        (1u << 24)
#define RCC_CR_PLLRDY       (1u << 25)
#define RCC_PLLCFGR_PLLSRC_HSE (1u << 22)
#define RCC_CFGR_SW_MASK    (3u << 0)
#define RCC_CFGR_SW_HSI     (0u << 0)
#define RCC_CFGR_SW_PLL     (2u << 0)
#define RCC_CFGR_SWS_MASK   (3u << 2)
#define RCC_CFGR_SWS_PLL    (2u << 2)
#define RCC_CFGR_PPRE1_DIV2 (4u << 10)
#define RCC_CFGR_PPRE1_MASK (7u << 10)
#define RCC_CFGR_PPRE2_MASK (7u << 13)
#define RCC_CFGR_HPRE_MASK  (15u << 4)
#define RCC_AHB1ENR_GPIOAEN (1u << 0)
#define RCC_AHB1ENR_GPIOBEN (1u << 1)
#define RCC_AHB1ENR_GPIOCEN (1u << 2)
#define RCC_APB1ENR_TIM3EN  (1u << 1)
#define RCC_APB1ENR_TIM5EN  (1u << 3)
#define RCC_APB1ENR_USART2EN (1u << 17)
#define RCC_APB1ENR_I2C1EN  (1u << 21)
#define RCC_APB1ENR_PWREN   (1u << 28)
#define RCC_APB1RSTR_I2C1RST (1u << 21)
#define RCC_APB2ENR_TIM1EN  (1u << 0)
#define RCC_CSR_LSION       (1u << 0)
#define RCC_CSR_RMVF        (1u << 24)
#define RCC_CSR_BORRSTF     (1u << 25)
#define RCC_CSR_PINRSTF     (1u << 26)
#define RCC_CSR_PORRSTF     (1u << 27)
#define RCC_CSR_SFTRSTF     (1u << 28)
#define RCC_CSR_IWDGRSTF    (1u << 29)
#define RCC_CSR_WWDGRSTF    (1u << 30)

/* ------------------------------------------------------------------ PWR (RM0383 5.4) */
#define PWR_CR        (*(REG *)(uintptr_t)(PWR_BASE + 0x00u))
#define PWR_CR_VOS_MASK   (3u << 14)
#define PWR_CR_VOS_SCALE1 (3u << 14)   /* up to 100 MHz */

/* ------------------------------------------------------------------ FLASH interface (RM0383 3.8) */
typedef struct {
    REG ACR;     /* 0x00 */
    REG KEYR;    /* 0x04 */
    REG OPTKEYR; /* 0x08 */
    REG SR;      /* 0x0C */
    REG CR;      /* 0x10 */
    REG OPTCR;   /* 0x14 */
} flash_regs_t;
#define FLASHIF ((flash_regs_t *)(uintptr_t)FLASHIF_BASE)

#define FLASH_ACR_LATENCY_MASK 0xFu
#define FLASH_ACR_PRFTEN  (1u << 8)
#define FLASH_ACR_ICEN    (1u << 9)
#define FLASH_ACR_DCEN    (1u << 10)
#define FLASH_ACR_DCRST   (1u << 12)
#define FLASH_KEY1        0x45670123u
#define FLASH_KEY2        0xCDEF89ABu
#define FLASH_SR_EOP      (1u << 0)
#define FLASH_SR_OPERR    (1u << 1)
#define FLASH_SR_WRPERR   (1u << 4)
#define FLASH_SR_PGAERR   (1u << 5)
#define FLASH_SR_PGPERR   (1u << 6)
#define FLASH_SR_PGSERR   (1u << 7)
#define FLASH_SR_RDERR    (1u << 8)
#define FLASH_SR_BSY      (1u << 16)
#define FLASH_SR_ERRORS   (FLASH_SR_OPERR | FLASH_SR_WRPERR | FLASH_SR_PGAERR | \
                           FLASH_SR_PGPERR | FLASH_SR_PGSERR | FLASH_SR_RDERR)
#define FLASH_CR_PG       (1u << 0)
#define FLASH_CR_SER      (1u << 1)
#define FLASH_CR_SNB_SHIFT 3u
#define FLASH_CR_SNB_MASK (0xFu << 3)
#define FLASH_CR_PSIZE_X32 (2u << 8)
#define FLASH_CR_PSIZE_MASK (3u << 8)
#define FLASH_CR_STRT     (1u << 16)
#define FLASH_CR_LOCK     (1u << 31)

/* ------------------------------------------------------------------ GPIO (RM0383 8.4) */
typedef struct {
    REG MODER;   /* 0x00 */
    REG OTYPER;  /* 0x04 */
    REG OSPEEDR; /* 0x08 */
    REG PUPDR;   /* 0x0C */
    REG IDR;     /* 0x10 */
    REG ODR;     /* 0x14 */
    REG BSRR;    /* 0x18 */
    REG LCKR;    /* 0x1C */
    REG AFR[2];  /* 0x20, 0x24 */
} gpio_regs_t;
#define GPIO_MODE_INPUT  0u
#define GPIO_MODE_OUTPUT 1u
#define GPIO_MODE_AF     2u
#define GPIO_PULL_NONE   0u
#define GPIO_PULL_UP     1u
#define GPIO_PULL_DOWN   2u

/* ------------------------------------------------------------------ USART (RM0383 19.6) */
typedef struct {
    REG SR;   /* 0x00 */
    REG DR;   /* 0x04 */
    REG BRR;  /* 0x08 */
    REG CR1;  /* 0x0C */
    REG CR2;  /* 0x10 */
    REG CR3;  /* 0x14 */
    REG GTPR; /* 0x18 */
} usart_regs_t;
#define USART2 ((usart_regs_t *)(uintptr_t)USART2_BASE)
#define USART_SR_PE    (1u << 0)
#define USART_SR_FE    (1u << 1)
#define USART_SR_NF    (1u << 2)
#define USART_SR_ORE   (1u << 3)
#define USART_SR_RXNE  (1u << 5)
#define USART_SR_TC    (1u << 6)
#define USART_SR_TXE   (1u << 7)
#define USART_CR1_RE     (1u << 2)
#define USART_CR1_TE     (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE  (1u << 7)
#define USART_CR1_UE     (1u << 13)

/* ------------------------------------------------------------------ I2C (RM0383 18.6) */
typedef struct {
    REG CR1;   /* 0x00 */
    REG CR2;   /* 0x04 */
    REG OAR1;  /* 0x08 */
    REG OAR2;  /* 0x0C */
    REG DR;    /* 0x10 */
    REG SR1;   /* 0x14 */
    REG SR2;   /* 0x18 */
    REG CCR;   /* 0x1C */
    REG TRISE; /* 0x20 */
    REG FLTR;  /* 0x24 */
} i2c_regs_t;
#define I2C1 ((i2c_regs_t *)(uintptr_t)I2C1_BASE)
#define I2C_CR1_PE      (1u << 0)
#define I2C_CR1_START   (1u << 8)
#define I2C_CR1_STOP    (1u << 9)
#define I2C_CR1_ACK     (1u << 10)
#define I2C_CR1_POS     (1u << 11)
#define I2C_CR1_SWRST   (1u << 15)
#define I2C_CR2_FREQ_MASK 0x3Fu
#define I2C_CR2_ITERREN (1u << 8)
#define I2C_CR2_ITEVTEN (1u << 9)
#define I2C_CR2_ITBUFEN (1u << 10)
#define I2C_SR1_SB      (1u << 0)
#define I2C_SR1_ADDR    (1u << 1)
#define I2C_SR1_BTF     (1u << 2)
#define I2C_SR1_RXNE    (1u << 6)
#define I2C_SR1_TXE     (1u << 7)
#define I2C_SR1_BERR    (1u << 8)
#define I2C_SR1_ARLO    (1u << 9)
#define I2C_SR1_AF      (1u << 10)
#define I2C_SR1_OVR     (1u << 11)
#define I2C_SR1_TIMEOUT (1u << 14)
#define I2C_SR1_ERRORS  (I2C_SR1_BERR | I2C_SR1_ARLO | I2C_SR1_AF | I2C_SR1_OVR | I2C_SR1_TIMEOUT)
#define I2C_SR2_BUSY    (1u << 1)
#define I2C_CCR_FS      (1u << 15)

/* ------------------------------------------------------------------ TIM (RM0383 12.4, 13.4) */
typedef struct {
    REG CR1;   /* 0x00 */
    REG CR2;   /* 0x04 */
    REG SMCR;  /* 0x08 */
    REG DIER;  /* 0x0C */
    REG SR;    /* 0x10 */
    REG EGR;   /* 0x14 */
    REG CCMR1; /* 0x18 */
    REG CCMR2; /* 0x1C */
    REG CCER;  /* 0x20 */
    REG CNT;   /* 0x24 */
    REG PSC;   /* 0x28 */
    REG ARR;   /* 0x2C */
    REG RCR;   /* 0x30 (TIM1 only) */
    REG CCR[4];/* 0x34..0x40 */
    REG BDTR;  /* 0x44 (TIM1 only) */
} tim_regs_t;
#define TIM_CR1_CEN       (1u << 0)
#define TIM_CR1_ARPE      (1u << 7)
#define TIM_SMCR_SMS_ENC3 (3u << 0)    /* encoder mode 3: count on TI1 and TI2 edges */
#define TIM_EGR_UG        (1u << 0)
#define TIM_CCMR1_CC1S_TI1 (1u << 0)
#define TIM_CCMR1_CC2S_TI2 (1u << 8)
#define TIM_CCMR1_IC1F(n) ((uint32_t)(n) << 4)
#define TIM_CCMR1_IC2F(n) ((uint32_t)(n) << 12)
#define TIM_CCMR1_OC1PE   (1u << 3)
#define TIM_CCMR1_OC1M_PWM1 (6u << 4)
#define TIM_CCMR1_OC2PE   (1u << 11)
#define TIM_CCMR1_OC2M_PWM1 (6u << 12)
#define TIM_CCER_CC1E     (1u << 0)
#define TIM_CCER_CC2E     (1u << 4)
#define TIM_BDTR_MOE      (1u << 15)

/* ------------------------------------------------------------------ IWDG (RM0383 16.4) */
typedef struct {
    REG KR;  /* 0x00 */
    REG PR;  /* 0x04 */
    REG RLR; /* 0x08 */
    REG SR;  /* 0x0C */
} iwdg_regs_t;
#define IWDG ((iwdg_regs_t *)(uintptr_t)IWDG_BASE)
#define IWDG_KEY_ENABLE 0xCCCCu
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_ACCESS 0x5555u

/* ------------------------------------------------------------------ Cortex-M4 core (ARMv7-M B3) */
typedef struct {
    REG CTRL;  /* 0xE000E010 */
    REG LOAD;  /* 0xE000E014 */
    REG VAL;   /* 0xE000E018 */
    REG CALIB; /* 0xE000E01C */
} systick_regs_t;
#define SYSTICK ((systick_regs_t *)(uintptr_t)0xE000E010u)
#define SYSTICK_CTRL_ENABLE    (1u << 0)
#define SYSTICK_CTRL_TICKINT   (1u << 1)
#define SYSTICK_CTRL_CLKSOURCE (1u << 2)   /* 1 = processor clock */

#define NVIC_ISER(n)   (*(REG *)(uintptr_t)(0xE000E100u + 4u * (n)))
#define NVIC_ICER(n)   (*(REG *)(uintptr_t)(0xE000E180u + 4u * (n)))
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (irq)))
#define SCB_ICSR       (*(REG *)(uintptr_t)0xE000ED04u)
#define SCB_ICSR_PENDSTSET (1u << 26)
#define SCB_VTOR       (*(REG *)(uintptr_t)0xE000ED08u)
#define SCB_AIRCR      (*(REG *)(uintptr_t)0xE000ED0Cu)
#define SCB_AIRCR_RESET_REQ (0x05FA0000u | (1u << 2))
#define SCB_SHPR3      (*(REG *)(uintptr_t)0xE000ED20u)   /* byte 3 = SysTick priority */
#define SCB_CPACR      (*(REG *)(uintptr_t)0xE000ED88u)
#define SCB_CPACR_CP10_CP11_FULL (0xFu << 20)
#define DEMCR          (*(REG *)(uintptr_t)0xE000EDFCu)
#define DEMCR_TRCENA   (1u << 24)
#define DWT_CTRL       (*(REG *)(uintptr_t)0xE0001000u)
#define DWT_CTRL_CYCCNTENA (1u << 0)
#define DWT_CYCCNT     (*(REG *)(uintptr_t)0xE0001004u)

/* Interrupt numbers (RM0383 table 37). */
#define IRQ_I2C1_EV 31u
#define IRQ_I2C1_ER 32u
#define IRQ_USART2  38u

/* Barriers and PRIMASK. Host builds of the port's tests (not ARM) get compiler
 * barriers and a no-op mask instead, so the same C can run on mapped memory. */
#if defined(__arm__)
#define PORT_DSB_ISB() __asm volatile ("dsb\n\tisb" ::: "memory")
static inline uint32_t irq_save(void)
{
    uint32_t primask;
    __asm volatile ("mrs %0, primask\n\tcpsid i" : "=r"(primask) :: "memory");
    return primask;
}

static inline void irq_restore(uint32_t primask)
{
    __asm volatile ("msr primask, %0" :: "r"(primask) : "memory");
}
#else
#define PORT_DSB_ISB() __asm volatile ("" ::: "memory")
static inline uint32_t irq_save(void) { __asm volatile ("" ::: "memory"); return 0; }
static inline void irq_restore(uint32_t primask) { (void)primask; __asm volatile ("" ::: "memory"); }
#endif

static inline void nvic_enable(uint32_t irq, uint8_t prio)
{
    NVIC_IPR_BYTE(irq) = (uint8_t)(prio << 4);   /* 4 priority bits on the STM32F4 */
    NVIC_ISER(irq >> 5) = 1u << (irq & 31u);
}

static inline void nvic_disable(uint32_t irq)
{
    NVIC_ICER(irq >> 5) = 1u << (irq & 31u);
    PORT_DSB_ISB();
}

#endif /* MANDUCA_STM32F411_REGS_H */
