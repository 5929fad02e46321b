/* The C codec and framing against the shared vectors (firmware/protocol/vectors.toml,
 * also checked by tests/py_modules/bridges/codecs/test_protocol.py), and every malformed-frame path. */
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "hhr_fw/frame.h"
#include "hhr_vectors.h"

static void counters_sum(const hhr_frame_counters_t *c, uint32_t *bad) {
  *bad = c->bad_cobs + c->bad_crc + c->bad_length + c->bad_version + c->unknown_type;
}

static void test_valid_vectors_decode_to_their_message_and_encode_to_their_bytes(void) {
  for (size_t i = 0; i < HHR_N_VALID_VECTORS; i++) {
    const hhr_valid_vector_t *v = &HHR_VALID_VECTORS[i];
    /* given the expected message, when encoded, then the wire bytes match */
    uint8_t out[HHR_FRAME_MAX_ENCODED];
    size_t n = hhr_frame_encode(&v->expect, out, sizeof out);
    CHECK(n == v->n && memcmp(out, v->wire, n) == 0, "%s: encoding differs (%zu vs %zu B)", v->name, n, v->n);
    /* when the wire bytes are received, then exactly one frame decodes and re-encodes to them */
    hhr_frame_rx_t rx;
    hhr_frame_rx_init(&rx);
    hhr_msg_t got;
    int frames = 0;
    for (size_t k = 0; k < v->n; k++) frames += hhr_frame_rx_byte(&rx, v->wire[k], &got);
    CHECK(frames == 1 && rx.count.ok == 1, "%s: %d frames", v->name, frames);
    CHECK(got.type == v->expect.type && got.seq == v->expect.seq, "%s: type/seq", v->name);
    n = hhr_frame_encode(&got, out, sizeof out);
    CHECK(n == v->n && memcmp(out, v->wire, n) == 0, "%s: decode/re-encode differs", v->name);
  }
}

static void test_decoded_fields_are_the_vectors_values(void) {
  /* spot checks of field values, independent of re-encoding */
  for (size_t i = 0; i < HHR_N_VALID_VECTORS; i++) {
    const hhr_valid_vector_t *v = &HHR_VALID_VECTORS[i];
    hhr_msg_t got;
    CHECK(hhr_frame_decode(v->wire, v->n - 1, &got) == HHR_FRAME_OK, "%s", v->name);
    if (!strcmp(v->name, "gantry_cmd_extremes")) {
      CHECK(got.u.gantry_cmd.pos_um == INT32_MIN, "pos %d", got.u.gantry_cmd.pos_um);
      CHECK(got.u.gantry_cmd.arrive_us == INT64_MAX, "arrive");
    }
    if (!strcmp(v->name, "pong")) CHECK(got.u.pong.t1_host_us == -5, "t1 %lld", (long long)got.u.pong.t1_host_us);
    if (!strcmp(v->name, "valve_schedule_full")) {
      CHECK(got.u.valve_schedule.n_on_us == 8 && got.u.valve_schedule.on_us[7] == 8000, "on");
      CHECK(got.u.valve_schedule.n_off_us == 8 && got.u.valve_schedule.off_us[0] == 1500, "off");
    }
    if (!strcmp(v->name, "imu")) CHECK(got.u.imu.accel[2] == 9.8125f && got.u.imu.gyro[2] == -2.0f, "imu");
    if (!strcmp(v->name, "nozzle_schedule_full")) CHECK(got.u.nozzle_schedule.n_mask == 112, "mask count");
  }
}

static void test_every_malformed_vector_is_counted_under_its_reason_and_dropped(void) {
  for (size_t i = 0; i < HHR_N_BAD_VECTORS; i++) {
    const hhr_bad_vector_t *v = &HHR_BAD_VECTORS[i];
    hhr_frame_rx_t rx;
    hhr_frame_rx_init(&rx);
    hhr_msg_t got;
    int frames = 0;
    for (size_t k = 0; k < v->n; k++) frames += hhr_frame_rx_byte(&rx, v->wire[k], &got);
    uint32_t bad;
    counters_sum(&rx.count, &bad);
    CHECK(frames == 0 && rx.count.ok == 0, "%s: acted on", v->name);
    CHECK(bad == 1, "%s: %u bad counted", v->name, bad);
    CHECK(!strcmp(hhr_frame_result_name(rx.last), v->error), "%s: counted as %s, expected %s", v->name,
          hhr_frame_result_name(rx.last), v->error);
  }
}

static void test_receiver_resyncs_at_the_next_delimiter_after_garbage(void) {
  /* given garbage, a frame cut short, and then a good frame */
  const hhr_valid_vector_t *g = &HHR_VALID_VECTORS[2];
  uint8_t stream[600];
  size_t n = 0;
  const uint8_t junk[] = {0x13, 0x37, 0xff, 0x00, 0x00};
  memcpy(stream + n, junk, sizeof junk);
  n += sizeof junk;
  memcpy(stream + n, g->wire, g->n - 5);  /* truncated: its delimiter never comes */
  n += g->n - 5;
  memcpy(stream + n, g->wire, g->n);
  n += g->n;
  hhr_frame_rx_t rx;
  hhr_frame_rx_init(&rx);
  hhr_msg_t got;
  int frames = 0;
  for (size_t k = 0; k < n; k++) frames += hhr_frame_rx_byte(&rx, stream[k], &got);
  /* then the junk and the truncated-plus-next frame are dropped; the good frame after them decodes */
  CHECK(frames == 0, "the truncated frame swallowed the next one's start: %d", frames);
  uint32_t bad;
  counters_sum(&rx.count, &bad);
  CHECK(bad == 2, "bad %u", bad);
  for (size_t k = 0; k < g->n; k++) frames += hhr_frame_rx_byte(&rx, g->wire[k], &got);
  CHECK(frames == 1 && got.type == HHR_MSG_GANTRY_CMD, "no resync");
}

static void test_every_single_byte_corruption_is_caught(void) {
  /* every position x every bit flip of every valid vector: never decoded as a valid frame of other content */
  unsigned flips = 0, passed = 0;
  for (size_t i = 0; i < HHR_N_VALID_VECTORS; i++) {
    const hhr_valid_vector_t *v = &HHR_VALID_VECTORS[i];
    for (size_t k = 0; k + 1 < v->n; k++)
      for (int b = 0; b < 8; b++) {
        uint8_t w[HHR_FRAME_MAX_ENCODED];
        memcpy(w, v->wire, v->n);
        w[k] ^= (uint8_t)(1u << b);
        hhr_frame_rx_t rx;
        hhr_frame_rx_init(&rx);
        hhr_msg_t got;
        for (size_t j = 0; j < v->n; j++) passed += hhr_frame_rx_byte(&rx, w[j], &got);
        flips++;
      }
  }
  CHECK(passed == 0, "%u of %u corrupted frames were accepted", passed, flips);
}

static void test_cobs_round_trips_long_runs_and_zeros(void) {
  uint8_t in[254 * 2 + 3], enc[600], dec[600];
  for (size_t i = 0; i < sizeof in; i++) in[i] = (uint8_t)(i % 300 == 7 ? 0 : (i % 255) + 1);
  for (size_t len = 0; len <= sizeof in; len += 1) {
    size_t e = hhr_cobs_encode(in, len, enc, sizeof enc);
    CHECK(e > 0 && memchr(enc, 0, e) == NULL, "len %zu: encoded contains a zero", len);
    int d = hhr_cobs_decode(enc, e, dec, sizeof dec);
    CHECK(d == (int)len && memcmp(in, dec, len) == 0, "len %zu: round trip", len);
  }
  CHECK(hhr_cobs_encode(in, 100, enc, 50) == 0, "no room must fail, not overflow");
  CHECK(hhr_cobs_decode((const uint8_t[]){0x03, 0x01}, 2, dec, sizeof dec) == -1, "short block");
}

static void test_crc32_matches_zlib(void) {
  /* zlib.crc32(b"123456789") == 0xcbf43926, the CRC-32 check value */
  CHECK(hhr_crc32(0, (const uint8_t *)"123456789", 9) == 0xcbf43926u, "check value");
  CHECK(hhr_crc32(hhr_crc32(0, (const uint8_t *)"1234", 4), (const uint8_t *)"56789", 5) == 0xcbf43926u, "chained");
}

static void test_encoder_refuses_what_the_schema_forbids(void) {
  hhr_msg_t m = {.type = HHR_MSG_VALVE_SCHEDULE};
  m.u.valve_schedule.n_on_us = 9;  /* more than max = 8 */
  uint8_t out[HHR_FRAME_MAX_ENCODED];
  CHECK(hhr_frame_encode(&m, out, sizeof out) == 0, "over-max array encoded");
  hhr_msg_t u = {.type = 0x7f};
  CHECK(hhr_frame_encode(&u, out, sizeof out) == 0, "unknown type encoded");
  hhr_msg_t k = {.type = HHR_MSG_KEEPALIVE};
  CHECK(hhr_frame_encode(&k, out, 3) == 0, "no room");
}

int main(void) {
  RUN(test_valid_vectors_decode_to_their_message_and_encode_to_their_bytes);
  RUN(test_decoded_fields_are_the_vectors_values);
  RUN(test_every_malformed_vector_is_counted_under_its_reason_and_dropped);
  RUN(test_receiver_resyncs_at_the_next_delimiter_after_garbage);
  RUN(test_every_single_byte_corruption_is_caught);
  RUN(test_cobs_round_trips_long_runs_and_zeros);
  RUN(test_crc32_matches_zlib);
  RUN(test_encoder_refuses_what_the_schema_forbids);
  return check_failures ? EXIT_FAILURE : EXIT_SUCCESS;
}
