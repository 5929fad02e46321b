/* The thin hardware interface the firmware core drives. One struct of function
 * pointers and a context, so the core holds no globals and the host tests,
 * the pty simulator and the LPC1768 build link the same core. */
#ifndef HHR_FW_HAL_H
#define HHR_FW_HAL_H
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct {
  void *ctx;
  /* Queue bytes for the serial link (must not block for long; may drop when the link is down). */
  void (*write)(void *ctx, const uint8_t *p, size_t n);
  /* One step pulse of the gantry stepper; forward = towards +pos. */
  void (*step)(void *ctx, bool forward);
  void (*set_valve)(void *ctx, bool open);
  void (*set_vibration)(void *ctx, bool on);
  /* Raw end-stop input, true when closed. */
  bool (*endstop)(void *ctx);
  /* Raw trigger input, true when pressed (bounces; the core debounces). */
  bool (*trigger)(void *ctx);
  /* Inkjet: shift the 128-bit mask into the head and pulse fire once. NULL on the single-axis robot. */
  void (*nozzle_fire)(void *ctx, const uint8_t mask[16]);
  /* Five-axis robot: servo idx (0 pitch, 1 yaw) pulse width in us at 50 Hz; 0 stops the pulses. NULL elsewhere. */
  void (*set_servo)(void *ctx, unsigned idx, uint16_t pulse_us);
  /* IMU sample; returns false when none is ready. NULL when the board has no IMU. *t_us comes in as
     now; a HAL that knows when the sample was taken (the IMU's data-ready interrupt) sets it to that.
     Read again while it returns true (a chip's FIFO holding several periods: one sample each). */
  bool (*imu)(void *ctx, float accel[3], float gyro[3], int64_t *t_us);
} fw_hal_t;
#endif
