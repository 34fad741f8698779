/*
 * eeprom_counter.c - two-slot counter ceiling (see eeprom_counter.h).
 */
#include "crc16.h"
#include "eeprom_counter.h"

#define OFF_VALUE       0u
#define OFF_CRC         4u
#define OFF_SEQ         6u
#define OFF_COMMIT      7u      /* the last byte: index order is write order */
#define VALUE_BYTES     4u
#define BYTE_BITS       8u
/* ectr_poll's steps: STEP_UNMARK clears the commit byte, then step
 * STEP_FIRST_BYTE + i writes wbuf[i] (wbuf[OFF_COMMIT] = the mark, last). */
#define STEP_UNMARK     0u
#define STEP_FIRST_BYTE 1u
#define STEP_DONE       (STEP_FIRST_BYTE + ECTR_SLOT_BYTES)

static uint16_t slot_crc(const uint8_t s[ECTR_SLOT_BYTES])
{
    uint16_t crc = CRC16_CCITT_FALSE_INIT;
    for (uint8_t i = 0; i < VALUE_BYTES; i++) {
        crc = crc16_ccitt_false_update(crc, s[OFF_VALUE + i]);
    }
    return crc16_ccitt_false_update(crc, s[OFF_SEQ]);
}

static uint16_t get16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << BYTE_BITS));
}

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

enum ectr_load ectr_load(struct ectr *c, uint16_t base)
{
    uint8_t s[ECTR_SLOTS][ECTR_SLOT_BYTES];
    bool ok[ECTR_SLOTS];
    bool erased[ECTR_SLOTS] = { true, true };

    c->base = base;
    c->writing = false;
    c->writes = 0;
    c->marked = 0;
    for (uint8_t k = 0; k < ECTR_SLOTS; k++) {
        for (uint8_t i = 0; i < ECTR_SLOT_BYTES; i++) {
            s[k][i] = ee_port_read((uint16_t)(base + k * ECTR_SLOT_BYTES + i));
            if (s[k][i] != ECTR_ERASED_BYTE) {
                erased[k] = false;
            }
        }
        if (s[k][OFF_COMMIT] != ECTR_ERASED_BYTE) {
            c->marked |= (uint8_t)(1u << k);
        }
        ok[k] = s[k][OFF_COMMIT] == ECTR_COMMIT_MARK && slot_crc(s[k]) == get16(&s[k][OFF_CRC]);
    }
    if (!ok[0] && !ok[1]) {
        /* Both erased: factory state. One erased and one invalid: the very
         * first update was cut short (slot 0 is always written first), so
         * nothing was ever committed either. Neither erased: corrupt. */
        bool blank = erased[0] || erased[1];
        c->committed = 0;
        c->seq = 0;
        c->newest = 1;          /* the first write goes to slot 0 */
        c->valid = blank;
        return blank ? ECTR_BLANK : ECTR_CORRUPT;
    }
    uint8_t n;
    if (ok[0] && ok[1]) {
        int8_t d = (int8_t)(uint8_t)(s[1][OFF_SEQ] - s[0][OFF_SEQ]);
        n = d > 0 ? 1u : 0u;
    } else {
        n = ok[1] ? 1u : 0u;
    }
    c->newest = n;
    c->committed = get32(&s[n][OFF_VALUE]);
    c->seq = s[n][OFF_SEQ];
    c->valid = true;
    return ECTR_LOADED;
}

bool ectr_begin(struct ectr *c, uint32_t value)
{
    if (c->writing || !c->valid) {
        return false;
    }
    if (value > ECTR_VALUE_MAX) {
        value = ECTR_VALUE_MAX;
    }
    c->wvalue = value;
    c->wseq = (uint8_t)(c->seq + 1u);
    c->wslot = (uint8_t)(c->newest ^ 1u);
    for (uint8_t i = 0; i < VALUE_BYTES; i++) {
        c->wbuf[OFF_VALUE + i] = (uint8_t)(value >> (BYTE_BITS * i));
    }
    c->wbuf[OFF_SEQ] = c->wseq;
    uint16_t crc = slot_crc(c->wbuf);
    c->wbuf[OFF_CRC] = (uint8_t)crc;
    c->wbuf[OFF_CRC + 1u] = (uint8_t)(crc >> BYTE_BITS);
    c->wbuf[OFF_COMMIT] = ECTR_COMMIT_MARK;
    /* A slot whose commit byte is erased may hold anything below it (a cut
     * update): it stays unmarked while its bytes are written. */
    c->widx = (c->marked & (1u << c->wslot)) ? STEP_UNMARK : STEP_FIRST_BYTE;
    c->writing = true;
    return true;
}

bool ectr_poll(struct ectr *c)
{
    if (!c->writing || ee_port_busy()) {
        return false;
    }
    uint16_t slot = (uint16_t)(c->base + c->wslot * ECTR_SLOT_BYTES);
    if (c->widx == STEP_UNMARK) {
        c->widx = STEP_FIRST_BYTE;
        c->marked &= (uint8_t)~(1u << c->wslot);
        ee_port_write((uint16_t)(slot + OFF_COMMIT), ECTR_ERASED_BYTE);
        return false;
    }
    if (c->widx < STEP_DONE) {
        uint8_t i = (uint8_t)(c->widx++ - STEP_FIRST_BYTE);
        ee_port_write((uint16_t)(slot + i), c->wbuf[i]);
        return false;
    }
    /* The last byte's write has finished. */
    c->committed = c->wvalue;
    c->seq = c->wseq;
    c->newest = c->wslot;
    c->marked |= (uint8_t)(1u << c->wslot);
    c->writing = false;
    c->writes++;
    return true;
}

bool ectr_keep_ahead(struct ectr *c, uint32_t live, uint32_t low_water, uint32_t block)
{
    if (c->writing || !c->valid) {
        return false;
    }
    uint32_t need = (live > ECTR_VALUE_MAX - low_water) ? ECTR_VALUE_MAX : live + low_water;
    if (need <= c->committed) {
        return false;
    }
    uint32_t target = (live > ECTR_VALUE_MAX - block) ? ECTR_VALUE_MAX : live + block;
    if (target <= c->committed) {
        return false;           /* clamped at the end of the counter space */
    }
    return ectr_begin(c, target);
}
