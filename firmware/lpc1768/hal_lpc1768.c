/* The LPC1768 HAL of the hhr robot firmware (mbed LPC1768 board).
 *
 * Pins (mbed DIP numbers):
 *   p26 P2.0  STEP       p25 P2.1  DIR        p24 P2.2 VALVE (MOSFET)  p23 P2.3 VIBRATION (MOSFET)
 *   p5  P0.9  END STOP (to ground, pull-up)   p6  P0.8 TRIGGER (to ground, pull-up)
 *   p7  P0.7  XAAR SCLK  p8  P0.6  XAAR DATA  p9  P0.0 XAAR FIRE
 *   p22 P2.4  PITCH SERVO (PWM1.5)    p21 P2.5  YAW SERVO (PWM1.6)   (five-axis robot build)
 *   USBTX/USBRX: UART0 P0.2/P0.3 through the mbed interface chip (the host's /dev/ttyACM0)
 */
#include "hal_lpc1768.h"

#include "lpc1768.h"

#define BIT(n) (1u << (n))
#define STEP_PIN BIT(0)
#define DIR_PIN BIT(1)
#define VALVE_PIN BIT(2)
#define VIB_PIN BIT(3)
#define ENDSTOP_PIN BIT(9)
#define TRIGGER_PIN BIT(8)
#define XAAR_SCLK BIT(7)
#define XAAR_DATA BIT(6)
#define XAAR_FIRE BIT(0)

/* 115200 baud from PCLK 24 MHz: divisor 13 (0.16 % error). The link carries
 * ~5.4 kB/s (200 Hz STATE, 10 Hz STATUS) of its 11.5 kB/s. */
#define UART_DIVISOR 13u

/* Ring buffers sized for 40 ms of traffic at 115200 baud (460 B), rounded up to a power of two. */
#define RX_SIZE 512u
#define TX_SIZE 1024u
static volatile uint8_t rx_buf[RX_SIZE], tx_buf[TX_SIZE];
static volatile uint32_t rx_head, rx_tail, tx_head, tx_tail;
volatile uint32_t lpc_ticks;
static volatile uint32_t t1_high, t1_last;
static uint32_t (*step_isr)(void *);
static void *step_ctx;

static void feed(void) {
  SC_PLL0FEED = 0xAA;
  SC_PLL0FEED = 0x55;
}

static void clocks(void) {
  SC_SCS = BIT(5);  /* main oscillator on */
  while (!(SC_SCS & BIT(6))) {
  }
  SC_CCLKCFG = 2;     /* CPU = PLL / 3 */
  SC_CLKSRCSEL = 1;   /* PLL from the main oscillator */
  SC_PLL0CFG = 11;    /* M = 12, N = 1: 2 * 12 * 12 MHz = 288 MHz */
  feed();
  SC_PLL0CON = 1;
  feed();
  while (!(SC_PLL0STAT & BIT(26))) {
  }
  SC_FLASHCFG = (4u << 12) | 0x03Au;  /* 5 CPU clocks per flash access at 96 MHz */
  SC_PLL0CON = 3;
  feed();
  while ((SC_PLL0STAT & (BIT(24) | BIT(25))) != (BIT(24) | BIT(25))) {
  }
}

void lpc_init(void) {
  clocks();
  SC_PCONP |= PCONP_TIM0 | PCONP_TIM1 | PCONP_UART0 | PCONP_GPIO;
  FIO_DIR(2) |= STEP_PIN | DIR_PIN | VALVE_PIN | VIB_PIN;
  FIO_CLR(2) = STEP_PIN | DIR_PIN | VALVE_PIN | VIB_PIN;
  FIO_DIR(0) |= XAAR_SCLK | XAAR_DATA | XAAR_FIRE;
  FIO_DIR(0) &= ~(ENDSTOP_PIN | TRIGGER_PIN);  /* inputs with the reset-default pull-ups */
  /* UART0 on P0.2 / P0.3 */
  PINSEL0 = (PINSEL0 & ~(0xFu << 4)) | (0x5u << 4);
  U0_LCR = 0x83;  /* 8N1, divisor latch */
  U0_DLL = UART_DIVISOR;
  U0_DLM = 0;
  U0_LCR = 0x03;
  U0_FCR = 0x07;  /* FIFOs on and cleared */
  U0_IER = 0x01;  /* receive interrupt; the transmit one is enabled while there is data */
  NVIC_ISER0 = BIT(IRQ_UART0);
  /* TIMER1: free-running microsecond clock */
  TIM_PR(1) = PCLK_HZ / 1000000u - 1u;
  TIM_TCR(1) = 2;
  TIM_TCR(1) = 1;
}

int64_t lpc_now_us(void) {
  /* called from the main loop only (at least every ms), so a wrap is never missed */
  uint32_t t = TIM_TC(1);
  if (t < t1_last) t1_high++;
  t1_last = t;
  return (int64_t)(((uint64_t)t1_high << 32) | t);
}

void UART0_IRQHandler(void) {
  while (U0_LSR & LSR_RDR) {
    uint8_t b = (uint8_t)U0_RBR;
    uint32_t next = (rx_head + 1u) % RX_SIZE;
    if (next != rx_tail) {  /* full: drop; the frame's CRC will fail and it is counted */
      rx_buf[rx_head] = b;
      rx_head = next;
    }
  }
  while ((U0_LSR & LSR_THRE) && tx_tail != tx_head) {
    for (int k = 0; k < 16 && tx_tail != tx_head; k++) {  /* the THR FIFO holds 16 */
      U0_THR = tx_buf[tx_tail];
      tx_tail = (tx_tail + 1u) % TX_SIZE;
    }
  }
  if (tx_tail == tx_head) U0_IER = 0x01;
}

size_t lpc_uart_read(uint8_t *p, size_t cap) {
  size_t n = 0;
  while (n < cap && rx_tail != rx_head) {
    p[n++] = rx_buf[rx_tail];
    rx_tail = (rx_tail + 1u) % RX_SIZE;
  }
  return n;
}

static void hal_write(void *ctx, const uint8_t *p, size_t n) {
  (void)ctx;
  uint32_t used = (tx_head - tx_tail + TX_SIZE) % TX_SIZE;
  if (used + n >= TX_SIZE) return;  /* a whole frame or nothing: never a torn frame */
  for (size_t i = 0; i < n; i++) {
    tx_buf[tx_head] = p[i];
    tx_head = (tx_head + 1u) % TX_SIZE;
  }
  U0_IER = 0x03;  /* THRE interrupt drains it */
}

static void short_delay(void) {
  /* >= 1 us STEP high / data setup for the driver and the head (96 cycles at 96 MHz) */
  for (volatile int i = 0; i < 24; i++) {
  }
}

static void hal_step(void *ctx, bool forward) {
  (void)ctx;
  if (forward) FIO_SET(2) = DIR_PIN;
  else FIO_CLR(2) = DIR_PIN;
  FIO_SET(2) = STEP_PIN;
  short_delay();
  FIO_CLR(2) = STEP_PIN;
}

static void hal_valve(void *ctx, bool open) {
  (void)ctx;
  if (open) FIO_SET(2) = VALVE_PIN;
  else FIO_CLR(2) = VALVE_PIN;
}

static void hal_vibration(void *ctx, bool on) {
  (void)ctx;
  if (on) FIO_SET(2) = VIB_PIN;
  else FIO_CLR(2) = VIB_PIN;
}

static bool hal_endstop(void *ctx) {
  (void)ctx;
  return !(FIO_PIN(0) & ENDSTOP_PIN);  /* switch to ground: low when closed */
}

static bool hal_trigger(void *ctx) {
  (void)ctx;
  return !(FIO_PIN(0) & TRIGGER_PIN);
}

static void hal_nozzle_fire(void *ctx, const uint8_t mask[16]) {
  (void)ctx;
  /* Xaar 128: shift the 128 nozzle bits in (nozzle 127 first), then one fire pulse latches and fires */
  for (int i = 127; i >= 0; i--) {
    if (mask[i / 8] >> (i % 8) & 1) FIO_SET(0) = XAAR_DATA;
    else FIO_CLR(0) = XAAR_DATA;
    FIO_SET(0) = XAAR_SCLK;
    short_delay();
    FIO_CLR(0) = XAAR_SCLK;
  }
  FIO_SET(0) = XAAR_FIRE;
  short_delay();
  FIO_CLR(0) = XAAR_FIRE;
}

static void hal_servo(void *ctx, unsigned idx, uint16_t pulse_us) {
  (void)ctx;
  /* a 0 width holds the output low: no pulses, the servo goes limp */
  if (idx == 0) PWM1_MR5 = pulse_us;
  else PWM1_MR6 = pulse_us;
  PWM1_LER = (1u << 5) | (1u << 6);  /* latch at the next period */
}

void lpc_servo_init(void) {
  SC_PCONP |= PCONP_PWM1;
  PINSEL4 = (PINSEL4 & ~(0xFu << 8)) | (0x5u << 8);  /* P2.4, P2.5: PWM1.5, PWM1.6 */
  PWM1_PR = PCLK_HZ / 1000000u - 1u;                 /* 1 us per count */
  PWM1_MR0 = 20000;                                  /* 50 Hz servo frame */
  PWM1_MR5 = PWM1_MR6 = 0;
  PWM1_MCR = 2;                                      /* reset on MR0 */
  PWM1_PCR = (1u << 13) | (1u << 14);                /* single-edge outputs 5 and 6 */
  PWM1_LER = 1u | (1u << 5) | (1u << 6);
  PWM1_TCR = 0x09;                                   /* counter and PWM mode on */
}

fw_hal_t lpc_hal(void) {
  fw_hal_t h = {.ctx = 0, .write = hal_write, .step = hal_step, .set_valve = hal_valve,
                .set_vibration = hal_vibration, .endstop = hal_endstop, .trigger = hal_trigger,
                .nozzle_fire = hal_nozzle_fire, .set_servo = hal_servo, .imu = 0};
  return h;
}

void TIMER0_IRQHandler(void) {
  TIM_IR(0) = 1;
  uint32_t period = step_isr(step_ctx);
  TIM_MR0(0) += period;  /* relative to the last match: no drift from interrupt latency */
}

void lpc_step_timer_start(uint32_t (*isr)(void *), void *ctx) {
  step_isr = isr;
  step_ctx = ctx;
  TIM_PR(0) = PCLK_HZ / 1000000u - 1u;  /* 1 us per count */
  TIM_MR0(0) = 1000;
  TIM_MCR(0) = 1;  /* interrupt on MR0, free-running TC */
  TIM_TCR(0) = 2;
  TIM_TCR(0) = 1;
  NVIC_ISER0 = BIT(IRQ_TIMER0);
}

void lpc_wdt_start(void) {
  /* A hung main loop resets the chip within 50 ms; after reset every pin is an input, so the
     valve/vibration MOSFETs (pulled down) turn off and the step pulses stop. */
  WDT_CLKSEL = 0;      /* IRC: 4 MHz / 4 = 1 MHz */
  WDT_TC = 50000;      /* 50 ms */
  WDT_MOD = 0x03;      /* enable, reset on timeout */
  lpc_wdt_feed();
}

void lpc_wdt_feed(void) {
  __asm volatile("cpsid i");  /* the feed sequence must not be interrupted */
  WDT_FEED = 0xAA;
  WDT_FEED = 0x55;
  __asm volatile("cpsie i");
}

void SysTick_Handler(void) { lpc_ticks++; }

void lpc_systick_start(void) {
  SYST_RVR = CCLK_HZ / 1000u - 1u;
  SYST_CVR = 0;
  SYST_CSR = 7;  /* core clock, interrupt, enable */
}
