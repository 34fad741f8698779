/*
 * fuzz_common.h - what every fuzz target shares: a byte reader over the
 * fuzzer's input, the invariant assertion, and an independent E2E profile 2
 * CRC (AUTOSAR E2E Protocol Specification, profile 2: CRC-8-H2F, polynomial
 * 0x2F, init 0xFF, xor-out 0xFF, over payload bytes 1..n-1 then the DataID),
 * written here bit by bit so that it shares no code with common/e2e.c.
 */
#ifndef FUZZ_COMMON_H
#define FUZZ_COMMON_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

/* A broken safety invariant: name it on stderr, then abort (libFuzzer keeps
 * the input as crash-<sha1>). */
#define FUZZ_ASSERT(cond, what)                                                  \
    do {                                                                         \
        if (!(cond)) {                                                           \
            fprintf(stderr, "fuzz invariant broken: %s (%s:%d: %s)\n", what,     \
                    __FILE__, __LINE__, #cond);                                  \
            abort();                                                             \
        }                                                                        \
    } while (0)

struct fuzz_in {
    const uint8_t *p;
    size_t left;
};

/* The next byte; 0 once the input is used up (the caller checks left). */
static inline uint8_t fuzz_u8(struct fuzz_in *in)
{
    if (in->left == 0u) {
        return 0u;
    }
    in->left--;
    return *in->p++;
}

static inline uint16_t fuzz_u16(struct fuzz_in *in)
{
    uint16_t lo = fuzz_u8(in);
    return (uint16_t)(lo | (uint16_t)fuzz_u8(in) << 8);
}

static inline uint8_t fuzz_crc8h2f_bitwise(uint8_t reg, uint8_t byte)
{
    reg ^= byte;
    for (int b = 0; b < 8; b++) {
        reg = (uint8_t)((reg & 0x80u) ? (reg << 1) ^ 0x2Fu : reg << 1);
    }
    return reg;
}

static inline uint8_t fuzz_e2e_p02_crc(const uint8_t *payload, uint8_t len, uint8_t data_id)
{
    uint8_t reg = 0xFFu;
    for (uint8_t i = 1; i < len; i++) {
        reg = fuzz_crc8h2f_bitwise(reg, payload[i]);
    }
    reg = fuzz_crc8h2f_bitwise(reg, data_id);
    return (uint8_t)(reg ^ 0xFFu);
}

/* CRC-16/CCITT-FALSE (polynomial 0x1021, init 0xFFFF, MSB first), bit by bit:
 * the trigger link's and the key records' CRC, independent of common/crc16.c. */
static inline uint16_t fuzz_crc16_ccitt_false(const uint8_t *d, size_t n)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)d[i] << 8;
        for (int b = 0; b < 8; b++) {
            crc = (uint16_t)((crc & 0x8000u) ? (crc << 1) ^ 0x1021u : crc << 1);
        }
    }
    return crc;
}

#endif /* FUZZ_COMMON_H */
