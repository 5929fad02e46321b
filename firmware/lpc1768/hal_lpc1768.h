#ifndef HHR_HAL_LPC1768_H
#define HHR_HAL_LPC1768_H
#include <stdint.h>

#include "hhr_fw/hal.h"

/* Clocks, pins, the UART and the timers; the HAL for the core. */
void lpc_init(void);
fw_hal_t lpc_hal(void);
/* Device clock in microseconds since boot (TIMER1 extended to 64 bits). */
int64_t lpc_now_us(void);
/* Bytes received since the last call (from the UART interrupt's ring buffer). */
size_t lpc_uart_read(uint8_t *p, size_t cap);
/* Start the step timer: it calls isr() and reloads with the microseconds it returns. */
void lpc_step_timer_start(uint32_t (*isr)(void *), void *ctx);
void lpc_systick_start(void);
/* The chip's watchdog: reset if lpc_wdt_feed() is not called for 50 ms. */
void lpc_wdt_start(void);
void lpc_wdt_feed(void);
/* 50 Hz PWM for the five-axis robot's pitch/yaw servos. */
void lpc_servo_init(void);
/* Set by SysTick every millisecond; main clears it. */
extern volatile uint32_t lpc_ticks;
#endif
