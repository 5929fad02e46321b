#include "hhr_fw/debounce.h"

void fw_debounce_init(fw_debounce_t *d, bool level, uint32_t hold_us) {
  d->stable = d->candidate = level;
  d->since_us = 0;
  d->hold_us = hold_us;
}

bool fw_debounce_sample(fw_debounce_t *d, bool raw, int64_t now_us) {
  if (raw == d->stable) {
    d->candidate = raw;
    return false;
  }
  if (raw != d->candidate) {
    d->candidate = raw;
    d->since_us = now_us;
  }
  if (now_us - d->since_us >= (int64_t)d->hold_us) {
    d->stable = raw;
    return true;
  }
  return false;
}
