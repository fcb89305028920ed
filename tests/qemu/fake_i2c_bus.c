/*
 * fake_i2c_bus.c - see fake_i2c_bus.h. x86-64 Linux only (page traps + trap flag).
 */
#define _GNU_SOURCE
#include "fake_i2c_bus.h"

#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <ucontext.h>

#include "port.h"

void I2C1_EV_IRQHandler(void);
void I2C1_ER_IRQHandler(void);

#define PAGE_GPIO 0x40020000u             /* GPIOA, GPIOB, GPIOC */
#define PAGE_I2C  0x40005000u
#define OFF_GPIOB (GPIOB_BASE - PAGE_GPIO)
#define OFF_I2C1  (I2C1_BASE - PAGE_I2C)
#define CLK_NS    2500u                   /* 400 kHz */
#define BYTE_NS   (9u * CLK_NS)
#define COND_NS   1000u                   /* a START or a STOP on the wire */
#define ISR_NS    200u                    /* one handler call */
#define SCL_PIN   8u
#define SDA_PIN   9u

fake_bus_t g_bus;
uint8_t g_slave_regs[128];

typedef struct {
    uintptr_t base;
    uint8_t shadow[4096] __attribute__((aligned(16)));
} page_t;

static page_t s_gpio_pg = { PAGE_GPIO, {0} };
static page_t s_i2c_pg = { PAGE_I2C, {0} };
static page_t *s_cur;                      /* page of the access being single-stepped */
static uint32_t s_off, s_old;
static bool s_write;

#define R  ((i2c_regs_t *)(void *)(s_i2c_pg.shadow + OFF_I2C1))
#define GB ((gpio_regs_t *)(void *)(s_gpio_pg.shadow + OFF_GPIOB))

static uint64_t s_now;                     /* ns */
static uint32_t s_ms;                      /* what hal_millis() returns (SysTick) */

typedef enum { H_IDLE, H_START, H_SB, H_ADDR_TX, H_ADDR, H_NACKED, H_TX, H_TX_BTF, H_RX, H_RX_BTF,
               H_STOP } hstate_t;

static struct {
    hstate_t st;
    uint64_t t_evt;
    bool sr1_read;                         /* SR1 read since the last SR2/DR access */
    uint8_t addr_byte;
    bool tra, msl, busy;
    bool dr_full, shifting;
    uint8_t dr, shift;
    bool rx_ack_at_start;                  /* CR1.ACK when the byte started (POS = 1) */
    bool rx_held;                          /* a completed byte waits in the shift register */
    uint8_t rx_shift;
    int dr_byte;                           /* which received byte is in DR (1-based) */
    bool scl, sda;                         /* the wires */
    bool filt_scl_locked, filt_sda_locked; /* ES0287 analog filters stuck low */
    bool sda_holding;
    uint32_t hold_count;
    bool sl_first;                         /* slave: next written byte is the sub-address */
    uint8_t sl_sub;
} m;

/* ------------------------------------------------------------------ the wires (GPIO) */

static bool pin_driven_low(uint32_t pin)
{
    uint32_t mode = (GB->MODER >> (2u * pin)) & 3u;
    return mode == GPIO_MODE_OUTPUT && ((GB->ODR >> pin) & 1u) == 0u;
}

static void busy_from_filters(void)
{
    bool fscl = m.scl && !m.filt_scl_locked, fsda = m.sda && !m.filt_sda_locked;
    if (!fscl || !fsda) {
        m.busy = true;                     /* BUSY: SDA or SCL seen low */
    }
}

static void lines_update(void)
{
    bool scl = !(pin_driven_low(SCL_PIN) || g_bus.scl_held);
    if (scl != m.scl) {
        m.filt_scl_locked = false;
        if (scl && ((GB->MODER >> (2u * SCL_PIN)) & 3u) == GPIO_MODE_OUTPUT) {
            g_bus.scl_pulses++;
        }
        if (!scl && m.sda_holding && g_bus.sda_hold_clocks != FAKE_HOLD_FOREVER &&
            ++m.hold_count >= g_bus.sda_hold_clocks) {
            m.sda_holding = false;         /* its last bit shifted out on this falling edge */
        }
    }
    m.scl = scl;
    bool sda = !(pin_driven_low(SDA_PIN) || m.sda_holding);
    if (sda != m.sda) {
        m.filt_sda_locked = false;
        if (m.scl && sda) {                /* STOP: every slave idle, BUSY cleared */
            g_bus.gpio_stops++;
            m.busy = false;
            m.sl_first = true;
        } else if (m.scl) {
            m.busy = true;                 /* START */
        }
    }
    m.sda = sda;
    busy_from_filters();
}

/* ------------------------------------------------------------------ the slave */

static bool slave_address(uint8_t byte)
{
    uint8_t a = byte >> 1;
    if (a != 0x18u && a != 0x19u) {
        return false;
    }
    if ((byte & 1u) == 0u) {
        m.sl_first = true;
    }
    return true;
}

static void slave_write(uint8_t b)
{
    if (g_bus.tx_got < FAKE_MAX_BYTES) {
        g_bus.tx_bytes[g_bus.tx_got] = b;
    }
    g_bus.tx_got++;
    if (m.sl_first) {
        m.sl_sub = b & 0x7Fu;
        m.sl_first = false;
        return;
    }
    g_slave_regs[m.sl_sub & 0x7Fu] = b;
    m.sl_sub++;
}

static uint8_t slave_read(void)
{
    return g_slave_regs[(m.sl_sub++) & 0x7Fu];
}

/* ------------------------------------------------------------------ the I2C1 master */

static void sync_sr2(void)
{
    R->SR2 = (m.busy || m.msl ? I2C_SR2_BUSY : 0u) | (m.msl ? 1u : 0u) | (m.tra ? 4u : 0u);
}

static void stop_begin(void)
{
    m.st = H_STOP;
    m.t_evt = s_now + COND_NS;
}

static void rx_byte_begin(void)
{
    if (g_bus.rx_clocked + 1 == g_bus.hold_scl_at_rx_byte) {
        g_bus.scl_held = true;
        lines_update();
    }
    m.rx_ack_at_start = (R->CR1 & I2C_CR1_ACK) != 0u;
    m.st = H_RX;
    m.t_evt = s_now + BYTE_NS;
}

static void rx_byte_done(void)
{
    int k = ++g_bus.rx_clocked;
    uint8_t b = slave_read();
    bool ack = (R->CR1 & I2C_CR1_POS) != 0u ? m.rx_ack_at_start : (R->CR1 & I2C_CR1_ACK) != 0u;
    if (k <= FAKE_MAX_BYTES) {
        g_bus.acked[k - 1] = ack;
    }
    if (k == g_bus.berr_at_rx_byte) {
        R->SR1 |= I2C_SR1_BERR;            /* ES0287: raised by mistake, nothing else happens */
    }
    if ((R->SR1 & I2C_SR1_RXNE) == 0u) {
        R->DR = b;
        m.dr_byte = k;
        R->SR1 |= I2C_SR1_RXNE;
        if ((R->CR1 & I2C_CR1_STOP) != 0u) {
            stop_begin();
        } else {
            rx_byte_begin();               /* after a NACK too: the master keeps clocking */
        }
        return;
    }
    m.rx_shift = b;
    m.rx_held = true;
    R->SR1 |= I2C_SR1_BTF;                 /* DR still full: SCL stretched */
    m.st = H_RX_BTF;
}

static void addr_cleared(void)
{
    if (m.tra) {
        R->SR1 |= I2C_SR1_TXE;
        m.st = H_TX;
    } else {
        rx_byte_begin();
    }
}

static void soft_reset(void)
{
    R->SR1 = 0;
    R->DR = 0;
    m.st = H_IDLE;
    m.msl = m.tra = m.dr_full = m.shifting = m.rx_held = false;
    m.busy = false;
    busy_from_filters();                   /* SWRST cannot clear a BUSY the filters hold */
    sync_sr2();
}

static void step_tx(void)
{
    if (!m.shifting && m.dr_full) {
        m.shift = m.dr;
        m.dr_full = false;
        R->SR1 |= I2C_SR1_TXE;
        m.shifting = true;
        m.t_evt = s_now + BYTE_NS;
    } else if (m.shifting && s_now >= m.t_evt) {
        slave_write(m.shift);
        m.shifting = false;
        if (!m.dr_full) {
            R->SR1 |= I2C_SR1_BTF;
            m.st = H_TX_BTF;
            if (g_bus.hold_scl_at_btf) {
                g_bus.scl_held = true;
                lines_update();
            }
        }
    }
}

static void step_tx_btf(uint32_t cr1)
{
    if (m.dr_full) {
        R->SR1 &= ~I2C_SR1_BTF;
        m.st = H_TX;
    } else if ((cr1 & I2C_CR1_START) != 0u && !g_bus.scl_held) {
        m.st = H_START;
        m.t_evt = s_now + COND_NS;
    } else if ((cr1 & I2C_CR1_STOP) != 0u && !g_bus.scl_held) {
        R->SR1 &= ~(I2C_SR1_BTF | I2C_SR1_TXE);
        stop_begin();
    }
}

static void hw_step(void)
{
    uint32_t cr1 = R->CR1;
    if ((cr1 & I2C_CR1_PE) == 0u) {
        m.st = H_IDLE;
        m.msl = false;
        sync_sr2();
        return;
    }
    switch (m.st) {
    case H_IDLE:
        if ((cr1 & I2C_CR1_START) != 0u && !m.busy && m.scl) {
            m.st = H_START;
            m.t_evt = s_now + COND_NS;
        }
        break;
    case H_START:
        if (s_now >= m.t_evt) {
            R->SR1 = (R->SR1 & ~(I2C_SR1_BTF | I2C_SR1_TXE)) | I2C_SR1_SB;
            R->CR1 &= ~I2C_CR1_START;
            m.msl = m.busy = true;
            g_bus.starts++;
            m.st = H_SB;
        }
        break;
    case H_ADDR_TX:
        if (s_now >= m.t_evt) {
            if (slave_address(m.addr_byte)) {
                m.tra = (m.addr_byte & 1u) == 0u;
                R->SR1 |= I2C_SR1_ADDR;
                m.st = H_ADDR;
            } else {
                R->SR1 |= I2C_SR1_AF;
                m.st = H_NACKED;
            }
        }
        break;
    case H_NACKED:
        if ((cr1 & I2C_CR1_STOP) != 0u) {
            stop_begin();
        }
        break;
    case H_TX: step_tx(); break;
    case H_TX_BTF: step_tx_btf(cr1); break;
    case H_RX:
        if (g_bus.scl_held) {
            m.t_evt = s_now + BYTE_NS;     /* a slave stretches SCL: the byte does not move */
        } else if (s_now >= m.t_evt) {
            rx_byte_done();
        }
        break;
    case H_RX_BTF:
        if ((cr1 & I2C_CR1_STOP) != 0u) {
            stop_begin();                  /* at once: SCL is stretched between bytes */
        }
        break;
    case H_STOP:
        if (s_now >= m.t_evt) {
            R->CR1 &= ~I2C_CR1_STOP;
            m.busy = m.msl = m.tra = false;
            g_bus.stop_after_rx = g_bus.rx_clocked;
            R->SR1 &= ~I2C_SR1_TXE;
            m.sl_first = true;
            m.st = H_IDLE;
        }
        break;
    case H_SB:
    case H_ADDR:
        break;
    }
    sync_sr2();
}

/* ------------------------------------------------------------------ register side effects */

static void i2c_after_read(uint32_t off)
{
    if (off == offsetof(i2c_regs_t, SR1)) {
        m.sr1_read = true;
        return;
    }
    if (off == offsetof(i2c_regs_t, SR2)) {
        if (m.sr1_read && (R->SR1 & I2C_SR1_ADDR) != 0u) {
            R->SR1 &= ~I2C_SR1_ADDR;
            addr_cleared();
        }
        m.sr1_read = false;
        return;
    }
    if (off != offsetof(i2c_regs_t, DR)) {
        return;
    }
    m.sr1_read = false;
    if (!m.rx_held) {
        R->SR1 &= ~I2C_SR1_RXNE;
        return;
    }
    R->DR = m.rx_shift;                    /* the held byte moves up; RXNE stays set */
    m.dr_byte++;
    m.rx_held = false;
    R->SR1 &= ~I2C_SR1_BTF;
    if (m.st == H_RX_BTF) {
        if ((R->CR1 & I2C_CR1_STOP) != 0u) {
            stop_begin();
        } else {
            rx_byte_begin();
        }
    }
}

static void i2c_after_write(uint32_t off, uint32_t old, uint32_t val)
{
    if (off == offsetof(i2c_regs_t, SR1)) {
        R->SR1 = old & (val | ~I2C_SR1_ERRORS);   /* rc_w0 errors, the rest read-only */
    } else if (off == offsetof(i2c_regs_t, SR2)) {
        R->SR2 = old;
    } else if (off == offsetof(i2c_regs_t, CR1) && (val & I2C_CR1_SWRST) != 0u) {
        soft_reset();
    } else if (off == offsetof(i2c_regs_t, DR)) {
        m.sr1_read = false;
        if (m.st == H_SB) {
            m.addr_byte = (uint8_t)val;
            R->SR1 &= ~I2C_SR1_SB;
            m.st = H_ADDR_TX;
            m.t_evt = s_now + BYTE_NS;
        } else if (m.st == H_TX || m.st == H_TX_BTF) {
            m.dr = (uint8_t)val;
            m.dr_full = true;
            R->SR1 &= ~I2C_SR1_TXE;
        }
    }
}

static void gpio_before_read(uint32_t off)
{
    if (off == OFF_GPIOB + offsetof(gpio_regs_t, IDR)) {
        lines_update();
        GB->IDR = (m.scl ? 1u << SCL_PIN : 0u) | (m.sda ? 1u << SDA_PIN : 0u);
    }
}

static void gpio_after_write(uint32_t off, uint32_t val)
{
    if (off < OFF_GPIOB || off >= OFF_GPIOB + 0x400u) {
        return;                            /* GPIOA/GPIOC: plain registers */
    }
    if (off == OFF_GPIOB + offsetof(gpio_regs_t, BSRR)) {
        GB->ODR = (GB->ODR | (val & 0xFFFFu)) & ~(val >> 16);
        GB->BSRR = 0;
    }
    lines_update();
}

/* ------------------------------------------------------------------ traps */

static page_t *page_of(uintptr_t a)
{
    uintptr_t base = a & ~(uintptr_t)0xFFFu;
    return base == PAGE_GPIO ? &s_gpio_pg : base == PAGE_I2C ? &s_i2c_pg : NULL;
}

#if defined(__x86_64__) && defined(__linux__)
#define FAKE_TRAPS 1
static void on_segv(int sig, siginfo_t *si, void *ctx)
{
    ucontext_t *uc = ctx;
    page_t *p = page_of((uintptr_t)si->si_addr);
    if (p == NULL || s_cur != NULL) {
        signal(sig, SIG_DFL);              /* a real crash: fault again, unhandled */
        return;
    }
    s_cur = p;
    s_off = (uint32_t)((uintptr_t)si->si_addr & 0xFFCu);
    s_write = (uc->uc_mcontext.gregs[REG_ERR] & 2) != 0;
    if (!s_write && p == &s_gpio_pg) {
        gpio_before_read(s_off);
    }
    memcpy(&s_old, p->shadow + s_off, 4);
    mprotect((void *)p->base, 4096, PROT_READ | PROT_WRITE);
    memcpy((void *)p->base, p->shadow, 4096);
    uc->uc_mcontext.gregs[REG_EFL] |= 0x100;   /* trap after this one instruction */
}

static void on_trap(int sig, siginfo_t *si, void *ctx)
{
    (void)si;
    ucontext_t *uc = ctx;
    uc->uc_mcontext.gregs[REG_EFL] &= ~0x100;
    page_t *p = s_cur;
    if (p == NULL) {
        signal(sig, SIG_DFL);
        return;
    }
    memcpy(p->shadow, (void *)p->base, 4096);
    mprotect((void *)p->base, 4096, PROT_NONE);
    s_cur = NULL;
    uint32_t val;
    memcpy(&val, p->shadow + s_off, 4);
    bool wrote = s_write || val != s_old;
    if (p == &s_i2c_pg) {
        if (wrote) {
            i2c_after_write(s_off - OFF_I2C1, s_old, val);
        } else {
            i2c_after_read(s_off - OFF_I2C1);
        }
    } else if (wrote) {
        gpio_after_write(s_off, val);
    }
}

#endif

bool fake_init(void)
{
#ifndef FAKE_TRAPS
    printf("the I2C bus fake needs x86-64 Linux (page traps and the trap flag)\n");
    return false;
#else
    page_t *pages[2] = { &s_gpio_pg, &s_i2c_pg };
    for (int i = 0; i < 2; i++) {
        void *at = mmap((void *)pages[i]->base, 4096, PROT_NONE,
                        MAP_PRIVATE | MAP_ANONYMOUS | MAP_FIXED_NOREPLACE, -1, 0);
        if (at != (void *)pages[i]->base) {
            printf("cannot map the STM32 page %#lx on this host\n", (unsigned long)pages[i]->base);
            return false;
        }
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_flags = SA_SIGINFO;
    sa.sa_sigaction = on_segv;
    sigaction(SIGSEGV, &sa, NULL);
    sa.sa_sigaction = on_trap;
    sigaction(SIGTRAP, &sa, NULL);
    m.scl = m.sda = true;
    fake_scenario_reset();
    return true;
#endif
}

void fake_scenario_reset(void)
{
    memset(&g_bus, 0, sizeof g_bus);
    g_bus.late_rx_byte = -1;
    g_bus.berr_at_rx_byte = -1;
    g_bus.hold_scl_at_rx_byte = -1;
    g_bus.stop_after_rx = -1;
    m.sda_holding = false;
    m.hold_count = 0;
    m.filt_scl_locked = m.filt_sda_locked = false;
    lines_update();
}

void fake_hold_sda(uint8_t clocks)
{
    g_bus.sda_hold_clocks = clocks;
    m.sda_holding = clocks > 0u;
    m.hold_count = 0;
    lines_update();
}

void fake_hold_scl(bool held)
{
    g_bus.scl_held = held;
    lines_update();
}

void fake_lock_filters(void)
{
    m.filt_scl_locked = m.filt_sda_locked = true;
    busy_from_filters();
    sync_sr2();
}

/* ------------------------------------------------------------------ time and the CPU */

uint32_t hal_millis(void)
{
    return s_ms;
}

uint64_t hal_micros(void)
{
    s_now += 1000u;
    s_ms = (uint32_t)(s_now / 1000000u);
    hw_step();
    return s_now / 1000u;
}

uint64_t fake_now_ns(void) { return s_now; }

void fake_advance_ms(uint32_t ms)
{
    s_now += (uint64_t)ms * 1000000u;
    s_ms = (uint32_t)(s_now / 1000000u);
    hw_step();
}

uint32_t fake_i2c_cr1(void) { return R->CR1; }
uint32_t fake_i2c_sr2(void) { return R->SR2; }
bool fake_sda(void) { return m.sda; }

static bool ev_pending(void)
{
    uint32_t cr2 = R->CR2, sr1 = R->SR1;
    return (cr2 & I2C_CR2_ITEVTEN) != 0u &&
           ((sr1 & (I2C_SR1_SB | I2C_SR1_ADDR | I2C_SR1_BTF)) != 0u ||
            ((cr2 & I2C_CR2_ITBUFEN) != 0u && (sr1 & (I2C_SR1_RXNE | I2C_SR1_TXE)) != 0u));
}

static bool er_pending(void)
{
    return (R->CR2 & I2C_CR2_ITERREN) != 0u && (R->SR1 & I2C_SR1_ERRORS) != 0u;
}

static uint64_t latency(void)
{
    bool late = (R->SR1 & I2C_SR1_RXNE) != 0u && m.dr_byte == g_bus.late_rx_byte;
    return g_bus.latency_ns + (late ? g_bus.late_ns : 0u);
}

hal_i2c_status_t fake_run(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx,
                          size_t rx_len, uint32_t max_ms)
{
    g_bus.rx_clocked = 0;
    g_bus.stop_after_rx = -1;
    g_bus.tx_got = 0;
    g_bus.ev_calls = 0;
    g_bus.starts = 0;
    g_bus.scl_pulses = 0;
    g_bus.gpio_stops = 0;
    m.dr_byte = 0;
    uint64_t t0 = s_now;
    bool started = hal_i2c_start(addr, tx, tx_len, rx, rx_len);
    g_bus.start_ns = s_now - t0;
    if (!started) {
        return HAL_I2C_IDLE;
    }
    uint64_t end = s_now + (uint64_t)max_ms * 1000000u;
    uint64_t next_tick = (s_now / 1000000u + 1u) * 1000000u;
    uint64_t pending_since = UINT64_MAX;
    while (s_now < end) {
        hw_step();
        bool ev = ev_pending(), er = er_pending();
        if (ev || er) {
            pending_since = pending_since == UINT64_MAX ? s_now : pending_since;
            if (s_now - pending_since >= latency()) {
                if (er) {
                    I2C1_ER_IRQHandler();
                } else {
                    g_bus.ev_calls++;
                    I2C1_EV_IRQHandler();
                }
                pending_since = UINT64_MAX;
                s_now += ISR_NS;
                continue;
            }
        } else {
            pending_since = UINT64_MAX;
        }
        if (!ev && !er && s_now >= next_tick) {   /* SysTick and the thread: below I2C */
            s_ms = (uint32_t)(s_now / 1000000u);
            next_tick += 1000000u;
            hal_i2c_status_t st = hal_i2c_poll();
            if (st != HAL_I2C_BUSY) {
                return st;
            }
        }
        s_now += 250u;
    }
    return HAL_I2C_BUSY;
}
