/* The hhr robot firmware core: one instance per device, no globals, standard headers only.
 *
 * The board's code calls
 *   fw_rx()          with every byte received from the host (main loop),
 *   fw_tick()        every FW_TICK_US from a timer (main loop, flagged by SysTick),
 *   fw_step_isr()    from the step timer's interrupt, reloading the timer with its result,
 * and provides the HAL (hal.h). Times are the device clock in microseconds. */
#ifndef HHR_FW_FW_H
#define HHR_FW_FW_H
#include <stdbool.h>
#include <stdint.h>

#include "hhr_fw/debounce.h"
#include "hhr_fw/frame.h"
#include "hhr_fw/hal.h"
#include "hhr_fw/motion.h"
#include "hhr_fw/schedule.h"
#include "hhr_proto.h"

/* 1 kHz control tick: valve events act within 1 ms of their time (0.5 mm of
 * nozzle travel at 0.5 m/s), and the motion re-plans at 1 kHz. */
#define FW_TICK_US 1000u
/* IMU frames sent at most per IMU read (the HAL's imu() is read until it has no sample ready) */
#define FW_IMU_FRAMES_PER_READ 8u

typedef enum { FW_ROBOT_SINGLE_AXIS = 0, FW_ROBOT_INKJET = 1, FW_ROBOT_SERVOS = 2 } fw_robot_t;

typedef struct {
  fw_robot_t robot;
  /* GT2 belt on a 20-tooth pulley (40 mm/rev), 200 full steps x 8 microsteps per rev. */
  float steps_per_m;
  float max_speed_m_s, max_accel_m_s2;
  float travel_m;            /* commands outside +-travel_m/2 are rejected */
  float endstop_pos_m;       /* end-stop position from the centre (its sign: which end) */
  float home_speed_m_s;
  uint32_t watchdog_us;      /* HHR_PROTO_WATCHDOG_MS */
  uint32_t debounce_us;      /* trigger must hold this long */
  uint32_t state_period_us;  /* STATE frames */
  uint32_t status_period_us; /* STATUS frames */
  uint32_t fire_period_us;   /* inkjet: fire the active mask this often */
  uint32_t imu_period_us;    /* 0: no IMU frames */
  /* Five-axis pitch/yaw hobby servos: 1500 us at the centre, 500..2500 us over +-pi/2. */
  uint16_t servo_center_us;
  float servo_us_per_rad;
} fw_config_t;

/* Defaults for the robot kind (the values in firmware/README.md). */
fw_config_t fw_default_config(fw_robot_t robot);

typedef struct {
  fw_config_t cfg;
  fw_hal_t hal;
  hhr_frame_rx_t rx;
  fw_motion_t motion;
  fw_sched_t valve;   /* single-axis: valve events */
  fw_sched_t nozzle;  /* inkjet: mask events */
  fw_debounce_t trigger;
  bool valve_open, vibration_on, watchdog_tripped;
  uint8_t mask[HHR_PROTO_MASK_BYTES];
  uint8_t mask_count;
  int64_t last_cmd_us, next_state_us, next_status_us, next_fire_us, next_imu_us;
  int32_t servo_urad[2];
  bool servo_powered;
  uint8_t tx_seq;
  uint32_t rx_rejected, watchdog_trips;
  int64_t now_us;  /* last time seen by fw_rx / fw_tick */
} fw_t;

void fw_init(fw_t *fw, const fw_config_t *cfg, const fw_hal_t *hal, int64_t now_us);
void fw_rx(fw_t *fw, const uint8_t *p, size_t n, int64_t now_us);
void fw_tick(fw_t *fw, int64_t now_us);
uint32_t fw_step_isr(fw_t *fw);
/* The link went down (USB unplugged): drop a partial frame. The watchdog does the rest. */
void fw_link_lost(fw_t *fw);
/* Acted on a valid frame (exposed for the simulator and tests). */
void fw_handle(fw_t *fw, const hhr_msg_t *msg, int64_t now_us);
uint16_t fw_flags(const fw_t *fw);
#endif
