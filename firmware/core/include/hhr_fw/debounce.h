/* Debounce of a bouncing digital input sampled at the control tick: a new
 * level is accepted once it has held for hold_us. */
#ifndef HHR_FW_DEBOUNCE_H
#define HHR_FW_DEBOUNCE_H
#include <stdbool.h>
#include <stdint.h>

typedef struct {
  bool stable, candidate;
  int64_t since_us;  /* first sample of the candidate level */
  uint32_t hold_us;
} fw_debounce_t;

void fw_debounce_init(fw_debounce_t *d, bool level, uint32_t hold_us);
/* Feed a sample; returns true when the stable level changed (then d->since_us is when it began). */
bool fw_debounce_sample(fw_debounce_t *d, bool raw, int64_t now_us);
#endif
