/* hhr robot firmware for the mbed LPC1768: the core (firmware/core) on this board's HAL.
 * HHR_FW_ROBOT selects the robot at build time (FW_ROBOT_SINGLE_AXIS, FW_ROBOT_INKJET or FW_ROBOT_SERVOS). */
#include "hal_lpc1768.h"
#include "hhr_fw/fw.h"

#ifndef HHR_FW_ROBOT
#define HHR_FW_ROBOT FW_ROBOT_SINGLE_AXIS
#endif

static fw_t fw;

static uint32_t step_isr(void *ctx) { return fw_step_isr((fw_t *)ctx); }

int main(void) {
  lpc_init();
  if (HHR_FW_ROBOT == FW_ROBOT_SERVOS) lpc_servo_init();
  fw_config_t cfg = fw_default_config(HHR_FW_ROBOT);
  fw_hal_t hal = lpc_hal();
  fw_init(&fw, &cfg, &hal, lpc_now_us());
  lpc_step_timer_start(step_isr, &fw);
  lpc_systick_start();
  lpc_wdt_start();
  uint32_t seen = 0;
  uint8_t buf[64];
  for (;;) {
    size_t n = lpc_uart_read(buf, sizeof buf);
    if (n) fw_rx(&fw, buf, n, lpc_now_us());
    uint32_t t = lpc_ticks;
    if (t != seen) {  /* one tick per millisecond; a late one runs once (the core uses the real time) */
      seen = t;
      fw_tick(&fw, lpc_now_us());
      lpc_wdt_feed();  /* only a loop that still ticks keeps the chip alive */
    }
  }
}
