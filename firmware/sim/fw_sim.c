/* hhr-fw-sim: the real firmware core running as a device on a pseudo-terminal,
 * with simulated hardware (simhw.c), so bridges, tests and benchmarks talk to
 * the same code the MCU runs over a real tty. See --help. */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <poll.h>
#include <sys/socket.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "simhw.h"

static const char *USAGE =
    "usage: hhr-fw-sim --link PATH [options]\n"
    "\n"
    "Runs the hhr robot firmware core as a device on a pseudo-terminal; PATH becomes a\n"
    "symlink to the pty (open it like a serial port). Simulated: stepper carriage with an\n"
    "end stop, valve, vibration motor, trigger, Xaar 128 head, IMU at rest.\n"
    "\n"
    "  --robot single_axis|inkjet|servos   which robot (default single_axis; servos: the five-axis pitch/yaw)\n"
    "  --link PATH                  symlink to create for the device (required)\n"
    "  --start-pos-m X              carriage position at boot, m from centre (default 0.02)\n"
    "  --drift-ppm P                device clock runs P ppm fast (default 0)\n"
    "  --corrupt P                  replace each byte (both directions) with a random one with probability P\n"
    "  --drop P                     drop each byte (both directions) with probability P\n"
    "  --seed N                     fault-injection random seed (default 1)\n"
    "  --unplug-ms N                on SIGUSR1: unplug the device for N ms, then plug it in again (default 200)\n"
    "  --imu-hz N                   IMU frames per second (default: the robot's, 1000 on servos, else 0: none)\n"
    "  --plant-fd N                 the pins and sensors from/to a simulated world over the connected stream\n"
    "                               socket on fd N (see below); without it the IMU is at rest, the trigger SIGUSR2's\n"
    "  --log FILE                   JSON lines of events (valve, fire, plug, unplug, rx errors) with CLOCK_MONOTONIC ns\n"
    "  -h, --help                   this help\n"
    "\n"
    "Signals: SIGUSR1 unplug/replug, SIGUSR2 toggle the trigger, SIGINT/SIGTERM exit.\n"
    "\n"
    "Plant socket (little-endian records): in 'I' i64 mono_ns, f32 accel[3], f32 gyro[3] (one IMU sample\n"
    "taken at CLOCK_MONOTONIC mono_ns), 'T' u8 pressed (the trigger's raw level); out\n"
    "'O' i64 mono_ns, i32 carriage_steps, u8 valve, u8 vibration, u16 servo_us[2], u32 fires, f32 steps_per_m,\n"
    "u8 first_nozzle, u8 last_nozzle: what the pins did at mono_ns, on every valve, servo or nozzle-mask\n"
    "change and every 5 ms (inkjet: valve = the head is firing; first/last: the mask's lowest and highest\n"
    "nozzle, 255 when none fires).\n";

static volatile sig_atomic_t stop_flag = 0, unplug_flag = 0, trigger_flag = 0;
static void on_stop(int s) { (void)s; stop_flag = 1; }
static void on_usr1(int s) { (void)s; unplug_flag = 1; }
static void on_usr2(int s) { (void)s; trigger_flag = 1; }

typedef struct {
  int master, slave;
  const char *link;
  FILE *log;
  double corrupt, drop;
  uint64_t rng;
  int64_t mono0_ns;
  double drift;
  fw_simhw_t hw;
  uint64_t tx_dropped_full;
  int rx_first_after_plug;
  uint32_t bad_seen;
  int plant;                       /* stream socket to the simulated world, -1 without */
  uint8_t plant_buf[4096];
  size_t plant_n;
  int64_t plant_next_ns;
} sim_t;

static sim_t SIM;

static int64_t mono_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}
/* Device clock: microseconds since boot, running (1 + drift) times as fast as the host's. */
static int64_t dev_us(int64_t mono) { return (int64_t)((double)(mono - SIM.mono0_ns) * 1e-3 * (1.0 + SIM.drift)); }
static int64_t mono_of_dev(int64_t dev) { return SIM.mono0_ns + (int64_t)((double)dev * 1e3 / (1.0 + SIM.drift)); }

static double rnd(void) { /* xorshift64*: reproducible faults for a seed */
  SIM.rng ^= SIM.rng >> 12;
  SIM.rng ^= SIM.rng << 25;
  SIM.rng ^= SIM.rng >> 27;
  return (double)((SIM.rng * 2685821657736338717ull) >> 11) * 0x1.0p-53;
}

/* Faults on a byte stream, in place; returns the new length. */
static size_t faults(uint8_t *p, size_t n) {
  if (SIM.corrupt <= 0 && SIM.drop <= 0) return n;
  size_t k = 0;
  for (size_t i = 0; i < n; i++) {
    if (SIM.drop > 0 && rnd() < SIM.drop) continue;
    uint8_t b = p[i];
    if (SIM.corrupt > 0 && rnd() < SIM.corrupt) b = (uint8_t)(rnd() * 256.0);
    p[k++] = b;
  }
  return k;
}

static void logf_(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void logf_(const char *fmt, ...) {
  if (!SIM.log) return;
  va_list ap;
  va_start(ap, fmt);
  vfprintf(SIM.log, fmt, ap);
  va_end(ap);
  fputc('\n', SIM.log);
  fflush(SIM.log);
}

static void plant_send(int64_t mono);
static void on_write(void *u, const uint8_t *p, size_t n) {
  (void)u;
  /* log what the firmware reports it actuated, with the scheduled time it acted on */
  hhr_msg_t m;
  const bool actuation = n > 1 && hhr_frame_decode(p, n - 1, &m) == HHR_FRAME_OK && m.type == HHR_MSG_ACTUATION;
  /* the inkjet's mask changed (the firmware reports each change): the world sees it at once */
  if (actuation && SIM.hw.fw.cfg.robot == FW_ROBOT_INKJET) plant_send(mono_of_dev(m.u.actuation.t_us));
  if (actuation)
    logf_("{\"ev\":\"actuation\",\"mono_ns\":%lld,\"dev_us\":%lld,\"sched_us\":%lld,\"open\":%d,\"nozzles\":%d}",
          (long long)mono_ns(), (long long)m.u.actuation.t_us, (long long)m.u.actuation.sched_us, m.u.actuation.open,
          m.u.actuation.mask_popcount);
  if (SIM.master < 0) return;  /* unplugged: the USB CDC endpoint is gone, bytes go nowhere */
  uint8_t buf[HHR_FRAME_MAX_ENCODED];
  if (n > sizeof buf) n = sizeof buf;
  memcpy(buf, p, n);
  n = faults(buf, n);
  ssize_t w = write(SIM.master, buf, n);
  if (w < (ssize_t)n) SIM.tx_dropped_full++;  /* nobody reading and the tty buffer is full */
}
static void plant_send(int64_t mono) {
  if (SIM.plant < 0) return;
  uint8_t b[1 + 8 + 4 + 1 + 1 + 2 + 2 + 4 + 4 + 1 + 1];
  size_t k = 0;
  /* the inkjet's "valve" is the head firing: a mask with nozzles in it (the firmware's own state) */
  const bool inkjet = SIM.hw.fw.cfg.robot == FW_ROBOT_INKJET;
  uint8_t first = 255, last = 255;
  for (int i = 0; inkjet && i < 8 * HHR_PROTO_MASK_BYTES; i++)
    if (SIM.hw.fw.mask[i / 8] & (1u << (i % 8))) {
      if (first == 255) first = (uint8_t)i;
      last = (uint8_t)i;
    }
  b[k++] = 'O';
  memcpy(b + k, &mono, 8); k += 8;
  memcpy(b + k, &SIM.hw.carriage_steps, 4); k += 4;
  b[k++] = inkjet ? (first != 255) : SIM.hw.valve;
  b[k++] = SIM.hw.vibration;
  memcpy(b + k, SIM.hw.servo_us, 4); k += 4;
  memcpy(b + k, &SIM.hw.fires, 4); k += 4;
  memcpy(b + k, &SIM.hw.fw.cfg.steps_per_m, 4); k += 4;
  b[k++] = first;
  b[k++] = last;
  /* a world that went away is not an error: the device runs on */
  if (send(SIM.plant, b, k, MSG_DONTWAIT | MSG_NOSIGNAL) < 0 && errno != EAGAIN) {
    close(SIM.plant);
    SIM.plant = -1;
  }
  SIM.plant_next_ns = mono + 5000000;
}
static int64_t mono_of_dev(int64_t dev);
static void on_valve(void *u, int64_t t, bool open) {
  (void)u;
  SIM.hw.valve = open;  /* the observer runs before simhw records it */
  plant_send(mono_of_dev(t));
  logf_("{\"ev\":\"valve\",\"mono_ns\":%lld,\"dev_us\":%lld,\"open\":%d}", (long long)mono_ns(), (long long)t, open);
}
static void on_fire(void *u, int64_t t, const uint8_t mask[16]) {
  (void)u;
  int n = 0;
  for (int i = 0; i < 16; i++) n += __builtin_popcount(mask[i]);
  logf_("{\"ev\":\"fire\",\"mono_ns\":%lld,\"dev_us\":%lld,\"nozzles\":%d}", (long long)mono_ns(), (long long)t, n);
}

static void on_servo(void *u, int64_t t, unsigned idx, uint16_t pulse_us) {
  (void)u;
  if (idx < 2) SIM.hw.servo_us[idx] = pulse_us;
  plant_send(mono_of_dev(t));
  logf_("{\"ev\":\"servo\",\"mono_ns\":%lld,\"dev_us\":%lld,\"idx\":%u,\"pulse_us\":%u}", (long long)mono_ns(),
        (long long)t, idx, pulse_us);
}

/* Datagrams from the simulated world: IMU samples and the trigger's level. */
static void plant_rx(void) {
  ssize_t n = read(SIM.plant, SIM.plant_buf + SIM.plant_n, sizeof SIM.plant_buf - SIM.plant_n);
  if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {  /* the world went away */
    close(SIM.plant);
    SIM.plant = -1;
    return;
  }
  if (n < 0) return;
  SIM.plant_n += (size_t)n;
  size_t at = 0;
  for (;;) {
    const size_t left = SIM.plant_n - at;
    const uint8_t *b = SIM.plant_buf + at;
    if (left >= 1 + 8 + 24 && b[0] == 'I') {
      int64_t mono;
      float v[6];
      memcpy(&mono, b + 1, 8);
      memcpy(v, b + 9, 24);
      fw_simhw_imu_push(&SIM.hw, dev_us(mono), v, v + 3);
      at += 1 + 8 + 24;
    } else if (left >= 2 && b[0] == 'T') {
      fw_simhw_advance(&SIM.hw, dev_us(mono_ns()));  /* as for SIGUSR2: a level seen now acts from now */
      SIM.hw.trigger_raw = b[1] != 0;
      at += 2;
    } else if (left >= 1 && b[0] != 'I' && b[0] != 'T') {
      logf_("{\"ev\":\"plant_bad\",\"mono_ns\":%lld,\"byte\":%d}", (long long)mono_ns(), b[0]);
      at += 1;  /* not a record: skip the byte */
    } else {
      break;  /* a record not complete yet */
    }
  }
  memmove(SIM.plant_buf, SIM.plant_buf + at, SIM.plant_n - at);
  SIM.plant_n -= at;
}

static int plug(void) {
  int m = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (m < 0 || grantpt(m) || unlockpt(m)) {
    perror("hhr-fw-sim: cannot open a pty");
    return -1;
  }
  const char *name = ptsname(m);
  /* hold the slave open ourselves: the master then never sees a hang-up while no host is attached */
  int s = open(name, O_RDWR | O_NOCTTY | O_NONBLOCK);
  struct termios t;
  if (s < 0 || tcgetattr(s, &t)) {
    perror("hhr-fw-sim: cannot open the pty slave");
    close(m);
    return -1;
  }
  cfmakeraw(&t);  /* bytes pass untouched: no echo, no CR/LF mapping, no line buffering */
  tcsetattr(s, TCSANOW, &t);
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s.tmp%d", SIM.link, (int)getpid());
  unlink(tmp);
  if (symlink(name, tmp) || rename(tmp, SIM.link)) {
    fprintf(stderr, "hhr-fw-sim: cannot create the link %s: %s\n", SIM.link, strerror(errno));
    close(s);
    close(m);
    return -1;
  }
  SIM.master = m;
  SIM.slave = s;
  SIM.rx_first_after_plug = 1;
  logf_("{\"ev\":\"plug\",\"mono_ns\":%lld,\"pty\":\"%s\"}", (long long)mono_ns(), name);
  return 0;
}

static void unplug(void) {
  if (SIM.master < 0) return;
  unlink(SIM.link);
  close(SIM.master);
  close(SIM.slave);
  SIM.master = SIM.slave = -1;
  fw_link_lost(&SIM.hw.fw);
  logf_("{\"ev\":\"unplug\",\"mono_ns\":%lld}", (long long)mono_ns());
}

static int parse_double(const char *s, double lo, double hi, const char *what, double *out) {
  char *end;
  errno = 0;
  double v = strtod(s, &end);
  if (errno || *end || !(v >= lo && v <= hi)) {
    fprintf(stderr, "hhr-fw-sim: %s must be a number in [%g, %g], got '%s'\n", what, lo, hi, s);
    return -1;
  }
  *out = v;
  return 0;
}

int main(int argc, char **argv) {
  static const struct option opts[] = {
      {"robot", required_argument, 0, 'r'},     {"link", required_argument, 0, 'l'},
      {"start-pos-m", required_argument, 0, 'p'}, {"drift-ppm", required_argument, 0, 'd'},
      {"corrupt", required_argument, 0, 'c'},   {"drop", required_argument, 0, 'x'},
      {"seed", required_argument, 0, 's'},      {"unplug-ms", required_argument, 0, 'u'},
      {"imu-hz", required_argument, 0, 'i'},    {"log", required_argument, 0, 'L'},
      {"plant-fd", required_argument, 0, 'P'},
      {"help", no_argument, 0, 'h'},            {0, 0, 0, 0}};
  fw_robot_t robot = FW_ROBOT_SINGLE_AXIS;
  double start = 0.02, ppm = 0, seed = 1, unplug_ms = 200, imu_hz = -1;
  const char *log_path = NULL;
  double plant_fd = -1;
  SIM.master = SIM.slave = SIM.plant = -1;
  int c;
  while ((c = getopt_long(argc, argv, "h", opts, NULL)) != -1) {
    int bad = 0;
    switch (c) {
      case 'r':
        if (!strcmp(optarg, "single_axis")) robot = FW_ROBOT_SINGLE_AXIS;
        else if (!strcmp(optarg, "inkjet")) robot = FW_ROBOT_INKJET;
        else if (!strcmp(optarg, "servos")) robot = FW_ROBOT_SERVOS;
        else {
          fprintf(stderr, "hhr-fw-sim: --robot must be single_axis, inkjet or servos, got '%s'\n", optarg);
          bad = 1;
        }
        break;
      case 'l': SIM.link = optarg; break;
      case 'p': bad = parse_double(optarg, -0.1, 0.1, "--start-pos-m", &start); break;
      case 'd': bad = parse_double(optarg, -1000, 1000, "--drift-ppm", &ppm); break;
      case 'c': bad = parse_double(optarg, 0, 1, "--corrupt", &SIM.corrupt); break;
      case 'x': bad = parse_double(optarg, 0, 1, "--drop", &SIM.drop); break;
      case 's': bad = parse_double(optarg, 0, 1e18, "--seed", &seed); break;
      case 'u': bad = parse_double(optarg, 0, 600000, "--unplug-ms", &unplug_ms); break;
      case 'i': bad = parse_double(optarg, 0, 1000, "--imu-hz", &imu_hz); break;
      case 'L': log_path = optarg; break;
      case 'P': bad = parse_double(optarg, 0, 65535, "--plant-fd", &plant_fd); break;
      case 'h': fputs(USAGE, stdout); return 0;
      default: fputs(USAGE, stderr); return 2;
    }
    if (bad) return 2;
  }
  if (!SIM.link || optind < argc) {
    fprintf(stderr, "hhr-fw-sim: %s\n%s", SIM.link ? "unexpected argument" : "--link PATH is required", USAGE);
    return 2;
  }
  if (log_path && !(SIM.log = fopen(log_path, "w"))) {
    fprintf(stderr, "hhr-fw-sim: cannot write %s: %s\n", log_path, strerror(errno));
    return 1;
  }
  SIM.rng = (uint64_t)seed * 0x9e3779b97f4a7c15ull + 1;
  SIM.drift = ppm * 1e-6;
  SIM.mono0_ns = mono_ns();

  fw_config_t cfg = fw_default_config(robot);
  if (imu_hz >= 0) cfg.imu_period_us = imu_hz > 0 ? (uint32_t)(1e6 / imu_hz) : 0u;
  if (plant_fd >= 0) {
    SIM.plant = (int)plant_fd;
    if (fcntl(SIM.plant, F_SETFL, fcntl(SIM.plant, F_GETFL) | O_NONBLOCK) < 0) {
      fprintf(stderr, "hhr-fw-sim: --plant-fd %d is not an open descriptor: %s\n", SIM.plant, strerror(errno));
      return 2;
    }
  }

  fw_simhw_observer_t obs = {.on_write = on_write, .on_valve = on_valve, .on_fire = on_fire,
                             .on_servo = on_servo};
  fw_simhw_init(&SIM.hw, &cfg, &obs, dev_us(mono_ns()), (float)start);

  struct sigaction sa = {0};
  sa.sa_handler = on_stop;
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  sa.sa_handler = on_usr1;
  sigaction(SIGUSR1, &sa, NULL);
  sa.sa_handler = on_usr2;
  sigaction(SIGUSR2, &sa, NULL);
  signal(SIGPIPE, SIG_IGN);

  logf_("{\"ev\":\"start\",\"mono0_ns\":%lld,\"drift\":%.9g}", (long long)SIM.mono0_ns, SIM.drift);
  if (plug()) return 1;
  printf("hhr-fw-sim: %s device on %s\n",
         robot == FW_ROBOT_INKJET ? "inkjet" : robot == FW_ROBOT_SERVOS ? "servos" : "single_axis", SIM.link);
  fflush(stdout);

  int64_t replug_at_ns = -1;
  uint8_t buf[4096];
  while (!stop_flag) {
    if (unplug_flag) {
      unplug_flag = 0;
      unplug();
      replug_at_ns = mono_ns() + (int64_t)(unplug_ms * 1e6);
    }
    if (replug_at_ns >= 0 && mono_ns() >= replug_at_ns) {
      replug_at_ns = -1;
      if (plug()) return 1;
    }
    /* catch up to now before applying a press: a sim descheduled for a while replays the ticks it
       missed, and a press seen now must not reach back into them (it would be stamped before it happened) */
    fw_simhw_advance(&SIM.hw, dev_us(mono_ns()));
    if (trigger_flag) {
      trigger_flag = 0;
      SIM.hw.trigger_raw = !SIM.hw.trigger_raw;
    }
    /* sleep until the next timer event (or bytes arrive) */
    int64_t next_dev = SIM.hw.next_tick_us < SIM.hw.next_step_us ? SIM.hw.next_tick_us : SIM.hw.next_step_us;
    int64_t wait_ns = mono_of_dev(next_dev) - mono_ns();
    if (wait_ns < 0) wait_ns = 0;
    if (wait_ns > 1000000) wait_ns = 1000000;
    struct timespec ts = {0, (long)wait_ns};
    if (SIM.plant >= 0) {
      const int64_t to_report = SIM.plant_next_ns - mono_ns();
      if (to_report < wait_ns) wait_ns = to_report < 0 ? 0 : to_report;
      ts.tv_nsec = (long)wait_ns;
    }
    struct pollfd pfs[2] = {{.fd = SIM.master, .events = POLLIN}, {.fd = SIM.plant, .events = POLLIN}};
    /* an unplugged device (master -1) still hears its world: poll ignores a negative fd */
    int r = ppoll(pfs, 2, &ts, NULL);
    struct pollfd pf = pfs[0];
    if (r > 0 && (pfs[1].revents & (POLLIN | POLLHUP))) plant_rx();
    if (SIM.plant >= 0 && mono_ns() >= SIM.plant_next_ns) {
      fw_simhw_advance(&SIM.hw, dev_us(mono_ns()));
      plant_send(mono_ns());
    }
    if (r > 0 && (pf.revents & POLLIN)) {
      ssize_t n = read(SIM.master, buf, sizeof buf);
      if (n > 0) {
        size_t k = faults(buf, (size_t)n);
        int64_t now = dev_us(mono_ns());
        /* frame by frame, so the log can tell when the framing recovered after a bad frame */
        size_t at = 0;
        while (at < k) {
          size_t end = at;
          while (end < k && buf[end] != 0) end++;
          if (end < k) end++;  /* include the delimiter */
          hhr_frame_counters_t before = SIM.hw.fw.rx.count;
          fw_simhw_rx(&SIM.hw, buf + at, end - at, now);
          at = end;
          const hhr_frame_counters_t *a = &SIM.hw.fw.rx.count;
          uint32_t bad = (a->bad_cobs - before.bad_cobs) + (a->bad_crc - before.bad_crc) +
                         (a->bad_length - before.bad_length) + (a->bad_version - before.bad_version) +
                         (a->unknown_type - before.unknown_type);
          int good = a->ok != before.ok;
          if (bad && !SIM.bad_seen) {
            SIM.bad_seen = 1;
            logf_("{\"ev\":\"rx_bad\",\"mono_ns\":%lld}", (long long)mono_ns());
          }
          if (good && SIM.bad_seen) {
            SIM.bad_seen = 0;
            logf_("{\"ev\":\"rx_good_after_bad\",\"mono_ns\":%lld}", (long long)mono_ns());
          }
          if (good && SIM.rx_first_after_plug) {
            SIM.rx_first_after_plug = 0;
            logf_("{\"ev\":\"rx_first\",\"mono_ns\":%lld}", (long long)mono_ns());
          }
        }
      }
    }
  }
  const hhr_frame_counters_t *a = &SIM.hw.fw.rx.count;
  logf_("{\"ev\":\"exit\",\"mono_ns\":%lld,\"rx_ok\":%u,\"rx_bad_cobs\":%u,\"rx_bad_crc\":%u,\"rx_bad_length\":%u,"
        "\"rx_bad_version\":%u,\"rx_unknown_type\":%u,\"rx_rejected\":%u,\"watchdog_trips\":%u,\"tx_dropped\":%llu}",
        (long long)mono_ns(), a->ok, a->bad_cobs, a->bad_crc, a->bad_length, a->bad_version, a->unknown_type,
        SIM.hw.fw.rx_rejected, SIM.hw.fw.watchdog_trips, (unsigned long long)SIM.tx_dropped_full);
  if (SIM.master >= 0) unlink(SIM.link);
  return 0;
}
