#include "hhr_fw/schedule.h"

#include <string.h>

void fw_sched_clear(fw_sched_t *s) { s->n = 0; }

void fw_sched_drop_after(fw_sched_t *s, int64_t t_us) {
  /* sorted: keep the prefix with t <= t_us */
  uint16_t k = 0;
  while (k < s->n && s->ev[k].t_us <= t_us) k++;
  s->n = k;
}

bool fw_sched_insert(fw_sched_t *s, const fw_event_t *e) {
  uint16_t at = s->n;
  while (at > 0 && s->ev[at - 1].t_us > e->t_us) at--;
  if (s->n == FW_SCHED_CAP) {
    s->dropped++;
    if (at == FW_SCHED_CAP) return false;  /* the new event is the latest: drop it */
    s->n--;                                /* drop the current latest */
  }
  memmove(&s->ev[at + 1], &s->ev[at], (size_t)(s->n - at) * sizeof s->ev[0]);
  s->ev[at] = *e;
  s->n++;
  return true;
}

const fw_event_t *fw_sched_due(const fw_sched_t *s, int64_t now_us) {
  return (s->n > 0 && s->ev[0].t_us <= now_us) ? &s->ev[0] : 0;
}

void fw_sched_pop(fw_sched_t *s) {
  if (s->n == 0) return;
  memmove(&s->ev[0], &s->ev[1], (size_t)(s->n - 1) * sizeof s->ev[0]);
  s->n--;
}
