/* Simulated robot hardware around the real firmware core: a stepper carriage
 * with an end stop, a valve, a vibration motor, a trigger, an inkjet head and
 * an IMU at rest. Time is explicit: fw_simhw_advance() runs the step ISR and
 * the control ticks in time order up to a given device time, exactly as the
 * timers would, so host tests are deterministic and hhr-fw-sim can catch up in
 * batches without changing what the core sees. */
#ifndef HHR_FW_SIMHW_H
#define HHR_FW_SIMHW_H
#include <stdbool.h>
#include <stdint.h>

#include "hhr_fw/fw.h"

typedef struct fw_simhw fw_simhw_t;
typedef struct {
  void *user;
  void (*on_step)(void *user, int64_t t_us, int32_t pos_steps);
  void (*on_valve)(void *user, int64_t t_us, bool open);
  void (*on_vibration)(void *user, int64_t t_us, bool on);
  void (*on_fire)(void *user, int64_t t_us, const uint8_t mask[16]);
  void (*on_write)(void *user, const uint8_t *p, size_t n);
  void (*on_servo)(void *user, int64_t t_us, unsigned idx, uint16_t pulse_us);
} fw_simhw_observer_t;

#define FW_SIMHW_IMU_QUEUE 2048u  /* 2 s of 1 kHz samples */

struct fw_simhw {
  fw_t fw;
  fw_simhw_observer_t obs;
  int64_t now_us, next_tick_us, next_step_us;
  int32_t carriage_steps;  /* where the carriage really is */
  float endstop_m;         /* where the real end stop closes */
  bool valve, vibration, trigger_raw;
  uint32_t fires;
  uint16_t servo_us[2];    /* pulse widths being sent, 0 = none */
  /* IMU: at rest unless samples are pushed (fw_simhw_imu_push: a simulated world's IMU chip).
     A read takes the mean of the samples due within one IMU period of the oldest (the chip's FIFO,
     averaged to the board's rate) stamped with the oldest one's time; the rest wait for the next read.
     The queue holds FW_SIMHW_IMU_QUEUE samples: a world that fell behind real time delivers its samples
     late, and a real chip would have had every one of them on time. */
  bool imu_external;
  unsigned imu_head, imu_n;
  struct { int64_t t_us; float accel[3], gyro[3]; } imu_fifo[FW_SIMHW_IMU_QUEUE];
  uint32_t imu_overflows;
  int64_t imu_rest_next_us;  /* at rest: the next read that has a sample */
};

/* Boot the core at device time now_us with the carriage at start_m. */
void fw_simhw_init(fw_simhw_t *s, const fw_config_t *cfg, const fw_simhw_observer_t *obs, int64_t now_us,
                   float start_m);
/* Run timers up to until_us (inclusive). */
void fw_simhw_advance(fw_simhw_t *s, int64_t until_us);
/* Bytes from the host arriving at device time now_us (advance to now_us first). */
void fw_simhw_rx(fw_simhw_t *s, const uint8_t *p, size_t n, int64_t now_us);
float fw_simhw_carriage_m(const fw_simhw_t *s);
/* One sample of the simulated IMU chip taken at device time t_us (the oldest is lost when
   FW_SIMHW_IMU_QUEUE wait). */
void fw_simhw_imu_push(fw_simhw_t *s, int64_t t_us, const float accel[3], const float gyro[3]);
#endif
