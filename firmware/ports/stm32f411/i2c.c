/*
 * i2c.c - I2C1 master (PB8 SCL, PB9 SDA) driven by its event and error
 * interrupts (RM0383 18.3.3, master transmitter / receiver sequences).
 *
 * hal_i2c_start() sets up a transfer and generates START; the EV handler walks
 * SB -> ADDR -> TXE/BTF (write phase) -> repeated START -> ADDR -> RXNE/BTF (read
 * phase) -> STOP, the ER handler ends it on a NACK (AF) or an arbitration loss /
 * overrun. The handlers only move bytes and set the result. hal_i2c_poll()
 * (thread) reads the result and ends a transfer that has not finished
 * BOARD_I2C_TIMEOUT_MS after its start with HAL_I2C_TIMEOUT.
 *
 * Reads end with RM0383's method 2 (I2C is not the highest priority: USART2 is),
 * so what the slave sees does not depend on interrupt latency: with SCL stretched
 * by BTF, N > 2 clears ACK before reading byte N-2 and sets STOP before reading
 * N-1 and N; N = 2 sets POS before ADDR is cleared and ends at BTF; N = 1 clears
 * ACK and sets STOP around the ADDR clear (EV6_3).
 *
 * Bus recovery (bus_recover, thread context, bounded, waits on hal_micros()): the
 * first start after reset, a start that finds BUSY set, and the start after a
 * timeout or an error switch SCL/SDA to open-drain GPIO, clock SCL (at most
 * BOARD_I2C_RECOVERY_PULSES) until SDA is released, then run ES0287's BUSY
 * lock-up sequence (SDA low, SCL low, SCL high, SDA high: a START and a STOP that
 * reset every slave), back to AF, SWRST, re-initialise. If the bus stays held the
 * transfer ends at once with HAL_I2C_TIMEOUT and the next start tries again, so
 * the driver's sensor fault latches only while recovery fails.
 *
 * Also: a spurious BERR (ES0287: master mode) is cleared and counted, the transfer
 * goes on; an event interrupt that fires BOARD_I2C_EV_STORM times in a row
 * without progress (BTF stuck while SCL is held low) ends the transfer, so SysTick
 * and the tick are never starved.
 */
#include "gpio.h"
#include "hal.h"
#include "port.h"

typedef enum { PHASE_WRITE = 0, PHASE_READ } i2c_phase_t;

typedef struct {
    volatile uint8_t status;      /* hal_i2c_status_t */
    volatile uint8_t phase;       /* i2c_phase_t */
    volatile uint8_t restarting;  /* repeated START requested, waiting for SB */
    uint8_t addr;
    const uint8_t *tx;
    uint8_t *rx;
    uint16_t tx_len, rx_len;
    volatile uint16_t tx_pos, rx_pos;
    volatile uint16_t idle_events; /* EV interrupts in a row that moved nothing */
    uint32_t start_ms;
    volatile bool suspect;        /* reset, timeout, error or storm: recover before the next start */
    volatile bool suspect_error;  /* ... and not only a reset: the recovery counts */
} i2c_xfer_t;

static i2c_xfer_t g_i2c;
volatile port_i2c_stats_t g_port_i2c_stats;

static const board_pin_t k_scl = BOARD_I2C_SCL;
static const board_pin_t k_sda = BOARD_I2C_SDA;

static void i2c_configure(void)
{
    uint32_t pclk_mhz = port_clock_info()->pclk1_hz / 1000000u;
    I2C1->CR1 = I2C_CR1_SWRST;
    I2C1->CR1 = 0;
    I2C1->CR2 = pclk_mhz & I2C_CR2_FREQ_MASK;
    /* Fast mode, duty 2: T_high = CCR x T_pclk, T_low = 2 x CCR x T_pclk. */
    uint32_t ccr = (port_clock_info()->pclk1_hz + 3u * BOARD_I2C_HZ - 1u) / (3u * BOARD_I2C_HZ);
    I2C1->CCR = I2C_CCR_FS | (ccr < 1u ? 1u : ccr);
    I2C1->TRISE = (pclk_mhz * 300u) / 1000u + 1u;   /* 300 ns max rise time in fast mode */
    I2C1->CR1 = I2C_CR1_PE;
}

static void i2c_pins_alternate(void)
{
    gpio_alternate(k_scl, BOARD_I2C_AF, true, GPIO_PULL_UP);
    gpio_alternate(k_sda, BOARD_I2C_AF, true, GPIO_PULL_UP);
}

void port_i2c_init(void)
{
    RCC->AHB1ENR |= RCC_AHB1ENR_GPIOBEN;
    RCC->APB1ENR |= RCC_APB1ENR_I2C1EN;
    RCC->APB1RSTR |= RCC_APB1RSTR_I2C1RST;
    RCC->APB1RSTR &= ~RCC_APB1RSTR_I2C1RST;
    i2c_pins_alternate();
    i2c_configure();
    g_i2c.status = HAL_I2C_IDLE;
    g_i2c.suspect = true;                  /* a slave may hold SDA from before the reset */
    nvic_enable(IRQ_I2C1_EV, BOARD_PRIO_I2C);
    nvic_enable(IRQ_I2C1_ER, BOARD_PRIO_I2C);
}

/* ------------------------------------------------------------------ bus recovery (thread) */

/* Wait us microseconds of hal_micros() (a spin bound too, in case the clock does not move). */
static void delay_us(uint32_t us)
{
    uint64_t t0 = hal_micros();
    for (uint32_t spins = 0; hal_micros() - t0 < us && spins < us * 100u; spins++) {
        /* the half period of the recovery clock */
    }
}

/* Wait until pin p reads level, at most max_us of hal_micros() (and a spin bound in case
 * the clock does not move); true if it got there. */
static bool line_wait(board_pin_t p, bool level, uint32_t max_us)
{
    uint64_t t0 = hal_micros();
    for (uint32_t spins = 0; gpio_read(p) != level; spins++) {
        if (hal_micros() - t0 >= max_us || spins >= max_us * 100u) {
            return false;
        }
    }
    return true;
}

/* Drive pin p (released = high) and hold it for half an SCL period; false if the line
 * did not follow within BOARD_I2C_LINE_WAIT_US (a slave stretching SCL, a held SDA). */
static bool line_set(board_pin_t p, bool level)
{
    gpio_open_drain(p, level);
    delay_us(BOARD_I2C_RECOVERY_HALF_US);
    return line_wait(p, level, BOARD_I2C_LINE_WAIT_US);
}

/* Clock SCL until the slave lets SDA go (it may be in the middle of sending a 0). */
static bool bus_clock_sda_free(void)
{
    for (uint32_t i = 0; i < BOARD_I2C_RECOVERY_PULSES && !gpio_read(k_sda); i++) {
        if (!line_set(k_scl, false) || !line_set(k_scl, true)) {
            return false;
        }
    }
    return gpio_read(k_sda);
}

/* ES0287 "I2C analog filter may provide wrong value, locking BUSY flag": a transition
 * on each line in GPIO mode, checked in IDR. On the bus it is a START then a STOP. */
static bool bus_filter_unlock(void)
{
    return line_set(k_sda, false) && line_set(k_scl, false) &&
           line_set(k_scl, true) && line_set(k_sda, true);
}

/* Thread, from hal_i2c_start only: free the bus and re-initialise the peripheral.
 * True when the bus is idle afterwards; counts a recovery if something was wrong. */
static bool bus_recover(void)
{
    bool wrong = g_i2c.suspect_error || (I2C1->SR2 & I2C_SR2_BUSY) != 0u;
    I2C1->CR1 = 0;                         /* PE off: the pins are GPIO from here */
    gpio_open_drain(k_sda, true);
    bool ok = line_set(k_scl, true);       /* SCL released (a stretching slave lets go) */
    wrong = wrong || !gpio_read(k_sda);
    ok = ok && bus_clock_sda_free() && bus_filter_unlock();
    i2c_pins_alternate();
    i2c_configure();                       /* SWRST clears BUSY once the filters follow */
    ok = ok && (I2C1->SR2 & I2C_SR2_BUSY) == 0u;
    if (!ok) {
        g_port_i2c_stats.recovery_failures++;
        g_i2c.suspect_error = true;        /* the one that finally frees the bus counts */
        return false;
    }
    g_i2c.suspect = false;
    g_i2c.suspect_error = false;
    if (wrong) {
        g_port_i2c_stats.recoveries++;
    }
    return true;
}

uint32_t hal_i2c_recoveries(void)
{
    return g_port_i2c_stats.recoveries;
}

/* ------------------------------------------------------------------ transfers */

/* Handler context: the transfer is over; no more interrupts until the next start. */
static void i2c_finish(hal_i2c_status_t status)
{
    I2C1->CR2 &= ~(I2C_CR2_ITEVTEN | I2C_CR2_ITBUFEN | I2C_CR2_ITERREN);
    I2C1->CR1 &= ~I2C_CR1_POS;
    g_i2c.status = (uint8_t)status;
}

bool hal_i2c_start(uint8_t addr, const uint8_t *tx, size_t tx_len, uint8_t *rx, size_t rx_len)
{
    if (g_i2c.status == HAL_I2C_BUSY || tx_len > 0xFFFFu || rx_len > 0xFFFFu) {
        return false;
    }
    bool stop_pending = (I2C1->CR1 & I2C_CR1_STOP) != 0u;
    if (stop_pending && !g_i2c.suspect) {
        return false;                      /* the last STOP is still on the bus (a few us) */
    }
    if ((g_i2c.suspect || (I2C1->SR2 & I2C_SR2_BUSY) != 0u) && !bus_recover()) {
        g_i2c.suspect = true;
        g_i2c.status = HAL_I2C_TIMEOUT;    /* the bus is held: this transfer cannot start */
        return true;
    }
    g_i2c.addr = addr;
    g_i2c.tx = tx;
    g_i2c.rx = rx;
    g_i2c.tx_len = (uint16_t)tx_len;
    g_i2c.rx_len = (uint16_t)rx_len;
    g_i2c.tx_pos = 0;
    g_i2c.rx_pos = 0;
    g_i2c.restarting = 0;
    g_i2c.idle_events = 0;
    g_i2c.phase = (tx_len > 0u || rx_len == 0u) ? PHASE_WRITE : PHASE_READ;
    g_i2c.start_ms = hal_millis();
    g_i2c.status = HAL_I2C_BUSY;
    I2C1->SR1 = 0;                         /* clear stale error flags (rc_w0) */
    I2C1->CR1 = (I2C1->CR1 & ~I2C_CR1_POS) | I2C_CR1_ACK;
    I2C1->CR2 |= I2C_CR2_ITEVTEN | I2C_CR2_ITBUFEN | I2C_CR2_ITERREN;
    I2C1->CR1 |= I2C_CR1_START;
    return true;
}

/* ADDR of the read phase: the end of the read is set up while SCL is stretched. */
static void i2c_on_addr_read(void)
{
    if (g_i2c.rx_len == 1u) {
        I2C1->CR1 &= ~I2C_CR1_ACK;         /* EV6_3: NACK the byte, STOP once ADDR is cleared */
        (void)I2C1->SR2;
        I2C1->CR1 |= I2C_CR1_STOP;
        return;                            /* RXNE (ITBUFEN on) brings the byte */
    }
    if (g_i2c.rx_len == 2u) {
        I2C1->CR1 |= I2C_CR1_POS;          /* ACK now applies to the next byte (byte 2) */
        (void)I2C1->SR2;
        I2C1->CR1 &= ~I2C_CR1_ACK;         /* byte 1 ACKed, byte 2 NACKed */
        I2C1->CR2 &= ~I2C_CR2_ITBUFEN;     /* wait for BTF: both bytes in, SCL stretched */
        return;
    }
    (void)I2C1->SR2;
    if (g_i2c.rx_len == 3u) {
        I2C1->CR2 &= ~I2C_CR2_ITBUFEN;     /* byte 1 waits in DR for BTF */
    }
}

static void i2c_on_addr(void)
{
    if (g_i2c.phase == PHASE_READ) {
        i2c_on_addr_read();
        return;
    }
    (void)I2C1->SR2;                       /* SR1 then SR2 clears ADDR */
    if (g_i2c.tx_len == 0u) {
        I2C1->CR1 |= I2C_CR1_STOP;         /* address-only probe */
        i2c_finish(HAL_I2C_DONE);
    }
}

/* Returns true if it moved the transfer on. */
static bool i2c_on_write(uint32_t sr1)
{
    if ((sr1 & I2C_SR1_TXE) != 0u && g_i2c.tx_pos < g_i2c.tx_len) {
        I2C1->DR = g_i2c.tx[g_i2c.tx_pos];
        g_i2c.tx_pos = (uint16_t)(g_i2c.tx_pos + 1u);
        return true;
    }
    if ((sr1 & I2C_SR1_BTF) == 0u) {
        bool was_on = (I2C1->CR2 & I2C_CR2_ITBUFEN) != 0u;
        I2C1->CR2 &= ~I2C_CR2_ITBUFEN;     /* last byte shifting out: wait for BTF only */
        return was_on;
    }
    if (g_i2c.rx_len > 0u) {
        g_i2c.phase = PHASE_READ;
        g_i2c.restarting = 1;              /* ITBUFEN comes back with SB */
        I2C1->CR1 |= I2C_CR1_START;        /* repeated START for the read */
        return true;
    }
    I2C1->CR1 |= I2C_CR1_STOP;
    i2c_finish(HAL_I2C_DONE);
    return true;
}

static void i2c_take_byte(void)
{
    g_i2c.rx[g_i2c.rx_pos] = (uint8_t)I2C1->DR;
    g_i2c.rx_pos = (uint16_t)(g_i2c.rx_pos + 1u);
}

/* Returns true if it moved the transfer on. */
static bool i2c_on_read(uint32_t sr1)
{
    uint16_t left = (uint16_t)(g_i2c.rx_len - g_i2c.rx_pos);
    bool btf = (sr1 & I2C_SR1_BTF) != 0u;
    if ((sr1 & I2C_SR1_RXNE) == 0u || left == 0u) {
        return false;
    }
    if (left == 1u) {                      /* N = 1: NACK and STOP were set at ADDR */
        i2c_take_byte();
        i2c_finish(HAL_I2C_DONE);
        return true;
    }
    if (left == 2u) {                      /* bytes N-1 (DR) and N (shift register) are in */
        if (!btf) {
            return false;
        }
        I2C1->CR1 |= I2C_CR1_STOP;
        i2c_take_byte();
        i2c_take_byte();
        i2c_finish(HAL_I2C_DONE);
        return true;
    }
    if (left == 3u) {                      /* N-2 in DR, N-1 in the shift register, SCL held */
        if (!btf) {
            I2C1->CR2 &= ~I2C_CR2_ITBUFEN;
            return false;
        }
        I2C1->CR1 &= ~I2C_CR1_ACK;         /* byte N is NACKed */
        i2c_take_byte();
        return true;
    }
    i2c_take_byte();
    if (left == 4u) {
        I2C1->CR2 &= ~I2C_CR2_ITBUFEN;     /* from here on the end waits for BTF */
    }
    return true;
}

/* Handler context: a storm (BTF set while the bus is held) or a stuck restart. */
static void i2c_abort_storm(void)
{
    g_port_i2c_stats.ev_storms++;
    g_i2c.suspect = true;
    g_i2c.suspect_error = true;
    i2c_finish(HAL_I2C_TIMEOUT);
}

void I2C1_EV_IRQHandler(void)
{
    uint32_t sr1 = I2C1->SR1;
    if (g_i2c.status != HAL_I2C_BUSY) {
        I2C1->CR2 &= ~(I2C_CR2_ITEVTEN | I2C_CR2_ITBUFEN);
        return;
    }
    bool moved = true;
    if ((sr1 & I2C_SR1_SB) != 0u) {
        g_i2c.restarting = 0;
        I2C1->CR2 |= I2C_CR2_ITBUFEN;
        I2C1->DR = (uint32_t)(g_i2c.addr << 1) | (g_i2c.phase == PHASE_READ ? 1u : 0u);
    } else if (g_i2c.restarting) {
        moved = false;                     /* BTF stays set until the repeated START */
    } else if ((sr1 & I2C_SR1_ADDR) != 0u) {
        i2c_on_addr();
    } else if (g_i2c.phase == PHASE_WRITE) {
        moved = i2c_on_write(sr1);
    } else {
        moved = i2c_on_read(sr1);
    }
    if (moved) {
        g_i2c.idle_events = 0;
    } else if (++g_i2c.idle_events >= BOARD_I2C_EV_STORM) {
        i2c_abort_storm();
    }
}

void I2C1_ER_IRQHandler(void)
{
    uint32_t sr1 = I2C1->SR1;
    I2C1->SR1 = ~(sr1 & I2C_SR1_ERRORS) & 0xFFFFu;   /* clear the flags seen */
    if ((sr1 & I2C_SR1_BERR) != 0u) {
        g_port_i2c_stats.spurious_berr++;  /* ES0287: no effect on a master's transfer */
    }
    if (g_i2c.status != HAL_I2C_BUSY || (sr1 & (I2C_SR1_ERRORS & ~I2C_SR1_BERR)) == 0u) {
        return;
    }
    I2C1->CR1 |= I2C_CR1_STOP;
    if ((sr1 & I2C_SR1_AF) != 0u) {
        i2c_finish(HAL_I2C_NACK);
    } else {
        g_i2c.suspect = true;              /* ARLO / OVR / TIMEOUT: recover before the next */
        g_i2c.suspect_error = true;
        i2c_finish(HAL_I2C_TIMEOUT);
    }
}

/* Thread: end a transfer that ran out of time; the handlers are masked meanwhile. */
static void i2c_abort_if_late(void)
{
    if ((uint32_t)(hal_millis() - g_i2c.start_ms) < BOARD_I2C_TIMEOUT_MS) {
        return;
    }
    nvic_disable(IRQ_I2C1_EV);
    nvic_disable(IRQ_I2C1_ER);
    if (g_i2c.status == HAL_I2C_BUSY) {
        I2C1->CR2 &= ~(I2C_CR2_ITEVTEN | I2C_CR2_ITBUFEN | I2C_CR2_ITERREN);
        I2C1->CR1 |= I2C_CR1_STOP;
        g_i2c.suspect = true;
        g_i2c.suspect_error = true;
        g_i2c.status = HAL_I2C_TIMEOUT;
    }
    nvic_enable(IRQ_I2C1_EV, BOARD_PRIO_I2C);
    nvic_enable(IRQ_I2C1_ER, BOARD_PRIO_I2C);
}

hal_i2c_status_t hal_i2c_poll(void)
{
    if (g_i2c.status == HAL_I2C_BUSY) {
        i2c_abort_if_late();
    }
    hal_i2c_status_t status = (hal_i2c_status_t)g_i2c.status;
    if (status != HAL_I2C_BUSY) {
        g_i2c.status = HAL_I2C_IDLE;       /* a result is read once */
    }
    return status;
}
