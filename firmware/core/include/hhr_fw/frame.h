/* Framing of the hhr serial protocol: COBS, CRC-32, version and type checks.
 *
 * Wire frame: COBS(version | type | seq | payload | crc32 le) followed by 0x00.
 * Only standard headers; no allocation; one receiver per link. Every frame
 * that fails a check is counted by reason and dropped, never acted on. */
#ifndef HHR_FW_FRAME_H
#define HHR_FW_FRAME_H
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hhr_proto.h"

/* COBS adds one byte per 254 (and one at the start); plus the delimiter. */
#define HHR_FRAME_MAX_ENCODED (HHR_PROTO_MAX_FRAME + HHR_PROTO_MAX_FRAME / 254u + 2u)

typedef enum {
  HHR_FRAME_OK = 0,
  HHR_FRAME_EMPTY,          /* two delimiters in a row: a resync marker, not an error */
  HHR_FRAME_BAD_COBS,
  HHR_FRAME_BAD_CRC,
  HHR_FRAME_BAD_LENGTH,     /* too short, too long, or wrong payload length for its type */
  HHR_FRAME_BAD_VERSION,
  HHR_FRAME_UNKNOWN_TYPE,
} hhr_frame_result_t;

typedef struct {
  uint32_t ok, bad_cobs, bad_crc, bad_length, bad_version, unknown_type;
} hhr_frame_counters_t;

/* zlib-compatible CRC-32: hhr_crc32(0, p, n) == zlib.crc32(p). */
uint32_t hhr_crc32(uint32_t crc, const uint8_t *p, size_t n);
/* COBS-encode n bytes (no delimiter written); returns the length, 0 if cap is too small. */
size_t hhr_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);
/* COBS-decode n bytes (without the delimiter); returns the length, -1 if invalid or too long. */
int hhr_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);
/* A whole wire frame for msg (with the trailing 0x00); returns its length, 0 if it cannot be encoded. */
size_t hhr_frame_encode(const hhr_msg_t *msg, uint8_t *out, size_t cap);
/* Check and decode the bytes between two delimiters. */
hhr_frame_result_t hhr_frame_decode(const uint8_t *enc, size_t n, hhr_msg_t *out);
/* The counter a result is counted in ("crc", ...), for logs and tests. */
const char *hhr_frame_result_name(hhr_frame_result_t r);

/* Byte-at-a-time receiver. */
typedef struct {
  uint8_t buf[HHR_FRAME_MAX_ENCODED];
  size_t n;
  bool overflow;            /* the current frame outgrew buf: drop until the next delimiter */
  hhr_frame_counters_t count;
  hhr_frame_result_t last;  /* result of the last completed frame */
} hhr_frame_rx_t;

void hhr_frame_rx_init(hhr_frame_rx_t *rx);
/* Feed one byte; returns true when it completed a valid frame, now decoded in *out. */
bool hhr_frame_rx_byte(hhr_frame_rx_t *rx, uint8_t b, hhr_msg_t *out);
/* Forget a partial frame (e.g. after the link was lost): it is counted as bad_length if non-empty. */
void hhr_frame_rx_reset(hhr_frame_rx_t *rx);
#endif
