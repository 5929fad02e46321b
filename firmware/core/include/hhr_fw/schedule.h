/* An ordered, fixed-capacity buffer of timed events (valve on/off, nozzle masks).
 * Events are kept sorted by time (ties in insertion order); each is acted on
 * when the clock passes it and then removed. */
#ifndef HHR_FW_SCHEDULE_H
#define HHR_FW_SCHEDULE_H
#include <stdbool.h>
#include <stdint.h>

/* 32 events: a 10 Hz planner sends at most 16 valve events (8 on, 8 off) per
 * schedule and replaces everything after its utime, so two schedules' worth
 * always fit; for the inkjet 32 masks cover ~4 schedules of 7. */
#define FW_SCHED_CAP 32
#define FW_EVENT_DATA 16

typedef struct {
  int64_t t_us;
  uint8_t data[FW_EVENT_DATA];  /* valve: data[0] = open; inkjet: the nozzle mask */
} fw_event_t;

typedef struct {
  fw_event_t ev[FW_SCHED_CAP];
  uint16_t n;
  uint32_t dropped;  /* events that did not fit */
} fw_sched_t;

void fw_sched_clear(fw_sched_t *s);
/* Remove every pending event later than t_us. */
void fw_sched_drop_after(fw_sched_t *s, int64_t t_us);
/* Insert in time order; when full the latest event (possibly this one) is dropped and counted. */
bool fw_sched_insert(fw_sched_t *s, const fw_event_t *e);
/* The earliest event if it is due (t_us <= now_us), else NULL. */
const fw_event_t *fw_sched_due(const fw_sched_t *s, int64_t now_us);
void fw_sched_pop(fw_sched_t *s);
#endif
