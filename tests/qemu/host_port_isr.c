/*
 * host_port_isr.c - the STM32F411 port's interrupt state machines on the host:
 * firmware/ports/stm32f411/i2c.c (I2C1 EV/ER) and uart.c (USART2 rings).
 *
 * USART2, RCC and NVIC/SCB are plain pages mmap'ed at their STM32 addresses; I2C1 and
 * GPIOB are fake_i2c_bus.c's register-level fake with a LIS3DH-like slave, so the port's
 * code runs unchanged while the test decides what the bus does: reads of every length,
 * interrupts served late (USART2 has the higher priority), a spurious BERR, SDA held at
 * boot, a locked BUSY flag (ES0287), BTF with SCL held, a timeout from the tick; each
 * check is on what the slave saw (ACK/NACK per byte, where the STOP came) and on the
 * port's counters. QEMU models no I2C, so this is where the I2C sequences are checked.
 * Prints "N passed, N failed".
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>

#include "fake_i2c_bus.h"
#include "hal.h"
#include "port.h"

void USART2_IRQHandler(void);

static int s_passed, s_failed;
static const clock_info_t k_clock = { CLOCK_PLL_HSE, 100000000u, 50000000u, 100000000u, 100000000u };

const clock_info_t *port_clock_info(void) { return &k_clock; }

#define CHECK(cond) do { if (cond) { s_passed++; } else { s_failed++; \
    printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond); } } while (0)

/* ------------------------------------------------------------------ I2C */

#define BYTE_NS 22500u                    /* 9 clocks at 400 kHz */
#define SUB_STATUS (0x27u | 0x80u)        /* LIS3DH STATUS_REG, auto-increment */

static uint32_t s_recoveries, s_failures, s_berr, s_storms;

static void stats_mark(void)
{
    s_recoveries = g_port_i2c_stats.recoveries;
    s_failures = g_port_i2c_stats.recovery_failures;
    s_berr = g_port_i2c_stats.spurious_berr;
    s_storms = g_port_i2c_stats.ev_storms;
}

#define RECOVERED() (g_port_i2c_stats.recoveries - s_recoveries)
#define FAILED() (g_port_i2c_stats.recovery_failures - s_failures)

static void slave_fill(void)
{
    for (int i = 0; i < 7; i++) {
        g_slave_regs[0x27 + i] = (uint8_t)(0x51 + 0x11 * i);
    }
    g_slave_regs[0x0F] = 0x33;
}

/* What the LIS3DH saw of an n-byte read: bytes 1..n-1 ACKed, byte n NACKed, then STOP. */
static bool read_ended_right(int n)
{
    if (g_bus.rx_clocked != n || g_bus.stop_after_rx != n) {
        printf("  read of %d: %d bytes clocked, STOP after %d\n", n, g_bus.rx_clocked,
               g_bus.stop_after_rx);
        return false;
    }
    for (int i = 0; i < n; i++) {
        if (g_bus.acked[i] != (i < n - 1)) {
            printf("  read of %d: byte %d %s\n", n, i + 1, g_bus.acked[i] ? "ACKed" : "NACKed");
            return false;
        }
    }
    return true;
}

/* One LIS3DH sample read (write STATUS_REG's address, repeated start, read n). */
static hal_i2c_status_t read_sample(uint8_t *rx, size_t n)
{
    static const uint8_t sub[1] = { SUB_STATUS };
    memset(rx, 0, n);
    return fake_run(0x18, sub, 1, rx, n, 20);
}

static bool sample_ok(const uint8_t *rx, size_t n)
{
    return memcmp(rx, &g_slave_regs[0x27], n) == 0;
}

static void test_i2c_reads_of_every_length_end_with_nack_and_stop(void)
{
    uint8_t rx[8];
    for (size_t n = 1; n <= 8; n++) {
        fake_scenario_reset();
        stats_mark();
        CHECK(read_sample(rx, n) == HAL_I2C_DONE);
        CHECK(sample_ok(rx, n));
        CHECK(read_ended_right((int)n));
        CHECK(g_bus.tx_got == 1 && g_bus.tx_bytes[0] == SUB_STATUS);
        CHECK(g_bus.starts >= 2u);
        CHECK(RECOVERED() == 0u);                         /* a healthy bus: nothing to recover */
        CHECK(hal_i2c_poll() == HAL_I2C_IDLE);            /* a result is read once */
    }
}

static void test_i2c_late_rxne_on_a_7_byte_read(void)
{
    /* USART2 preempts I2C (BOARD_PRIO_USART2 < BOARD_PRIO_I2C): the interrupt for any byte
     * may come a byte time or more late. RM0383 method 1 (NACK at the second-to-last
     * RXNE) then ACKs byte 7 and the LIS3DH drives an 8th; the BTF sequence does not. */
    static const uint32_t late_ns[] = { BYTE_NS / 2u, BYTE_NS + BYTE_NS / 4u, 3u * BYTE_NS, 10u * BYTE_NS };
    static const size_t lens[] = { 7, 2, 3, 1 };
    uint8_t rx[7];
    for (size_t l = 0; l < sizeof lens / sizeof lens[0]; l++) {
        for (int k = 1; k <= (int)lens[l]; k++) {
            for (size_t d = 0; d < sizeof late_ns / sizeof late_ns[0]; d++) {
                fake_scenario_reset();
                g_bus.late_rx_byte = k;
                g_bus.late_ns = late_ns[d];
                bool ok = read_sample(rx, lens[l]) == HAL_I2C_DONE && sample_ok(rx, lens[l]) &&
                          read_ended_right((int)lens[l]);
                if (!ok) {
                    printf("  (read of %zu, byte %d served %u ns late)\n", lens[l], k, late_ns[d]);
                }
                CHECK(ok);
            }
        }
    }
    fake_scenario_reset();
    g_bus.latency_ns = 2u * BYTE_NS;                      /* every interrupt late */
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
}

static void test_i2c_sda_held_low_at_boot(void)
{
    uint8_t rx[7];
    /* the MCU reset while a LIS3DH was sending a 0: it lets go after k more clocks */
    for (uint8_t k = 1; k <= BOARD_I2C_RECOVERY_PULSES; k++) {
        fake_scenario_reset();
        fake_hold_sda(k);
        port_i2c_init();                                  /* a reset */
        stats_mark();
        CHECK(!fake_sda());
        CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
        CHECK(g_bus.scl_pulses == k + 1u);                /* k clocks, then the ES0287 pulse */
        CHECK(g_bus.gpio_stops == 1u);
        CHECK(RECOVERED() == 1u && FAILED() == 0u);
    }
    /* held for good: bounded (9 clocks), the transfer fails at once, the next start retries */
    fake_scenario_reset();
    fake_hold_sda(FAKE_HOLD_FOREVER);
    port_i2c_init();
    stats_mark();
    CHECK(read_sample(rx, 7) == HAL_I2C_TIMEOUT);
    CHECK(g_bus.start_ns < 500000u);                      /* well inside one tick */
    CHECK(g_bus.scl_pulses == BOARD_I2C_RECOVERY_PULSES && g_bus.starts == 0u);
    CHECK(FAILED() == 1u && RECOVERED() == 0u);
    CHECK(read_sample(rx, 7) == HAL_I2C_TIMEOUT && FAILED() == 2u);
    fake_hold_sda(0);                                     /* the device lets go */
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
    CHECK(RECOVERED() == 1u);
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && RECOVERED() == 1u);   /* once is enough */
}

static void test_i2c_busy_locked(void)
{
    uint8_t rx[7];
    fake_scenario_reset();
    fake_lock_filters();                                  /* lines high, BUSY stuck at 1 */
    stats_mark();
    CHECK((fake_i2c_sr2() & I2C_SR2_BUSY) != 0u && fake_sda());
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
    CHECK(RECOVERED() == 1u && FAILED() == 0u);
    CHECK(g_bus.scl_pulses == 1u && g_bus.gpio_stops == 1u);   /* SDA was free: no clocking */
    CHECK((fake_i2c_sr2() & I2C_SR2_BUSY) == 0u);
}

static void test_i2c_spurious_berr(void)
{
    uint8_t rx[7];
    fake_scenario_reset();
    g_bus.berr_at_rx_byte = 3;
    stats_mark();
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
    CHECK(g_port_i2c_stats.spurious_berr - s_berr == 1u);
    CHECK(RECOVERED() == 0u);
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && RECOVERED() == 0u);   /* nothing left in doubt */
}

static void test_i2c_btf_with_scl_held(void)
{
    uint8_t rx[7];
    fake_scenario_reset();
    g_bus.hold_scl_at_btf = true;                         /* the repeated START never comes */
    stats_mark();
    CHECK(read_sample(rx, 7) == HAL_I2C_TIMEOUT);
    CHECK(g_bus.ev_calls <= BOARD_I2C_EV_STORM + 8u);     /* bounded, SysTick runs again */
    CHECK(g_port_i2c_stats.ev_storms - s_storms == 1u);
    CHECK((I2C1->CR2 & (I2C_CR2_ITEVTEN | I2C_CR2_ITBUFEN)) == 0u);
    g_bus.hold_scl_at_btf = false;
    CHECK(read_sample(rx, 7) == HAL_I2C_TIMEOUT && FAILED() == 1u);   /* SCL still held */
    fake_hold_scl(false);
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
    CHECK(RECOVERED() == 1u);
}

static void test_i2c_timeout_from_the_tick(void)
{
    uint8_t rx[7];
    fake_scenario_reset();
    g_bus.hold_scl_at_rx_byte = 4;                        /* the LIS3DH stretches SCL for good */
    stats_mark();
    uint32_t t0 = hal_millis();
    CHECK(read_sample(rx, 7) == HAL_I2C_TIMEOUT);
    uint32_t took = hal_millis() - t0;
    CHECK(took >= BOARD_I2C_TIMEOUT_MS && took <= BOARD_I2C_TIMEOUT_MS + 1u);
    fake_hold_scl(false);
    g_bus.hold_scl_at_rx_byte = -1;
    CHECK(read_sample(rx, 7) == HAL_I2C_DONE && sample_ok(rx, 7) && read_ended_right(7));
    CHECK(RECOVERED() == 1u);                             /* the start after a timeout recovers */
}

static void test_i2c_write_only_and_address_nack(void)
{
    static const uint8_t tx[3] = { 0x20u | 0x80u, 0x77, 0x00 };
    uint8_t rx[1];
    fake_scenario_reset();
    CHECK(fake_run(0x19, tx, 3, NULL, 0, 20) == HAL_I2C_DONE);
    CHECK(g_bus.tx_got == 3 && g_slave_regs[0x20] == 0x77 && g_slave_regs[0x21] == 0x00);
    CHECK(g_bus.stop_after_rx == 0);
    CHECK(fake_run(0x1A, tx, 1, rx, 1, 20) == HAL_I2C_NACK);   /* nobody at 0x1A */
    CHECK(g_bus.stop_after_rx == 0 && g_bus.rx_clocked == 0);
    CHECK(fake_run(0x18, tx, 1, rx, 1, 20) == HAL_I2C_DONE);   /* and the bus is fine after */
}

/* ------------------------------------------------------------------ UART */

static void rx_byte(uint8_t b)
{
    USART2->DR = b;
    USART2->SR = USART_SR_RXNE;
    USART2_IRQHandler();
}

static void test_uart_rx_ring(void)
{
    uint8_t buf[300];
    for (int i = 0; i < 10; i++) {
        rx_byte((uint8_t)i);
    }
    CHECK(hal_uart_read(buf, 4) == 4 && buf[0] == 0 && buf[3] == 3);
    CHECK(hal_uart_read(buf, sizeof buf) == 6 && buf[5] == 9);
    CHECK(hal_uart_read(buf, sizeof buf) == 0);
    for (int i = 0; i < 300; i++) {                       /* more than the 256-byte ring */
        rx_byte((uint8_t)i);
    }
    CHECK(hal_uart_read(buf, sizeof buf) == 256 && buf[255] == 255);   /* the overflow is dropped */
}

static void test_uart_tx_ring(void)
{
    uint8_t out[600], got[600];
    for (int i = 0; i < 600; i++) {
        out[i] = (uint8_t)(i * 3);
    }
    CHECK(USART2->BRR == 54u);                            /* 50 MHz / 921600 */
    CHECK(hal_uart_tx_free() == 512u);
    CHECK(!hal_uart_write(out, 513));                     /* all or nothing */
    CHECK(hal_uart_tx_free() == 512u);
    CHECK(hal_uart_write(out, 300));
    CHECK(hal_uart_tx_free() == 212u);
    CHECK((USART2->CR1 & USART_CR1_TXEIE) != 0u);
    CHECK(!hal_uart_write(out, 213));
    int n = 0;
    for (int i = 0; i < 400 && (USART2->CR1 & USART_CR1_TXEIE) != 0u; i++) {
        USART2->DR = 0xFFFF;
        USART2->SR = USART_SR_TXE;
        USART2_IRQHandler();
        if (USART2->DR != 0xFFFF) {
            got[n++] = (uint8_t)USART2->DR;
        }
    }
    CHECK(n == 300 && memcmp(got, out, 300) == 0);
    CHECK((USART2->CR1 & USART_CR1_TXEIE) == 0u);         /* off once the ring is empty */
    CHECK(hal_uart_tx_free() == 512u);
}

static bool map_page(uintptr_t addr)
{
    void *p = mmap((void *)(addr & ~0xFFFu), 4096, PROT_READ | PROT_WRITE,
                   MAP_PRIVATE | MAP_ANONYMOUS | MAP_FIXED_NOREPLACE, -1, 0);
    return p == (void *)(addr & ~0xFFFu);
}

int main(void)
{
    const uintptr_t pages[] = { USART2_BASE, RCC_BASE, 0xE000E000u };
    for (size_t i = 0; i < sizeof pages / sizeof pages[0]; i++) {
        if (!map_page(pages[i])) {
            printf("cannot map the STM32 address %#lx on this host\n0 passed, 1 failed\n",
                   (unsigned long)pages[i]);
            return 1;
        }
    }
    if (!fake_init()) {                                   /* GPIO and I2C1: the bus fake */
        printf("0 passed, 1 failed\n");
        return 1;
    }
    slave_fill();
    port_i2c_init();
    port_uart_init();
    CHECK((USART2->CR1 & (USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE)) ==
          (USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE));
    CHECK((NVIC_ISER(IRQ_USART2 >> 5) & (1u << (IRQ_USART2 & 31u))) != 0u);
    CHECK(I2C1->TRISE == 16u && (I2C1->CR2 & I2C_CR2_FREQ_MASK) == 50u);
    CHECK(I2C1->CCR == (I2C_CCR_FS | 42u));
    test_i2c_reads_of_every_length_end_with_nack_and_stop();
    test_i2c_write_only_and_address_nack();
    test_i2c_late_rxne_on_a_7_byte_read();
    test_i2c_spurious_berr();
    test_i2c_sda_held_low_at_boot();
    test_i2c_busy_locked();
    test_i2c_btf_with_scl_held();
    test_i2c_timeout_from_the_tick();
    test_uart_rx_ring();
    test_uart_tx_ring();
    printf("%d passed, %d failed\n", s_passed, s_failed);
    return s_failed ? 1 : 0;
}
