#include "hhr_fw/motion.h"

#include <math.h>

/* Re-check the rate at least this often: a rate change (or a start from rest)
 * takes effect within one period. */
#define STEP_MAX_PERIOD_US 1000u
/* Fastest step timer reload: 5 us leaves the ISR time to run at 200 k steps/s. */
#define STEP_MIN_PERIOD_US 5u

void fw_motion_init(fw_motion_t *m, float steps_per_m, float max_speed_m_s, float max_accel_m_s2,
                    float endstop_pos_m, float home_speed_m_s, float home_max_travel_m) {
  *m = (fw_motion_t){0};
  m->steps_per_m = steps_per_m;
  m->max_speed_m_s = max_speed_m_s;
  m->max_accel_m_s2 = max_accel_m_s2;
  m->endstop_pos_m = endstop_pos_m;
  m->home_speed_m_s = home_speed_m_s;
  m->home_max_travel_m = home_max_travel_m;
  m->mode = FW_MOTION_IDLE;
  m->last_tick_us = -1;
}

float fw_motion_pos_m(const fw_motion_t *m) { return (float)m->pos_steps / m->steps_per_m; }

void fw_motion_home(fw_motion_t *m, float speed_m_s) {
  if (speed_m_s > 0) m->home_speed_m_s = fminf(speed_m_s, m->max_speed_m_s);
  m->mode = FW_MOTION_HOMING;
  m->homed = false;
  m->home_failed = false;
  m->home_start_steps = m->pos_steps;
  m->endstop_hits = 0;
  m->latched = false;
  m->guard = false;
}

void fw_motion_track(fw_motion_t *m, float pos_m, int64_t arrive_us) {
  m->target_m = pos_m;
  m->arrive_us = arrive_us;
  m->late_counted = false;
  m->mode = FW_MOTION_TRACK;
}

void fw_motion_stop(fw_motion_t *m) {
  if (m->mode != FW_MOTION_IDLE) m->mode = FW_MOTION_STOP;  /* an aborted homing leaves homed false */
}

static float approach(float v, float want, float dv) {
  if (want > v + dv) return v + dv;
  if (want < v - dv) return v - dv;
  return want;
}

static void set_rate(fw_motion_t *m) {
  m->rate_steps_s = (int32_t)lrintf(m->v_m_s * m->steps_per_m);
}

void fw_motion_tick(fw_motion_t *m, int64_t now_us, bool endstop_closed) {
  float dt = m->last_tick_us < 0 ? 0.001f : (float)(now_us - m->last_tick_us) * 1e-6f;
  if (dt > 0.01f) dt = 0.01f;  /* a stalled loop must not allow a velocity jump */
  m->last_tick_us = now_us;
  const float a = m->max_accel_m_s2, dv = a * dt;
  const float x = fw_motion_pos_m(m);
  float want = 0.0f;

  m->endstop_hits = endstop_closed ? (uint8_t)(m->endstop_hits < 255 ? m->endstop_hits + 1 : 255) : 0;
  if (m->endstop_hits >= 2) {
    if (m->mode == FW_MOTION_HOMING) {
      /* found it: the count where it closed is the end stop's position; then go to the centre */
      const int32_t past = m->latched ? m->pos_steps - m->latch_steps : 0;
      m->pos_steps = (int32_t)lrintf(m->endstop_pos_m * m->steps_per_m) + past;
      m->v_m_s = 0.0f;
      m->homed = true;
      m->rate_steps_s = 0;
      fw_motion_track(m, 0.0f, now_us);
      m->late_counted = true;  /* "as soon as possible" is never late */
      return;
    }
    if (m->v_m_s * m->endstop_pos_m > 0.0f) {
      /* ran into the end stop outside homing: the step count is wrong; stop at once, re-home */
      m->homed = false;
      m->v_m_s = 0.0f;
      m->rate_steps_s = 0;
      m->mode = FW_MOTION_IDLE;
      return;
    }
  }

  switch (m->mode) {
    case FW_MOTION_IDLE:
    case FW_MOTION_STOP:
      want = 0.0f;
      m->guard = false;
      if (m->mode == FW_MOTION_STOP && m->v_m_s == 0.0f) m->mode = FW_MOTION_IDLE;
      break;
    case FW_MOTION_HOMING: {
      const float dir = m->endstop_pos_m < 0 ? -1.0f : 1.0f;
      want = dir * m->home_speed_m_s;
      m->guard = false;
      float went = fabsf((float)(m->pos_steps - m->home_start_steps)) / m->steps_per_m;
      if (went > m->home_max_travel_m) {
        m->home_failed = true;
        m->mode = FW_MOTION_STOP;
        want = 0.0f;
      }
      break;
    }
    case FW_MOTION_TRACK: {
      const float d = m->target_m - x, ad = fabsf(d);
      const float tau = (float)(m->arrive_us - now_us) * 1e-6f;
      float vc = m->max_speed_m_s;
      if (tau > 0.0f) {
        const float disc = tau * tau - 2.0f * ad / a;
        if (disc >= 0.0f) vc = a * (tau - sqrtf(disc));
      }
      const float vstop = sqrtf(2.0f * a * ad);
      if (vc > vstop) vc = vstop;
      if (vc > m->max_speed_m_s) vc = m->max_speed_m_s;
      want = d >= 0 ? vc : -vc;
      if (tau <= 0.0f && ad * m->steps_per_m > 1.5f && !m->late_counted) {
        m->late_counted = true;
        m->late_arrivals++;
      }
      m->guard_steps = (int32_t)lrintf(m->target_m * m->steps_per_m);
      m->guard = true;
      break;
    }
  }
  m->v_m_s = approach(m->v_m_s, want, dv);
  /* at the target and slow enough to stop within one tick: stop exactly */
  if (m->mode == FW_MOTION_TRACK && fabsf(m->target_m - x) * m->steps_per_m < 0.5f && fabsf(m->v_m_s) <= dv)
    m->v_m_s = 0.0f;
  set_rate(m);
}

uint32_t fw_motion_step_isr(fw_motion_t *m, const fw_hal_t *hal) {
  m->since_step_us += m->last_period_us;
  if (m->since_step_us > 1000000u) m->since_step_us = 1000000u;
  const int32_t rate = m->rate_steps_s;
  uint32_t period = STEP_MAX_PERIOD_US;
  if (rate != 0) {
    const bool fwd = rate > 0;
    const uint32_t interval = 1000000u / (uint32_t)(fwd ? rate : -rate);
    if (m->since_step_us >= interval) {
      const int32_t p = m->pos_steps;
      const bool blocked = m->guard && (fwd ? p >= m->guard_steps : p <= m->guard_steps);
      if (!blocked) {
        hal->step(hal->ctx, fwd);
        m->pos_steps = p + (fwd ? 1 : -1);
        if (m->mode == FW_MOTION_HOMING && !m->latched && hal->endstop && hal->endstop(hal->ctx)) {
          m->latch_steps = m->pos_steps;
          m->latched = true;
        }
      }
      /* keep the remainder (below one interval) so the mean rate is exact */
      m->since_step_us -= interval;
      if (m->since_step_us >= interval) m->since_step_us = 0;
    }
    uint32_t left = interval - m->since_step_us;
    if (left < period) period = left;
  }
  if (period < STEP_MIN_PERIOD_US) period = STEP_MIN_PERIOD_US;
  m->last_period_us = period;
  return period;
}
