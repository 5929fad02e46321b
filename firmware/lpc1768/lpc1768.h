/* The few LPC1768 registers the HAL uses (UM10360, LPC176x/5x user manual). */
#ifndef HHR_LPC1768_H
#define HHR_LPC1768_H
#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(addr))

/* System control (UM10360 ch. 3-4) */
#define SC_FLASHCFG REG(0x400FC000u)
#define SC_PLL0CON REG(0x400FC080u)
#define SC_PLL0CFG REG(0x400FC084u)
#define SC_PLL0STAT REG(0x400FC088u)
#define SC_PLL0FEED REG(0x400FC08Cu)
#define SC_PCONP REG(0x400FC0C4u)
#define SC_CCLKCFG REG(0x400FC104u)
#define SC_CLKSRCSEL REG(0x400FC10Cu)
#define SC_SCS REG(0x400FC1A0u)
#define PCONP_TIM0 (1u << 1)
#define PCONP_TIM1 (1u << 2)
#define PCONP_UART0 (1u << 3)
#define PCONP_GPIO (1u << 15)

#define PCONP_PWM1 (1u << 6)

/* PWM1 (ch. 24) */
#define PWM1_TCR REG(0x40018004u)
#define PWM1_PR REG(0x4001800Cu)
#define PWM1_MCR REG(0x40018014u)
#define PWM1_MR0 REG(0x40018018u)
#define PWM1_MR5 REG(0x40018044u)
#define PWM1_MR6 REG(0x40018048u)
#define PWM1_PCR REG(0x4001804Cu)
#define PWM1_LER REG(0x40018050u)

/* Pin connect (ch. 8) */
#define PINSEL4 REG(0x4002C010u)
#define PINSEL0 REG(0x4002C000u)
#define PINMODE0 REG(0x4002C040u)

/* Fast GPIO (ch. 9): port n at 0x2009C000 + 0x20 n */
#define FIO_DIR(n) REG(0x2009C000u + 0x20u * (n))
#define FIO_PIN(n) REG(0x2009C014u + 0x20u * (n))
#define FIO_SET(n) REG(0x2009C018u + 0x20u * (n))
#define FIO_CLR(n) REG(0x2009C01Cu + 0x20u * (n))

/* UART0 (ch. 14) */
#define U0_RBR REG(0x4000C000u)
#define U0_THR REG(0x4000C000u)
#define U0_DLL REG(0x4000C000u)
#define U0_DLM REG(0x4000C004u)
#define U0_IER REG(0x4000C004u)
#define U0_IIR REG(0x4000C008u)
#define U0_FCR REG(0x4000C008u)
#define U0_LCR REG(0x4000C00Cu)
#define U0_LSR REG(0x4000C014u)
#define LSR_RDR (1u << 0)
#define LSR_THRE (1u << 5)

/* Timers (ch. 21) */
#define TIM_BASE(n) (0x40004000u + 0x4000u * (n))
#define TIM_IR(n) REG(TIM_BASE(n) + 0x00u)
#define TIM_TCR(n) REG(TIM_BASE(n) + 0x04u)
#define TIM_TC(n) REG(TIM_BASE(n) + 0x08u)
#define TIM_PR(n) REG(TIM_BASE(n) + 0x0Cu)
#define TIM_MCR(n) REG(TIM_BASE(n) + 0x14u)
#define TIM_MR0(n) REG(TIM_BASE(n) + 0x18u)

/* Watchdog timer (ch. 28), clocked from the 4 MHz IRC through a fixed /4 */
#define WDT_MOD REG(0x40000000u)
#define WDT_TC REG(0x40000004u)
#define WDT_FEED REG(0x40000008u)
#define WDT_CLKSEL REG(0x40000010u)

/* Cortex-M3 core */
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define NVIC_ISER0 REG(0xE000E100u)
#define IRQ_TIMER0 1u
#define IRQ_UART0 5u

/* 12 MHz crystal on the mbed; PLL0 at 288 MHz / 3 = 96 MHz CPU, peripherals at CCLK / 4 = 24 MHz. */
#define CCLK_HZ 96000000u
#define PCLK_HZ 24000000u
#endif
