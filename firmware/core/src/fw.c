#include "hhr_fw/fw.h"

#include <math.h>
#include <string.h>

fw_config_t fw_default_config(fw_robot_t robot) {
  fw_config_t c = {
      .robot = robot,
      .steps_per_m = 40000.0f,     /* 3200 steps/rev over 40 mm/rev */
      .max_speed_m_s = 0.5f,       /* 20 k steps/s: within what the driver and the ISR sustain */
      .max_accel_m_s2 = 5.0f,      /* ~0.5 g: the light carriage's belt does not skip */
      .travel_m = 0.2f,            /* +-0.1 m of carriage travel */
      .endstop_pos_m = -0.105f,    /* end stop 5 mm beyond the negative travel limit */
      .home_speed_m_s = 0.1f,      /* slow enough to stop within one step at the switch */
      .watchdog_us = HHR_PROTO_WATCHDOG_MS * 1000u,
      .debounce_us = 5000u,        /* button bounce lasts < 5 ms; a press lasts > 50 ms */
      .state_period_us = 5000u,    /* 200 Hz joint state (>= 100 Hz wanted by the bus) */
      .status_period_us = 100000u, /* 10 Hz counters */
      .fire_period_us = 1000u,     /* 1 kHz drops: 0.5 mm apart at 0.5 m/s of hand motion */
      .imu_period_us = 0u,  /* a board that carries the robot's IMU sets its rate (the five-axis robot's:
                               the wrist servo board, 2000 us in hhr-sim-hw's config; 42 B a frame at 500 Hz
                               needs 460 800 baud) */
      .servo_center_us = 1500u,
      .servo_us_per_rad = 636.62f, /* 1000 us per pi/2 */
  };
  return c;
}

static void servos_off(fw_t *fw);

static void send(fw_t *fw, hhr_msg_t *msg) {
  uint8_t buf[HHR_FRAME_MAX_ENCODED];
  msg->seq = fw->tx_seq++;
  size_t n = hhr_frame_encode(msg, buf, sizeof buf);
  if (n > 0 && fw->hal.write) fw->hal.write(fw->hal.ctx, buf, n);
}

uint16_t fw_flags(const fw_t *fw) {
  uint16_t f = 0;
  if (fw->motion.homed) f |= HHR_FLAG_HOMED;
  if (fw->motion.mode == FW_MOTION_HOMING) f |= HHR_FLAG_HOMING;
  if (fw->valve_open) f |= HHR_FLAG_VALVE_OPEN;
  if (fw->vibration_on) f |= HHR_FLAG_VIBRATION_ON;
  if (fw->watchdog_tripped) f |= HHR_FLAG_WATCHDOG;
  if (fw->trigger.stable) f |= HHR_FLAG_TRIGGER;
  if (fw->motion.rate_steps_s != 0) f |= HHR_FLAG_MOVING;
  if (fw->motion.home_failed) f |= HHR_FLAG_HOME_FAILED;
  if (fw->cfg.robot == FW_ROBOT_INKJET) f |= HHR_FLAG_INKJET;
  if (fw->cfg.robot == FW_ROBOT_SERVOS) f |= HHR_FLAG_SERVOS;
  if (fw->cfg.imu_period_us && fw->hal.imu) f |= HHR_FLAG_IMU;
  return f;
}

void fw_init(fw_t *fw, const fw_config_t *cfg, const fw_hal_t *hal, int64_t now_us) {
  memset(fw, 0, sizeof *fw);
  fw->cfg = *cfg;
  fw->hal = *hal;
  hhr_frame_rx_init(&fw->rx);
  fw_motion_init(&fw->motion, cfg->steps_per_m, cfg->max_speed_m_s, cfg->max_accel_m_s2, cfg->endstop_pos_m,
                 cfg->home_speed_m_s, 1.5f * cfg->travel_m);
  fw_debounce_init(&fw->trigger, false, cfg->debounce_us);
  /* boot in the safe state the watchdog would leave: valve shut, nothing moving */
  fw->watchdog_tripped = true;
  if (fw->hal.set_valve) fw->hal.set_valve(fw->hal.ctx, false);
  if (fw->hal.set_vibration) fw->hal.set_vibration(fw->hal.ctx, false);
  servos_off(fw);
  fw->now_us = fw->last_cmd_us = fw->next_state_us = fw->next_status_us = now_us;
  fw->next_fire_us = fw->next_imu_us = now_us;
}

static void report_actuation(fw_t *fw, int64_t now_us, int64_t sched_us) {
  hhr_msg_t m = {.type = HHR_MSG_ACTUATION};
  m.u.actuation.t_us = now_us;
  m.u.actuation.sched_us = sched_us;
  m.u.actuation.open = fw->valve_open;
  m.u.actuation.mask_popcount = fw->mask_count;
  send(fw, &m);
}

static void set_valve(fw_t *fw, bool open, int64_t now_us, int64_t sched_us) {
  if (open == fw->valve_open) return;
  fw->valve_open = open;
  if (fw->hal.set_valve) fw->hal.set_valve(fw->hal.ctx, open);
  /* the vibration motor keeps the paint mixed while spraying, and only then */
  if (fw->vibration_on != open) {
    fw->vibration_on = open;
    if (fw->hal.set_vibration) fw->hal.set_vibration(fw->hal.ctx, open);
  }
  report_actuation(fw, now_us, sched_us);
}

static uint8_t popcount_mask(const uint8_t *mask) {
  uint8_t n = 0;
  for (unsigned i = 0; i < HHR_PROTO_MASK_BYTES; i++)
    for (uint8_t b = mask[i]; b; b &= (uint8_t)(b - 1)) n++;
  return n;
}

static void set_mask(fw_t *fw, const uint8_t *mask, int64_t now_us, int64_t sched_us) {
  if (memcmp(fw->mask, mask, HHR_PROTO_MASK_BYTES) == 0) return;
  memcpy(fw->mask, mask, HHR_PROTO_MASK_BYTES);
  fw->mask_count = popcount_mask(mask);
  fw->valve_open = fw->mask_count > 0;
  if (fw->valve_open && now_us >= fw->next_fire_us) fw->next_fire_us = now_us;  /* first drop at once */
  report_actuation(fw, now_us, sched_us);
}

static void run_schedules(fw_t *fw, int64_t now_us) {
  /* Every event already due is consumed; only the last one's state is applied. Several are due
     at once only when a schedule arrived late: the valve then takes the state the schedule gives
     for now, without a zero-length pulse for events that are already over. */
  const fw_event_t *e;
  fw_event_t last;
  bool any = false;
  while ((e = fw_sched_due(&fw->valve, now_us)) != 0) {
    last = *e;
    any = true;
    fw_sched_pop(&fw->valve);
  }
  if (any) set_valve(fw, last.data[0] != 0, now_us, last.t_us);
  any = false;
  while ((e = fw_sched_due(&fw->nozzle, now_us)) != 0) {
    last = *e;
    any = true;
    fw_sched_pop(&fw->nozzle);
  }
  if (any) set_mask(fw, last.data, now_us, last.t_us);
}

static bool ascending(const int64_t *t, unsigned n) {
  for (unsigned i = 1; i < n; i++)
    if (t[i] < t[i - 1]) return false;
  return true;
}

static void servos_off(fw_t *fw) {
  fw->servo_powered = false;
  for (unsigned i = 0; i < 2; i++)
    if (fw->hal.set_servo) fw->hal.set_servo(fw->hal.ctx, i, 0);
}

static void fed(fw_t *fw, int64_t now_us) {
  fw->last_cmd_us = now_us;
  fw->watchdog_tripped = false;
}

void fw_handle(fw_t *fw, const hhr_msg_t *msg, int64_t now_us) {
  const bool inkjet = fw->cfg.robot == FW_ROBOT_INKJET;
  switch (msg->type) {
    case HHR_MSG_PING: {
      hhr_msg_t r = {.type = HHR_MSG_PONG};
      r.u.pong.t1_host_us = msg->u.ping.t1_host_us;
      r.u.pong.t2_dev_us = now_us;
      r.u.pong.t3_dev_us = now_us;  /* answered within this call: no queueing between t2 and t3 */
      send(fw, &r);
      return;
    }
    case HHR_MSG_KEEPALIVE:
      fed(fw, now_us);
      return;
    case HHR_MSG_HOME:
      if (fw->cfg.robot != FW_ROBOT_SINGLE_AXIS || msg->u.home.speed_um_s < 0) break;
      fed(fw, now_us);
      fw_motion_home(&fw->motion, (float)msg->u.home.speed_um_s * 1e-6f);
      return;
    case HHR_MSG_GANTRY_CMD: {
      const float pos = (float)msg->u.gantry_cmd.pos_um * 1e-6f;
      if (fw->cfg.robot != FW_ROBOT_SINGLE_AXIS || !fw->motion.homed || fw->motion.mode == FW_MOTION_HOMING ||
          fabsf(pos) > 0.5f * fw->cfg.travel_m)
        break;
      fed(fw, now_us);
      fw_motion_track(&fw->motion, pos, msg->u.gantry_cmd.arrive_us);
      return;
    }
    case HHR_MSG_SERVO_CMD: {
      const int32_t *a = msg->u.servo_cmd.angle_urad;
      const int32_t lim = 1570796;  /* pi/2 in urad */
      if (fw->cfg.robot != FW_ROBOT_SERVOS || a[0] < -lim || a[0] > lim || a[1] < -lim || a[1] > lim) break;
      fed(fw, now_us);
      for (unsigned i = 0; i < 2; i++) {
        fw->servo_urad[i] = a[i];
        const float us = (float)fw->cfg.servo_center_us + (float)a[i] * 1e-6f * fw->cfg.servo_us_per_rad;
        if (fw->hal.set_servo) fw->hal.set_servo(fw->hal.ctx, i, (uint16_t)lrintf(us));
      }
      fw->servo_powered = true;
      return;
    }
    case HHR_MSG_VALVE_SCHEDULE: {
      const hhr_valve_schedule_t *v = &msg->u.valve_schedule;
      if (inkjet || fw->cfg.robot == FW_ROBOT_SERVOS || !ascending(v->on_us, v->n_on_us) || !ascending(v->off_us, v->n_off_us)) break;
      fed(fw, now_us);
      fw_sched_drop_after(&fw->valve, v->from_us);
      /* The schedule says what the valve does from from_us on. Of its events at or before
         from_us only the latest counts: it is the state at from_us (an "open now" stamped a
         little early still opens; a restated past pulse is not played again). */
      fw_event_t e = {0}, last = {.t_us = INT64_MIN};
      for (unsigned i = 0; i < v->n_on_us; i++) {
        e.t_us = v->on_us[i];
        e.data[0] = 1;
        if (e.t_us > v->from_us) fw_sched_insert(&fw->valve, &e);
        else if (e.t_us >= last.t_us) last = e;
      }
      for (unsigned i = 0; i < v->n_off_us; i++) {
        e.t_us = v->off_us[i];
        e.data[0] = 0;
        if (e.t_us > v->from_us) fw_sched_insert(&fw->valve, &e);
        else if (e.t_us >= last.t_us) last = e;  /* an off at the same time as an on wins: ends closed */
      }
      if (last.t_us != INT64_MIN) fw_sched_insert(&fw->valve, &last);
      run_schedules(fw, now_us);  /* an event already due acts now, not at the next tick */
      return;
    }
    case HHR_MSG_NOZZLE_SCHEDULE: {
      const hhr_nozzle_schedule_t *s = &msg->u.nozzle_schedule;
      if (!inkjet || s->n_mask != s->n_t_us * HHR_PROTO_MASK_BYTES || !ascending(s->t_us, s->n_t_us)) break;
      fed(fw, now_us);
      fw_sched_drop_after(&fw->nozzle, s->from_us);
      fw_event_t e = {0}, last = {.t_us = INT64_MIN};
      for (unsigned i = 0; i < s->n_t_us; i++) {
        e.t_us = s->t_us[i];
        memcpy(e.data, &s->mask[i * HHR_PROTO_MASK_BYTES], HHR_PROTO_MASK_BYTES);
        if (e.t_us > s->from_us) fw_sched_insert(&fw->nozzle, &e);
        else if (e.t_us >= last.t_us) last = e;  /* the mask in force at from_us */
      }
      if (last.t_us != INT64_MIN) fw_sched_insert(&fw->nozzle, &last);
      run_schedules(fw, now_us);
      return;
    }
    default:
      break;  /* a host-bound type sent to the device */
  }
  fw->rx_rejected++;
}

void fw_rx(fw_t *fw, const uint8_t *p, size_t n, int64_t now_us) {
  hhr_msg_t msg;
  fw->now_us = now_us;
  for (size_t i = 0; i < n; i++)
    if (hhr_frame_rx_byte(&fw->rx, p[i], &msg)) fw_handle(fw, &msg, now_us);
}

void fw_link_lost(fw_t *fw) { hhr_frame_rx_reset(&fw->rx); }

static void trip_watchdog(fw_t *fw, int64_t now_us) {
  fw->watchdog_tripped = true;
  fw->watchdog_trips++;
  fw_sched_clear(&fw->valve);
  fw_sched_clear(&fw->nozzle);
  set_valve(fw, false, now_us, 0);
  if (fw->vibration_on) {
    fw->vibration_on = false;
    if (fw->hal.set_vibration) fw->hal.set_vibration(fw->hal.ctx, false);
  }
  static const uint8_t none[HHR_PROTO_MASK_BYTES] = {0};
  set_mask(fw, none, now_us, 0);
  fw_motion_stop(&fw->motion);
  if (fw->cfg.robot == FW_ROBOT_SERVOS) servos_off(fw);  /* limp rather than holding a stale pose */
}

void fw_tick(fw_t *fw, int64_t now_us) {
  fw->now_us = now_us;
  if (!fw->watchdog_tripped && now_us - fw->last_cmd_us > (int64_t)fw->cfg.watchdog_us) trip_watchdog(fw, now_us);
  run_schedules(fw, now_us);

  if (fw->cfg.robot == FW_ROBOT_SINGLE_AXIS)
    fw_motion_tick(&fw->motion, now_us, fw->hal.endstop ? fw->hal.endstop(fw->hal.ctx) : false);

  if (fw->cfg.robot == FW_ROBOT_INKJET && fw->valve_open && now_us >= fw->next_fire_us) {
    if (fw->hal.nozzle_fire) fw->hal.nozzle_fire(fw->hal.ctx, fw->mask);
    fw->next_fire_us += fw->cfg.fire_period_us;
    if (fw->next_fire_us <= now_us) fw->next_fire_us = now_us + fw->cfg.fire_period_us;
  }

  if (fw->hal.trigger && fw_debounce_sample(&fw->trigger, fw->hal.trigger(fw->hal.ctx), now_us)) {
    hhr_msg_t m = {.type = HHR_MSG_TRIGGER};
    m.u.trigger.t_us = fw->trigger.since_us;
    m.u.trigger.pressed = fw->trigger.stable;
    send(fw, &m);
  }

  if (fw->cfg.imu_period_us && fw->hal.imu && now_us >= fw->next_imu_us) {
    /* every sample the IMU has ready, one frame each: a chip whose FIFO filled while this loop was
       held up hands over several periods at once, each with its own time (at most FW_IMU_FRAMES_PER_READ
       a read, so a long backlog catches up over a few reads instead of taking the link at once) */
    for (unsigned k = 0; k < FW_IMU_FRAMES_PER_READ; k++) {
      hhr_msg_t m = {.type = HHR_MSG_IMU};
      int64_t t = now_us;
      if (!fw->hal.imu(fw->hal.ctx, m.u.imu.accel, m.u.imu.gyro, &t)) break;
      m.u.imu.t_us = t;
      send(fw, &m);
    }
    fw->next_imu_us = now_us + fw->cfg.imu_period_us;
  }

  if (now_us >= fw->next_state_us) {
    hhr_msg_t m = {.type = HHR_MSG_STATE};
    m.u.state.t_us = now_us;
    m.u.state.pos_um = (int32_t)lrintf(fw_motion_pos_m(&fw->motion) * 1e6f);
    m.u.state.vel_um_s = (int32_t)lrintf((float)fw->motion.rate_steps_s / fw->cfg.steps_per_m * 1e6f);
    m.u.state.flags = fw_flags(fw);
    m.u.state.mask_popcount = fw->mask_count;
    send(fw, &m);
    if (fw->cfg.robot == FW_ROBOT_SERVOS) {
      hhr_msg_t sv = {.type = HHR_MSG_SERVO_STATE};
      sv.u.servo_state.t_us = now_us;
      sv.u.servo_state.angle_urad[0] = fw->servo_urad[0];
      sv.u.servo_state.angle_urad[1] = fw->servo_urad[1];
      sv.u.servo_state.powered = fw->servo_powered;
      send(fw, &sv);
    }
    fw->next_state_us += fw->cfg.state_period_us;
    if (fw->next_state_us <= now_us) fw->next_state_us = now_us + fw->cfg.state_period_us;
  }

  if (now_us >= fw->next_status_us) {
    hhr_msg_t m = {.type = HHR_MSG_STATUS};
    hhr_status_t *s = &m.u.status;
    s->t_us = now_us;
    s->rx_ok = fw->rx.count.ok;
    s->rx_bad_cobs = fw->rx.count.bad_cobs;
    s->rx_bad_crc = fw->rx.count.bad_crc;
    s->rx_bad_length = fw->rx.count.bad_length;
    s->rx_bad_version = fw->rx.count.bad_version;
    s->rx_unknown_type = fw->rx.count.unknown_type;
    s->rx_rejected = fw->rx_rejected;
    s->watchdog_trips = fw->watchdog_trips;
    s->sched_dropped = fw->valve.dropped + fw->nozzle.dropped;
    s->late_arrivals = fw->motion.late_arrivals;
    send(fw, &m);
    fw->next_status_us = now_us + fw->cfg.status_period_us;
  }
}

uint32_t fw_step_isr(fw_t *fw) { return fw_motion_step_isr(&fw->motion, &fw->hal); }
