#include "hhr_fw/frame.h"

#include <string.h>

/* Nibble-wise CRC-32 (reflected, poly 0xEDB88320): a 64-byte table instead of
 * 1 KiB, two lookups per byte; fast enough for a few hundred frames a second
 * on a Cortex-M3 and the same code on the host. */
static const uint32_t crc_nibble[16] = {
    0x00000000u, 0x1db71064u, 0x3b6e20c8u, 0x26d930acu, 0x76dc4190u, 0x6b6b51f4u,
    0x4db26158u, 0x5005713cu, 0xedb88320u, 0xf00f9344u, 0xd6d6a3e8u, 0xcb61b38cu,
    0x9b64c2b0u, 0x86d3d2d4u, 0xa00ae278u, 0xbdbdf21cu};

uint32_t hhr_crc32(uint32_t crc, const uint8_t *p, size_t n) {
  crc = ~crc;
  for (size_t i = 0; i < n; i++) {
    crc ^= p[i];
    crc = (crc >> 4) ^ crc_nibble[crc & 0xfu];
    crc = (crc >> 4) ^ crc_nibble[crc & 0xfu];
  }
  return ~crc;
}

size_t hhr_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap) {
  if (cap < 1) return 0;
  size_t code_at = 0, at = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; i++) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = at++;
      code = 1;
      if (at > cap) return 0;
    } else {
      if (at >= cap) return 0;
      out[at++] = in[i];
      if (++code == 0xff) {
        out[code_at] = code;
        code_at = at++;
        code = 1;
        if (at > cap) return 0;
      }
    }
  }
  out[code_at] = code;
  return at;
}

int hhr_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap) {
  size_t i = 0, at = 0;
  while (i < n) {
    uint8_t code = in[i++];
    if (code == 0) return -1;  /* a zero never appears inside an encoded frame */
    for (uint8_t k = 1; k < code; k++) {
      if (i >= n || in[i] == 0 || at >= cap) return -1;  /* block runs past the frame */
      out[at++] = in[i++];
    }
    if (code != 0xff && i < n) {
      if (at >= cap) return -1;
      out[at++] = 0;
    }
  }
  return (int)at;
}

size_t hhr_frame_encode(const hhr_msg_t *msg, uint8_t *out, size_t cap) {
  uint8_t raw[HHR_PROTO_MAX_FRAME];
  raw[0] = HHR_PROTO_VERSION;
  raw[1] = msg->type;
  raw[2] = msg->seq;
  int len = hhr_proto_encode_payload(msg, raw + HHR_PROTO_HEADER,
                                     sizeof raw - HHR_PROTO_HEADER - HHR_PROTO_TRAILER);
  if (len < 0) return 0;
  size_t n = (size_t)len + HHR_PROTO_HEADER;
  uint32_t crc = hhr_crc32(0, raw, n);
  for (int k = 0; k < 4; k++) raw[n++] = (uint8_t)(crc >> (8 * k));
  if (cap < 1) return 0;
  size_t e = hhr_cobs_encode(raw, n, out, cap - 1);
  if (e == 0) return 0;
  out[e++] = 0;
  return e;
}

hhr_frame_result_t hhr_frame_decode(const uint8_t *enc, size_t n, hhr_msg_t *out) {
  uint8_t raw[HHR_PROTO_MAX_FRAME];
  if (n == 0) return HHR_FRAME_EMPTY;
  int len = hhr_cobs_decode(enc, n, raw, sizeof raw);
  if (len < 0) {
    /* a frame that decodes to more than max_frame is a length error, not a COBS one */
    uint8_t big[HHR_FRAME_MAX_ENCODED];
    return hhr_cobs_decode(enc, n, big, sizeof big) > (int)HHR_PROTO_MAX_FRAME ? HHR_FRAME_BAD_LENGTH
                                                                                : HHR_FRAME_BAD_COBS;
  }
  if ((size_t)len < HHR_PROTO_HEADER + HHR_PROTO_TRAILER) return HHR_FRAME_BAD_LENGTH;
  size_t body = (size_t)len - HHR_PROTO_TRAILER;
  uint32_t want = (uint32_t)raw[body] | (uint32_t)raw[body + 1] << 8 | (uint32_t)raw[body + 2] << 16 |
                  (uint32_t)raw[body + 3] << 24;
  if (hhr_crc32(0, raw, body) != want) return HHR_FRAME_BAD_CRC;
  if (raw[0] != HHR_PROTO_VERSION) return HHR_FRAME_BAD_VERSION;
  out->type = raw[1];
  out->seq = raw[2];
  switch (hhr_proto_decode_payload(raw[1], raw + HHR_PROTO_HEADER, body - HHR_PROTO_HEADER, out)) {
    case HHR_DECODE_OK: return HHR_FRAME_OK;
    case HHR_DECODE_UNKNOWN_TYPE: return HHR_FRAME_UNKNOWN_TYPE;
    default: return HHR_FRAME_BAD_LENGTH;
  }
}

const char *hhr_frame_result_name(hhr_frame_result_t r) {
  switch (r) {
    case HHR_FRAME_OK: return "ok";
    case HHR_FRAME_EMPTY: return "empty";
    case HHR_FRAME_BAD_COBS: return "cobs";
    case HHR_FRAME_BAD_CRC: return "crc";
    case HHR_FRAME_BAD_LENGTH: return "length";
    case HHR_FRAME_BAD_VERSION: return "version";
    case HHR_FRAME_UNKNOWN_TYPE: return "unknown_type";
  }
  return "?";
}

void hhr_frame_rx_init(hhr_frame_rx_t *rx) { memset(rx, 0, sizeof *rx); }

static void count(hhr_frame_rx_t *rx, hhr_frame_result_t r) {
  rx->last = r;
  switch (r) {
    case HHR_FRAME_OK: rx->count.ok++; break;
    case HHR_FRAME_EMPTY: break;
    case HHR_FRAME_BAD_COBS: rx->count.bad_cobs++; break;
    case HHR_FRAME_BAD_CRC: rx->count.bad_crc++; break;
    case HHR_FRAME_BAD_LENGTH: rx->count.bad_length++; break;
    case HHR_FRAME_BAD_VERSION: rx->count.bad_version++; break;
    case HHR_FRAME_UNKNOWN_TYPE: rx->count.unknown_type++; break;
  }
}

bool hhr_frame_rx_byte(hhr_frame_rx_t *rx, uint8_t b, hhr_msg_t *out) {
  if (b != 0) {
    if (rx->n < sizeof rx->buf) rx->buf[rx->n++] = b;
    else rx->overflow = true;
    return false;
  }
  hhr_frame_result_t r = rx->overflow ? HHR_FRAME_BAD_LENGTH : hhr_frame_decode(rx->buf, rx->n, out);
  rx->n = 0;
  rx->overflow = false;
  count(rx, r);
  return r == HHR_FRAME_OK;
}

void hhr_frame_rx_reset(hhr_frame_rx_t *rx) {
  if (rx->n > 0 || rx->overflow) count(rx, HHR_FRAME_BAD_LENGTH);
  rx->n = 0;
  rx->overflow = false;
}
