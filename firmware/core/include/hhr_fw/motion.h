/* Single-axis gantry motion: be at each commanded position at its commanded
 * time, under speed and acceleration limits, with steps from a timer.
 *
 * The control tick (1 kHz) re-plans every tick from the counted position: the
 * cruise speed v that, followed by a stop at the acceleration limit a, covers
 * the remaining distance d in the remaining time tau solves
 *     v * tau - v^2 / (2 a) = d   ->   v = a * (tau - sqrt(tau^2 - 2 d / a)),
 * capped by the speed limit and by sqrt(2 a d) (so it can still stop at the
 * target); the velocity then moves towards it by at most a * dt. Re-planning
 * each tick absorbs the acceleration phase the formula leaves out, a new
 * command at any time, and steps lost to quantisation. When the target cannot
 * be reached in time the carriage goes at full speed and the command counts as
 * a late arrival.
 *
 * The step timer calls fw_motion_step_isr, which emits a step whenever one
 * step interval (1 / rate) has passed and asks to be called again no later
 * than 1 ms on, so a rate change takes effect within 1 ms even at low speed.
 * A guard stops stepping at the target so quantisation cannot overshoot it. */
#ifndef HHR_FW_MOTION_H
#define HHR_FW_MOTION_H
#include <stdbool.h>
#include <stdint.h>

#include "hhr_fw/hal.h"

typedef enum { FW_MOTION_IDLE, FW_MOTION_HOMING, FW_MOTION_TRACK, FW_MOTION_STOP } fw_motion_mode_t;

typedef struct {
  float steps_per_m, max_speed_m_s, max_accel_m_s2;
  float endstop_pos_m;  /* where the end stop closes; its sign says which end it is at */
  float home_speed_m_s;
  float home_max_travel_m;  /* give up homing after this far without the end stop */

  fw_motion_mode_t mode;
  bool homed, home_failed;
  float v_m_s;                /* planned velocity */
  float target_m;
  int64_t arrive_us;
  bool late_counted;
  uint32_t late_arrivals;
  int32_t home_start_steps;
  uint8_t endstop_hits;       /* consecutive closed samples (2 ticks rejects a single glitch) */
  volatile bool latched;      /* homing: the step ISR saw the end stop close ... */
  volatile int32_t latch_steps; /* ... at this count, so homing is exact to one step at any speed */
  int64_t last_tick_us;

  /* shared with the step ISR: 32-bit aligned, so single loads/stores are atomic on Cortex-M3 */
  volatile int32_t pos_steps;
  volatile int32_t rate_steps_s;
  volatile int32_t guard_steps;
  volatile bool guard;
  uint32_t since_step_us, last_period_us;
} fw_motion_t;

void fw_motion_init(fw_motion_t *m, float steps_per_m, float max_speed_m_s, float max_accel_m_s2,
                    float endstop_pos_m, float home_speed_m_s, float home_max_travel_m);
void fw_motion_home(fw_motion_t *m, float speed_m_s);
/* Track pos_m, arriving at arrive_us. Only when homed. */
void fw_motion_track(fw_motion_t *m, float pos_m, int64_t arrive_us);
/* Decelerate to a stop at the acceleration limit and hold (watchdog). */
void fw_motion_stop(fw_motion_t *m);
/* Control tick: re-plan and set the step rate. */
void fw_motion_tick(fw_motion_t *m, int64_t now_us, bool endstop_closed);
/* Step timer: maybe step; returns microseconds until the next call. */
uint32_t fw_motion_step_isr(fw_motion_t *m, const fw_hal_t *hal);
float fw_motion_pos_m(const fw_motion_t *m);
#endif
