/*
 * e2e.h - AUTOSAR E2E profile 2 (CRC-8 0x2F, 4-bit alive counter), the
 * variant cantools implements (cantools.autosar.end_to_end):
 *
 *   byte 0            CRC = CRC-8/0x2F (init 0xFF, final XOR 0xFF, not
 *                     reflected) over payload[1 .. len-1] followed by one
 *                     data-id byte
 *   byte 1, bits 3:0  alive counter, +1 per frame, modulo 16
 *   data id           DataIDList[counter], 16 entries per message (from the
 *                     DBC attribute E2EDataIDs, docs/can_database.md)
 *
 * Pure C, no AVR headers: compiled into the AVR images and, for the tests,
 * into a host shared object (firmware/Makefile, target host).
 */
#ifndef E2E_H
#define E2E_H

#include <stdbool.h>
#include <stdint.h>

#define E2E_P02_CRC_BYTE            0u      /* index of the CRC in the payload */
#define E2E_P02_COUNTER_BYTE        1u      /* index of the counter byte */
#define E2E_P02_COUNTER_MASK        0x0Fu   /* counter bits in that byte */
#define E2E_P02_COUNTER_MODULO      16u     /* counter wraps 15 -> 0 */
#define E2E_P02_DATA_ID_COUNT       16u     /* entries of a DataIDList */
#define E2E_P02_MIN_LENGTH          2u      /* CRC byte + counter byte [bytes] */
/* AUTOSAR E2E_P02Protect increments its counter (initially 0) before it writes
 * it: a stream's first frame carries 1.  Senders start their counter here. */
#define E2E_P02_FIRST_COUNTER       1u

#define E2E_CRC8H2F_POLY            0x2Fu   /* x^8 + x^5 + x^3 + x^2 + x + 1 */
#define E2E_CRC8H2F_INIT            0xFFu
#define E2E_CRC8H2F_XOR_OUT         0xFFu

/* Outcome of the alive-counter comparison (AUTOSAR P2 names in brackets). */
enum e2e_p02_sequence {
    E2E_P02_SEQ_OK = 0,         /* delta 1 .. max_delta        [OK / OKSOMELOST] */
    E2E_P02_SEQ_REPEATED,       /* delta 0: the same counter again     [REPEATED] */
    E2E_P02_SEQ_WRONG,          /* delta > max_delta: frames skipped [WRONGSEQUENCE] */
};

/* Raw CRC-8/0x2F register update over len bytes (no init, no final XOR), so
 * calls can be chained: crc = e2e_crc8h2f_update(E2E_CRC8H2F_INIT, ...). */
uint8_t e2e_crc8h2f_update(uint8_t reg, const uint8_t *data, uint8_t len);

/* The profile 2 CRC of payload[0 .. len-1] for the given data id: over
 * payload[1 .. len-1] then data_id; payload[0] is not read. len >= 2. */
uint8_t e2e_p02_crc(const uint8_t *payload, uint8_t len, uint8_t data_id);

/* The alive counter of a payload (low nibble of byte 1). */
static inline uint8_t e2e_p02_counter(const uint8_t *payload)
{
    return (uint8_t)(payload[E2E_P02_COUNTER_BYTE] & E2E_P02_COUNTER_MASK);
}

/* Sender side: write counter (mod 16) into byte 1's low nibble (the high
 * nibble is kept), then the CRC with data_ids[counter] into byte 0. */
void e2e_p02_protect(uint8_t *payload, uint8_t len,
                     const uint8_t data_ids[E2E_P02_DATA_ID_COUNT], uint8_t counter);

/* Receiver side: true when byte 0 is the CRC for data_ids[counter]. */
bool e2e_p02_crc_ok(const uint8_t *payload, uint8_t len,
                    const uint8_t data_ids[E2E_P02_DATA_ID_COUNT]);

/* Compare a received counter with the last accepted one.  max_delta is
 * 1 + the tolerated number of lost frames (1 = no gap tolerated). */
enum e2e_p02_sequence e2e_p02_check_sequence(uint8_t last_counter, uint8_t counter,
                                             uint8_t max_delta);

#endif /* E2E_H */
