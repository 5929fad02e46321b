/* The firmware core on simulated hardware: motion timing and limits, homing,
 * valve and nozzle schedules, watchdog, trigger debounce, clock sync. */
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "simhw.h"

/* ---------------------------------------------------------------- harness */
#define MAX_OUT 4096
typedef struct {
  hhr_frame_rx_t rx;
  hhr_msg_t out[MAX_OUT];
  int n_out;
  int64_t step_t[200000];
  int32_t step_pos[200000];
  int n_steps;
  int64_t valve_t[64];
  bool valve_v[64];
  int n_valve;
  int64_t vib_t[64];
  bool vib_v[64];
  int n_vib;
  int n_fire;
  uint8_t last_fire[16];
} rec_t;

static rec_t R;
static fw_simhw_t S;

static void on_write(void *u, const uint8_t *p, size_t n) {
  rec_t *r = u;
  for (size_t i = 0; i < n; i++) {
    hhr_msg_t m;
    if (hhr_frame_rx_byte(&r->rx, p[i], &m) && r->n_out < MAX_OUT) r->out[r->n_out++] = m;
  }
}
static void on_step(void *u, int64_t t, int32_t pos) {
  rec_t *r = u;
  if (r->n_steps < 200000) {
    r->step_t[r->n_steps] = t;
    r->step_pos[r->n_steps++] = pos;
  }
}
static void on_valve(void *u, int64_t t, bool open) {
  rec_t *r = u;
  if (r->n_valve < 64) {
    r->valve_t[r->n_valve] = t;
    r->valve_v[r->n_valve++] = open;
  }
}
static void on_vib(void *u, int64_t t, bool on) {
  rec_t *r = u;
  if (r->n_vib < 64) {
    r->vib_t[r->n_vib] = t;
    r->vib_v[r->n_vib++] = on;
  }
}
static void on_fire(void *u, int64_t t, const uint8_t mask[16]) {
  (void)t;
  rec_t *r = u;
  r->n_fire++;
  memcpy(r->last_fire, mask, 16);
}

static void boot(fw_robot_t robot, float start_m) {
  memset(&R, 0, sizeof R);
  hhr_frame_rx_init(&R.rx);
  fw_config_t cfg = fw_default_config(robot);
  fw_simhw_observer_t obs = {.user = &R, .on_step = on_step, .on_valve = on_valve, .on_vibration = on_vib,
                             .on_fire = on_fire, .on_write = on_write};
  fw_simhw_init(&S, &cfg, &obs, 1000000, start_m);
  R.n_valve = R.n_vib = 0;  /* forget the safe-state writes at boot */
}

static void send_at(hhr_msg_t *m, int64_t t) {
  uint8_t buf[HHR_FRAME_MAX_ENCODED];
  size_t n = hhr_frame_encode(m, buf, sizeof buf);
  CHECK(n > 0, "encode type %d", m->type);
  fw_simhw_rx(&S, buf, n, t);
}

static void keepalive_until(int64_t until) {
  for (int64_t t = S.now_us; t < until; t += 50000) {
    hhr_msg_t k = {.type = HHR_MSG_KEEPALIVE};
    send_at(&k, t);
  }
  fw_simhw_advance(&S, until);
}

static void home(void) {
  hhr_msg_t h = {.type = HHR_MSG_HOME};
  send_at(&h, S.now_us);
  int64_t give_up = S.now_us + 5000000;
  while (!(S.fw.motion.homed && S.fw.motion.rate_steps_s == 0 && S.fw.motion.v_m_s == 0.0f) && S.now_us < give_up)
    keepalive_until(S.now_us + 50000);
}

static void gantry(float pos_m, int64_t arrive_us) {
  hhr_msg_t g = {.type = HHR_MSG_GANTRY_CMD};
  g.u.gantry_cmd.pos_um = (int32_t)lrintf(pos_m * 1e6f);
  g.u.gantry_cmd.arrive_us = arrive_us;
  send_at(&g, S.now_us);
}

static int count_out(uint8_t type) {
  int n = 0;
  for (int i = 0; i < R.n_out; i++) n += R.out[i].type == type;
  return n;
}
static const hhr_msg_t *last_out(uint8_t type) {
  for (int i = R.n_out - 1; i >= 0; i--)
    if (R.out[i].type == type) return &R.out[i];
  return NULL;
}

/* Peak speed and acceleration from the step times, over 10 ms windows: a single
 * interval jitters by the 1 us timer quantum (a few % at 20 k steps/s), which
 * a stepper does not feel, and averaging keeps the test about the motion. */
static void step_stats(int from, double spm, double *vmax, double *amax) {
  *vmax = 0;
  *amax = 0;
  const int64_t W = 10000;
  if (R.n_steps - from < 2) return;
  int64_t t_end = R.step_t[R.n_steps - 1];
  double vprev = 0;
  int first = 1;
  int i = from;
  for (int64_t t = R.step_t[from]; t + W <= t_end; t += W) {
    while (i < R.n_steps && R.step_t[i] < t) i++;
    int j = i;
    while (j < R.n_steps && R.step_t[j] < t + W) j++;
    /* position at window edges from the last step before each edge */
    int32_t p0 = i > 0 ? R.step_pos[i - 1] : R.step_pos[i];
    int32_t p1 = j > 0 ? R.step_pos[j - 1] : p0;
    double v = (double)(p1 - p0) / spm / ((double)W * 1e-6);
    if (fabs(v) > *vmax) *vmax = fabs(v);
    if (!first && fabs(v - vprev) / ((double)W * 1e-6) > *amax) *amax = fabs(v - vprev) / ((double)W * 1e-6);
    vprev = v;
    first = 0;
  }
}

/* ---------------------------------------------------------------- tests */

static void test_homing_finds_the_end_stop_and_goes_to_the_centre(void) {
  /* given the carriage 30 mm off centre, unknown to the core */
  boot(FW_ROBOT_SINGLE_AXIS, 0.03f);
  CHECK(!S.fw.motion.homed, "homed at boot");
  /* when homing */
  home();
  /* then the count matches the true position, and it sits at the centre */
  CHECK(S.fw.motion.homed && !S.fw.motion.home_failed, "not homed");
  CHECK(abs(S.fw.motion.pos_steps - S.carriage_steps) <= 1, "count %d vs true %d", S.fw.motion.pos_steps,
        S.carriage_steps);
  CHECK_NEAR(fw_simhw_carriage_m(&S), 0.0, 1.0 / 40000, "at centre");
  const hhr_msg_t *st = last_out(HHR_MSG_STATE);
  CHECK(st && (st->u.state.flags & HHR_FLAG_HOMED), "HOMED flag");
}

static void test_homing_gives_up_without_an_end_stop(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  S.endstop_m = -10.0f;  /* a broken switch: never closes */
  hhr_msg_t h = {.type = HHR_MSG_HOME};
  h.u.home.speed_um_s = 400000;
  send_at(&h, S.now_us);
  keepalive_until(S.now_us + 1500000);
  CHECK(!S.fw.motion.homed && S.fw.motion.home_failed, "homed %d failed %d", S.fw.motion.homed,
        S.fw.motion.home_failed);
  CHECK(fabsf(fw_simhw_carriage_m(&S)) < 0.4f, "ran %g m", (double)fw_simhw_carriage_m(&S));
}

static void test_gantry_command_is_refused_until_homed(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  gantry(0.05f, S.now_us + 500000);
  keepalive_until(S.now_us + 600000);
  CHECK(R.n_steps == 0, "moved %d steps unhomed", R.n_steps);
  CHECK(S.fw.rx_rejected == 1, "rejected %u", S.fw.rx_rejected);
}

static void test_gantry_arrives_at_the_commanded_time_within_limits(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  home();
  const float targets[] = {0.06f, -0.04f, 0.0f, 0.0995f};
  const int64_t durations[] = {400000, 300000, 250000, 600000};
  for (int k = 0; k < 4; k++) {
    int from = R.n_steps;
    int64_t arrive = S.now_us + durations[k];
    /* given a reachable target and time, when commanded */
    gantry(targets[k], arrive);
    keepalive_until(arrive - 20000);
    /* then it is not there early (it plans to the time, not as fast as it can) */
    if (fabsf(targets[k] - fw_simhw_carriage_m(&S)) < 1e-4f) CHECK(0, "move %d arrived >20 ms early", k);
    keepalive_until(arrive);
    /* then it is there at the time, within 2 steps (50 um) */
    CHECK_NEAR(fw_simhw_carriage_m(&S), targets[k], 2.0 / 40000, "position at arrive_us");
    keepalive_until(arrive + 30000);
    CHECK_NEAR(fw_simhw_carriage_m(&S), targets[k], 0.6 / 40000, "settled on target");
    double vmax, amax;
    step_stats(from, 40000.0, &vmax, &amax);
    CHECK(vmax <= 0.5 * 1.02, "move %d: %g m/s over the 0.5 m/s limit", k, vmax);
    CHECK(amax <= 5.0 * 1.15, "move %d: %g m/s^2 over the 5 m/s^2 limit", k, amax);
  }
  CHECK(S.fw.motion.late_arrivals == 0, "late %u", S.fw.motion.late_arrivals);
}

static void test_unreachable_time_goes_at_the_limits_and_counts_late(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  home();
  int from = R.n_steps;
  gantry(0.09f, S.now_us + 50000);  /* 90 mm in 50 ms needs far more than 5 m/s^2 */
  keepalive_until(S.now_us + 600000);
  CHECK_NEAR(fw_simhw_carriage_m(&S), 0.09, 0.6 / 40000, "reached eventually");
  double vmax, amax;
  step_stats(from, 40000.0, &vmax, &amax);
  CHECK(vmax <= 0.5 * 1.02 && vmax > 0.45, "vmax %g", vmax);
  CHECK(amax <= 5.0 * 1.15, "amax %g", amax);
  CHECK(S.fw.motion.late_arrivals == 1, "late %u", S.fw.motion.late_arrivals);
}

static void test_command_outside_travel_is_rejected(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  home();
  int from = R.n_steps;
  gantry(0.2f, S.now_us + 500000);
  keepalive_until(S.now_us + 300000);
  CHECK(R.n_steps == from && S.fw.rx_rejected == 1, "moved %d, rejected %u", R.n_steps - from, S.fw.rx_rejected);
}

static void valve(int64_t from, const int64_t *on, int n_on, const int64_t *off, int n_off) {
  hhr_msg_t v = {.type = HHR_MSG_VALVE_SCHEDULE};
  v.u.valve_schedule.from_us = from;
  v.u.valve_schedule.n_on_us = (uint8_t)n_on;
  v.u.valve_schedule.n_off_us = (uint8_t)n_off;
  for (int i = 0; i < n_on; i++) v.u.valve_schedule.on_us[i] = on[i];
  for (int i = 0; i < n_off; i++) v.u.valve_schedule.off_us[i] = off[i];
  send_at(&v, S.now_us);
}

static void test_valve_acts_on_each_event_when_the_clock_passes_it_with_the_vibration_motor(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  const int64_t on[] = {t0 + 10500, t0 + 30000}, off[] = {t0 + 20000, t0 + 45200};
  valve(t0, on, 2, off, 2);
  keepalive_until(t0 + 100000);
  CHECK(R.n_valve == 4, "%d valve changes", R.n_valve);
  const int64_t want[] = {on[0], off[0], on[1], off[1]};
  for (int i = 0; i < R.n_valve && i < 4; i++) {
    CHECK(R.valve_v[i] == (i % 2 == 0), "change %d state", i);
    CHECK(R.valve_t[i] >= want[i] && R.valve_t[i] < want[i] + (int64_t)FW_TICK_US, "change %d at %lld, due %lld", i,
          (long long)R.valve_t[i], (long long)want[i]);
    CHECK(R.vib_t[i] == R.valve_t[i] && R.vib_v[i] == R.valve_v[i], "vibration follows the valve (%d)", i);
  }
  CHECK(S.fw.valve.n == 0, "acted events are removed: %u left", S.fw.valve.n);
  CHECK(count_out(HHR_MSG_ACTUATION) == 4, "actuation reports %d", count_out(HHR_MSG_ACTUATION));
}

static void test_new_schedule_replaces_pending_events_after_its_time(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  const int64_t on1[] = {t0 + 10000, t0 + 50000}, off1[] = {t0 + 20000, t0 + 60000};
  valve(t0, on1, 2, off1, 2);
  /* the second schedule, from t0 + 30 ms: keeps 10/20, drops 50/60, adds 70/80; out of order in time on purpose */
  const int64_t on2[] = {t0 + 70000}, off2[] = {t0 + 80000};
  valve(t0 + 30000, on2, 1, off2, 1);
  CHECK(S.fw.valve.n == 4, "pending %u", S.fw.valve.n);
  for (unsigned i = 1; i < S.fw.valve.n; i++) CHECK(S.fw.valve.ev[i - 1].t_us <= S.fw.valve.ev[i].t_us, "order");
  keepalive_until(t0 + 100000);
  CHECK(R.n_valve == 4 && R.valve_t[2] >= t0 + 70000 && R.valve_t[2] < t0 + 71000, "n %d", R.n_valve);
}

static void test_events_before_the_schedule_time_are_history_not_repeated(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  const int64_t on[] = {t0 + 10000}, off[] = {t0 + 20000};
  valve(t0, on, 1, off, 1);
  keepalive_until(t0 + 30000);
  CHECK(R.n_valve == 2, "n %d", R.n_valve);
  /* when the planner restates the same schedule after both events passed */
  valve(t0 + 30000, on, 1, off, 1);
  keepalive_until(t0 + 60000);
  /* then nothing is done again */
  CHECK(R.n_valve == 2, "re-acted: n %d", R.n_valve);
  /* but an "open now" stamped a little before the schedule's time opens at once */
  const int64_t on2[] = {t0 + 59000}, off2[] = {t0 + 80000};
  valve(t0 + 60000, on2, 1, off2, 1);
  CHECK(R.n_valve == 3 && R.valve_v[2], "did not open: n %d", R.n_valve);
  keepalive_until(t0 + 90000);
  CHECK(R.n_valve == 4 && !R.valve_v[3], "did not close: n %d", R.n_valve);
}

static void test_a_late_schedule_gives_the_state_for_now_without_zero_length_pulses(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  fw_simhw_advance(&S, t0 + 50000);
  /* a schedule from t0 arriving 50 ms late: pulse 10-20 ms is over, 40-70 ms is under way */
  const int64_t on[] = {t0 + 10000, t0 + 40000}, off[] = {t0 + 20000, t0 + 70000};
  valve(t0, on, 2, off, 2);
  CHECK(R.n_valve == 1 && R.valve_v[0] && R.valve_t[0] == t0 + 50000, "n %d", R.n_valve);
  keepalive_until(t0 + 80000);
  CHECK(R.n_valve == 2 && !R.valve_v[1] && R.valve_t[1] >= t0 + 70000 && R.valve_t[1] < t0 + 71000, "n %d", R.n_valve);
}

static void test_unsorted_schedule_is_rejected_whole(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  const int64_t on[] = {t0 + 20000, t0 + 10000}, off[] = {t0 + 30000};
  valve(t0, on, 2, off, 1);
  keepalive_until(t0 + 50000);
  CHECK(R.n_valve == 0 && S.fw.rx_rejected == 1, "acted %d rejected %u", R.n_valve, S.fw.rx_rejected);
}

static void test_schedule_buffer_keeps_the_earliest_when_full(void) {
  fw_sched_t s = {0};
  for (int i = 0; i < FW_SCHED_CAP + 5; i++) {
    fw_event_t e = {.t_us = 1000 - i};  /* arriving latest-first */
    fw_sched_insert(&s, &e);
  }
  CHECK(s.n == FW_SCHED_CAP && s.dropped == 5, "n %u dropped %u", s.n, s.dropped);
  CHECK(s.ev[0].t_us == 1000 - (FW_SCHED_CAP + 4) && s.ev[FW_SCHED_CAP - 1].t_us == 1000 - 5, "kept the earliest");
}

static void test_watchdog_closes_the_valve_and_stops_the_motor_200ms_after_the_last_command(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  home();
  int64_t t0 = S.now_us;
  const int64_t on[] = {t0 + 1000}, off[] = {t0 + 900000};
  valve(t0, on, 1, off, 1);
  gantry(0.09f, t0 + 2000000);  /* a slow move, still going when the link dies */
  /* when nothing more arrives */
  fw_simhw_advance(&S, t0 + 199000);
  CHECK(S.valve && S.vibration && S.fw.motion.rate_steps_s != 0, "tripped early");
  fw_simhw_advance(&S, t0 + 202000);
  /* then the valve is shut, the vibration motor off, the schedule gone, and the carriage decelerating */
  CHECK(!S.valve && !S.vibration && S.fw.valve.n == 0 && S.fw.watchdog_trips == 1, "valve %d vib %d pending %u",
        S.valve, S.vibration, S.fw.valve.n);
  fw_simhw_advance(&S, t0 + 300000);
  CHECK(S.fw.motion.rate_steps_s == 0, "still stepping at %d/s", S.fw.motion.rate_steps_s);
  int32_t stopped = S.carriage_steps;
  fw_simhw_advance(&S, t0 + 1500000);
  CHECK(S.carriage_steps == stopped && !S.valve, "moved or re-opened after the trip");
  const hhr_msg_t *st = last_out(HHR_MSG_STATE);
  CHECK(st && (st->u.state.flags & HHR_FLAG_WATCHDOG), "WATCHDOG flag");
  /* and a new command clears it */
  gantry(0.0f, S.now_us + 500000);
  CHECK(!S.fw.watchdog_tripped, "still tripped");
}

static void test_trigger_is_debounced_and_reported_once_with_its_start_time(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  /* a 2 ms glitch: not a press */
  S.trigger_raw = true;
  fw_simhw_advance(&S, t0 + 2000);
  S.trigger_raw = false;
  fw_simhw_advance(&S, t0 + 20000);
  CHECK(count_out(HHR_MSG_TRIGGER) == 0, "glitch reported");
  /* a press that bounces for 3 ms, then holds */
  int64_t press = t0 + 30000;
  for (int i = 0; i < 6; i++) {
    fw_simhw_advance(&S, press + i * 500);
    S.trigger_raw = i % 2 == 0;
  }
  fw_simhw_advance(&S, press + 3000);
  S.trigger_raw = true;
  int64_t settled = S.now_us;
  fw_simhw_advance(&S, press + 50000);
  CHECK(count_out(HHR_MSG_TRIGGER) == 1, "%d trigger frames", count_out(HHR_MSG_TRIGGER));
  const hhr_msg_t *tr = last_out(HHR_MSG_TRIGGER);
  CHECK(tr && tr->u.trigger.pressed == 1, "pressed");
  CHECK(tr && tr->u.trigger.t_us >= settled - 1000 && tr->u.trigger.t_us <= settled + 1000, "t %lld vs %lld",
        (long long)(tr ? tr->u.trigger.t_us : 0), (long long)settled);
  S.trigger_raw = false;
  fw_simhw_advance(&S, press + 100000);
  CHECK(count_out(HHR_MSG_TRIGGER) == 2 && last_out(HHR_MSG_TRIGGER)->u.trigger.pressed == 0, "release");
}

static void test_ping_answers_with_device_receive_and_send_times(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  hhr_msg_t p = {.type = HHR_MSG_PING};
  p.u.ping.t1_host_us = -123456789;
  int64_t at = S.now_us + 777;
  send_at(&p, at);
  const hhr_msg_t *r = last_out(HHR_MSG_PONG);
  CHECK(r != NULL, "no pong");
  if (r) {
    CHECK(r->u.pong.t1_host_us == -123456789, "t1 echoed");
    CHECK(r->u.pong.t2_dev_us == at && r->u.pong.t3_dev_us >= r->u.pong.t2_dev_us, "t2/t3");
  }
  CHECK(S.fw.watchdog_tripped, "a ping is no command: it must not feed the watchdog");
}

static void test_status_counts_bad_frames_and_they_are_never_acted_on(void) {
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  int64_t t0 = S.now_us;
  hhr_msg_t v = {.type = HHR_MSG_VALVE_SCHEDULE};
  v.u.valve_schedule.from_us = t0;
  v.u.valve_schedule.n_on_us = 1;
  v.u.valve_schedule.on_us[0] = t0;
  uint8_t buf[HHR_FRAME_MAX_ENCODED];
  size_t n = hhr_frame_encode(&v, buf, sizeof buf);
  buf[n / 2] ^= 0x04;  /* one flipped bit */
  fw_simhw_rx(&S, buf, n, t0);
  fw_simhw_advance(&S, t0 + 150000);
  CHECK(R.n_valve == 0, "acted on a corrupted frame");
  const hhr_msg_t *st = last_out(HHR_MSG_STATUS);
  CHECK(st && st->u.status.rx_bad_crc + st->u.status.rx_bad_cobs == 1 && st->u.status.rx_ok == 0, "counters");
}

static void test_inkjet_masks_take_effect_in_time_and_fire_at_the_rate(void) {
  boot(FW_ROBOT_INKJET, 0.0f);
  int64_t t0 = S.now_us;
  hhr_msg_t m = {.type = HHR_MSG_NOZZLE_SCHEDULE};
  m.u.nozzle_schedule.from_us = t0;
  m.u.nozzle_schedule.n_t_us = 2;
  m.u.nozzle_schedule.t_us[0] = t0 + 10000;
  m.u.nozzle_schedule.t_us[1] = t0 + 30000;
  m.u.nozzle_schedule.n_mask = 32;
  m.u.nozzle_schedule.mask[0] = 0x01;   /* nozzle 0 */
  m.u.nozzle_schedule.mask[15] = 0x80;  /* nozzle 127 */
  /* second mask all zero: stop */
  send_at(&m, t0);
  fw_simhw_advance(&S, t0 + 9000);
  CHECK(R.n_fire == 0, "fired early");
  fw_simhw_advance(&S, t0 + 60000);
  /* 20 ms at 1 kHz */
  CHECK(R.n_fire >= 19 && R.n_fire <= 21, "%d fires", R.n_fire);
  CHECK(R.last_fire[0] == 0x01 && R.last_fire[15] == 0x80, "mask");
  CHECK(S.fw.mask_count == 0 && !S.fw.valve_open, "still active");
  /* a mask count that does not match the times is refused */
  m.u.nozzle_schedule.n_mask = 31;
  send_at(&m, S.now_us);
  CHECK(S.fw.rx_rejected == 1, "rejected %u", S.fw.rx_rejected);
  /* gantry and valve commands mean nothing to the inkjet */
  gantry(0.0f, S.now_us);
  CHECK(S.fw.rx_rejected == 2, "rejected %u", S.fw.rx_rejected);
}

static void test_inkjet_watchdog_clears_the_mask(void) {
  boot(FW_ROBOT_INKJET, 0.0f);
  int64_t t0 = S.now_us;
  hhr_msg_t m = {.type = HHR_MSG_NOZZLE_SCHEDULE};
  m.u.nozzle_schedule.from_us = t0;
  m.u.nozzle_schedule.n_t_us = 1;
  m.u.nozzle_schedule.t_us[0] = t0;
  m.u.nozzle_schedule.n_mask = 16;
  memset(m.u.nozzle_schedule.mask, 0xff, 16);
  send_at(&m, t0);
  fw_simhw_advance(&S, t0 + 250000);
  CHECK(S.fw.mask_count == 0 && S.fw.watchdog_trips == 1, "mask %u", S.fw.mask_count);
  int fires = R.n_fire;
  fw_simhw_advance(&S, t0 + 400000);
  CHECK(R.n_fire == fires, "fired after the trip");
  CHECK(fires >= 199 && fires <= 202, "fired %d times in 200 ms", fires);
}

static void test_servos_follow_commands_within_limits_and_go_limp_on_the_watchdog(void) {
  boot(FW_ROBOT_SERVOS, 0.0f);
  CHECK(S.servo_us[0] == 0 && S.servo_us[1] == 0, "pulsing at boot");
  hhr_msg_t m = {.type = HHR_MSG_SERVO_CMD};
  m.u.servo_cmd.angle_urad[0] = 785398;   /* pi/4: 1500 + 500 us */
  m.u.servo_cmd.angle_urad[1] = -1570796; /* -pi/2: 500 us */
  int64_t t0 = S.now_us;
  send_at(&m, t0);
  CHECK(S.servo_us[0] == 2000 && S.servo_us[1] == 500, "pulses %u %u", S.servo_us[0], S.servo_us[1]);
  fw_simhw_advance(&S, t0 + 20000);
  const hhr_msg_t *st = last_out(HHR_MSG_SERVO_STATE);
  CHECK(st && st->u.servo_state.angle_urad[0] == 785398 && st->u.servo_state.powered == 1, "servo_state");
  /* out of range: refused whole */
  m.u.servo_cmd.angle_urad[0] = 1600000;
  send_at(&m, t0 + 30000);
  CHECK(S.servo_us[0] == 2000 && S.fw.rx_rejected == 1, "took an out-of-range angle");
  /* no command for 200 ms: the pulses stop */
  fw_simhw_advance(&S, t0 + 250000);
  CHECK(S.servo_us[0] == 0 && S.servo_us[1] == 0 && S.fw.watchdog_trips == 1, "still driven");
  st = last_out(HHR_MSG_SERVO_STATE);
  CHECK(st && st->u.servo_state.powered == 0, "powered after the trip");
  /* and the other robots' commands mean nothing here */
  gantry(0.0f, S.now_us);
  CHECK(S.fw.rx_rejected == 2, "rejected %u", S.fw.rx_rejected);
}

static void test_servo_board_streams_the_imu_with_each_samples_own_time(void) {
  boot(FW_ROBOT_SERVOS, 0.0f);
  S.fw.cfg.imu_period_us = 1000;  /* the board carries the IMU: read every tick here */
  const int64_t t0 = S.now_us;
  fw_simhw_advance(&S, t0 + 10000);
  const hhr_msg_t *im = last_out(HHR_MSG_IMU);
  CHECK(im && fabsf(im->u.imu.accel[2] - 9.81f) < 1e-6f, "no IMU at rest");  /* fw_simhw's chip without a world */
  const hhr_msg_t *st = last_out(HHR_MSG_STATE);
  CHECK(st && (st->u.state.flags & HHR_FLAG_IMU), "state flags lack IMU: %x", st ? st->u.state.flags : 0);
  /* a world's IMU: samples taken 300 us before each tick; two due at one read are averaged */
  R.n_out = 0;
  const int64_t t1 = S.now_us + 1000 - 300;
  const float a1[3] = {1, 2, 3}, g1[3] = {0.1f, 0.2f, 0.3f}, a2[3] = {3, 4, 5}, g2[3] = {0.3f, 0.4f, 0.5f};
  fw_simhw_imu_push(&S, t1, a1, g1);
  fw_simhw_imu_push(&S, t1 + 200, a2, g2);
  fw_simhw_advance(&S, t1 + 1000);
  CHECK(count_out(HHR_MSG_IMU) == 1, "IMU frames %d", count_out(HHR_MSG_IMU));
  im = last_out(HHR_MSG_IMU);
  CHECK(im->u.imu.t_us == t1, "stamped %lld, sample at %lld", (long long)im->u.imu.t_us, (long long)t1);
  CHECK(fabsf(im->u.imu.accel[0] - 2.0f) < 1e-6f && fabsf(im->u.imu.gyro[2] - 0.4f) < 1e-6f, "not the mean");
  /* nothing due: no frame (not a repeat of the last sample) */
  fw_simhw_advance(&S, t1 + 5000);
  CHECK(count_out(HHR_MSG_IMU) == 1, "IMU frames without samples %d", count_out(HHR_MSG_IMU));
  /* the single-axis board has none */
  boot(FW_ROBOT_SINGLE_AXIS, 0.0f);
  fw_simhw_advance(&S, S.now_us + 10000);
  CHECK(count_out(HHR_MSG_IMU) == 0 && !(last_out(HHR_MSG_STATE)->u.state.flags & HHR_FLAG_IMU), "single-axis IMU");
}

static void test_imu_samples_a_late_world_delivers_at_once_go_out_one_frame_per_period(void) {
  /* hhr-sim-hw's world fell behind real time (a loaded host): 300 ms of its 1 kHz samples reach the
     chip at once, all of them already due. A real chip had each on time: the board sends one frame
     per 2 ms period, each the mean of its two samples at its own time, none lost, none merged (it
     used to send one frame of all 300 stamped with the first, and the next one 300 ms later) */
  boot(FW_ROBOT_SERVOS, 0.0f);
  S.fw.cfg.imu_period_us = 2000;
  fw_simhw_advance(&S, S.now_us + 10000);
  const int64_t t1 = S.now_us + 100;
  S.imu_external = true;                /* a world's chip, whose samples are late */
  fw_simhw_advance(&S, t1 + 300000);    /* the board's reads find nothing for 300 ms */
  R.n_out = 0;
  for (int k = 0; k < 300; k++) {       /* then the world catches up: all 300 at once, all due */
    const float a[3] = {(float)k, 0, 9.81f}, g[3] = {0, 0, 0};
    fw_simhw_imu_push(&S, t1 + 1000 * k, a, g);
  }
  fw_simhw_advance(&S, S.now_us + 60000);
  const int n = count_out(HHR_MSG_IMU);
  CHECK(n == 150, "IMU frames %d for 300 samples at 500 Hz", n);
  int j = 0, bad = 0;
  for (int i = 0; i < R.n_out; i++) {
    if (R.out[i].type != HHR_MSG_IMU) continue;
    const int64_t want_t = t1 + 2000 * j;
    const float want_a = 2.0f * (float)j + 0.5f;   /* the mean of samples 2j and 2j + 1 */
    if (R.out[i].u.imu.t_us != want_t || fabsf(R.out[i].u.imu.accel[0] - want_a) > 1e-4f) {
      if (!bad) fprintf(stderr, "  frame %d: t %lld (want %lld), a %g (want %g)\n", j, (long long)R.out[i].u.imu.t_us,
                        (long long)want_t, (double)R.out[i].u.imu.accel[0], (double)want_a);
      bad++;
    }
    j++;
  }
  CHECK(bad == 0, "%d frames not one period each at their own time", bad);
  CHECK(S.imu_overflows == 0, "lost %u samples", S.imu_overflows);
}

int main(void) {
  RUN(test_homing_finds_the_end_stop_and_goes_to_the_centre);
  RUN(test_homing_gives_up_without_an_end_stop);
  RUN(test_gantry_command_is_refused_until_homed);
  RUN(test_gantry_arrives_at_the_commanded_time_within_limits);
  RUN(test_unreachable_time_goes_at_the_limits_and_counts_late);
  RUN(test_command_outside_travel_is_rejected);
  RUN(test_valve_acts_on_each_event_when_the_clock_passes_it_with_the_vibration_motor);
  RUN(test_new_schedule_replaces_pending_events_after_its_time);
  RUN(test_events_before_the_schedule_time_are_history_not_repeated);
  RUN(test_a_late_schedule_gives_the_state_for_now_without_zero_length_pulses);
  RUN(test_unsorted_schedule_is_rejected_whole);
  RUN(test_schedule_buffer_keeps_the_earliest_when_full);
  RUN(test_watchdog_closes_the_valve_and_stops_the_motor_200ms_after_the_last_command);
  RUN(test_trigger_is_debounced_and_reported_once_with_its_start_time);
  RUN(test_ping_answers_with_device_receive_and_send_times);
  RUN(test_status_counts_bad_frames_and_they_are_never_acted_on);
  RUN(test_inkjet_masks_take_effect_in_time_and_fire_at_the_rate);
  RUN(test_inkjet_watchdog_clears_the_mask);
  RUN(test_servos_follow_commands_within_limits_and_go_limp_on_the_watchdog);
  RUN(test_servo_board_streams_the_imu_with_each_samples_own_time);
  RUN(test_imu_samples_a_late_world_delivers_at_once_go_out_one_frame_per_period);
  return check_failures ? EXIT_FAILURE : EXIT_SUCCESS;
}
