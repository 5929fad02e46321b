#include "simhw.h"

#include <string.h>

static void hw_write(void *ctx, const uint8_t *p, size_t n) {
  fw_simhw_t *s = ctx;
  if (s->obs.on_write) s->obs.on_write(s->obs.user, p, n);
}
static void hw_step(void *ctx, bool forward) {
  fw_simhw_t *s = ctx;
  s->carriage_steps += forward ? 1 : -1;
  if (s->obs.on_step) s->obs.on_step(s->obs.user, s->now_us, s->carriage_steps);
}
static void hw_valve(void *ctx, bool open) {
  fw_simhw_t *s = ctx;
  s->valve = open;
  if (s->obs.on_valve) s->obs.on_valve(s->obs.user, s->now_us, open);
}
static void hw_vibration(void *ctx, bool on) {
  fw_simhw_t *s = ctx;
  s->vibration = on;
  if (s->obs.on_vibration) s->obs.on_vibration(s->obs.user, s->now_us, on);
}
static bool hw_endstop(void *ctx) {
  fw_simhw_t *s = ctx;
  const float x = fw_simhw_carriage_m(s);
  return s->endstop_m < 0 ? x <= s->endstop_m : x >= s->endstop_m;
}
static bool hw_trigger(void *ctx) { return ((fw_simhw_t *)ctx)->trigger_raw; }
static void hw_fire(void *ctx, const uint8_t mask[16]) {
  fw_simhw_t *s = ctx;
  s->fires++;
  if (s->obs.on_fire) s->obs.on_fire(s->obs.user, s->now_us, mask);
}
static void hw_servo(void *ctx, unsigned idx, uint16_t pulse_us) {
  fw_simhw_t *s = ctx;
  if (idx < 2) s->servo_us[idx] = pulse_us;
  if (s->obs.on_servo) s->obs.on_servo(s->obs.user, s->now_us, idx, pulse_us);
}
static bool hw_imu(void *ctx, float accel[3], float gyro[3], int64_t *t_us) {
  fw_simhw_t *s = ctx;
  if (s->imu_external) {
    unsigned n = 0;
    double a[3] = {0, 0, 0}, g[3] = {0, 0, 0};
    /* one period's samples: those due and within a period of the oldest (a frame per period, each at
       its own time, however many periods a late world delivered at once) */
    const int64_t period = s->fw.cfg.imu_period_us ? (int64_t)s->fw.cfg.imu_period_us : 1;
    const int64_t end = s->imu_n > 0 ? s->imu_fifo[s->imu_head].t_us + period : 0;
    while (s->imu_n > 0 && s->imu_fifo[s->imu_head].t_us <= s->now_us && s->imu_fifo[s->imu_head].t_us < end) {
      const unsigned i = s->imu_head;
      for (int k = 0; k < 3; k++) {
        a[k] += (double)s->imu_fifo[i].accel[k];
        g[k] += (double)s->imu_fifo[i].gyro[k];
      }
      if (n == 0) *t_us = s->imu_fifo[i].t_us;  /* a sample holds over [t, next): the mean starts at the first */
      s->imu_head = (s->imu_head + 1) % FW_SIMHW_IMU_QUEUE;
      s->imu_n--;
      n++;
    }
    for (int k = 0; n && k < 3; k++) {
      accel[k] = (float)(a[k] / n);
      gyro[k] = (float)(g[k] / n);
    }
    return n > 0;
  }
  /* at rest: one sample a period (the core reads until none is ready) */
  if (s->now_us < s->imu_rest_next_us) return false;
  s->imu_rest_next_us = s->now_us + (s->fw.cfg.imu_period_us ? (int64_t)s->fw.cfg.imu_period_us : 1);
  (void)t_us;
  accel[0] = accel[1] = 0.0f;
  accel[2] = 9.81f;  /* at rest, z up: specific force reads +g */
  gyro[0] = gyro[1] = gyro[2] = 0.0f;
  return true;
}

void fw_simhw_imu_push(fw_simhw_t *s, int64_t t_us, const float accel[3], const float gyro[3]) {
  s->imu_external = true;
  if (s->imu_n == FW_SIMHW_IMU_QUEUE) {  /* nobody read it for that many samples: the oldest is overwritten */
    s->imu_head = (s->imu_head + 1) % FW_SIMHW_IMU_QUEUE;
    s->imu_n--;
    s->imu_overflows++;
  }
  const unsigned i = (s->imu_head + s->imu_n) % FW_SIMHW_IMU_QUEUE;
  s->imu_fifo[i].t_us = t_us;
  memcpy(s->imu_fifo[i].accel, accel, sizeof s->imu_fifo[i].accel);
  memcpy(s->imu_fifo[i].gyro, gyro, sizeof s->imu_fifo[i].gyro);
  s->imu_n++;
}

float fw_simhw_carriage_m(const fw_simhw_t *s) { return (float)s->carriage_steps / s->fw.cfg.steps_per_m; }

void fw_simhw_init(fw_simhw_t *s, const fw_config_t *cfg, const fw_simhw_observer_t *obs, int64_t now_us,
                   float start_m) {
  memset(s, 0, sizeof *s);
  if (obs) s->obs = *obs;
  s->now_us = now_us;
  s->endstop_m = cfg->endstop_pos_m;
  s->carriage_steps = (int32_t)(start_m * cfg->steps_per_m);
  fw_hal_t hal = {.ctx = s, .write = hw_write, .step = hw_step, .set_valve = hw_valve,
                  .set_vibration = hw_vibration, .endstop = hw_endstop, .trigger = hw_trigger,
                  .nozzle_fire = cfg->robot == FW_ROBOT_INKJET ? hw_fire : 0,
                  .set_servo = cfg->robot == FW_ROBOT_SERVOS ? hw_servo : 0, .imu = hw_imu};
  fw_init(&s->fw, cfg, &hal, now_us);
  /* the core does not know where the carriage is until it homes: its count starts at 0 */
  s->next_tick_us = now_us + FW_TICK_US;
  s->next_step_us = now_us;
}

void fw_simhw_advance(fw_simhw_t *s, int64_t until_us) {
  while (s->next_tick_us <= until_us || s->next_step_us <= until_us) {
    if (s->next_step_us <= s->next_tick_us) {
      s->now_us = s->next_step_us;
      s->next_step_us += fw_step_isr(&s->fw);
    } else {
      s->now_us = s->next_tick_us;
      fw_tick(&s->fw, s->now_us);
      s->next_tick_us += FW_TICK_US;
    }
  }
  if (until_us > s->now_us) s->now_us = until_us;
}

void fw_simhw_rx(fw_simhw_t *s, const uint8_t *p, size_t n, int64_t now_us) {
  fw_simhw_advance(s, now_us);
  fw_rx(&s->fw, p, n, now_us);
}
