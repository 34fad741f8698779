/*
 * eeprom_counter.h - a power-cut-safe, wear-levelled 32-bit counter ceiling
 * in EEPROM, written in the background.
 *
 * Two 8-byte slots, written alternately; each holds
 *     value (u32 LE) | crc (u16 LE) | seq (u8) | commit (u8)
 * with crc = CRC-16/CCITT-FALSE over value and seq. A slot is valid when
 * its commit byte is ECTR_COMMIT_MARK and its CRC matches; load takes the
 * valid slot with the newer seq (serial-number order, mod 256).
 *
 * An update writes the slot that does not hold the current value: first
 * its commit byte back to erased (if it is not already), then value, crc
 * and seq, then the commit byte last. The commit byte is therefore never
 * the mark while a data byte of its slot is being written, and a power
 * cut at any byte (the byte it hits torn to any value) leaves the old
 * value or the new one, never a third: not even by a CRC collision, which
 * is what a CRC alone left open (two torn updates in a row once formed a
 * slot that passed its CRC-16; tests/test_rim_logic.py). The CRC still
 * catches bit rot. The first two updates of a blank store take 8 byte
 * writes, every later one 9.
 *
 * The value is a ceiling: everything below it may have been used (sender)
 * or accepted (receiver). Callers keep it ahead of the live counter with
 * ectr_keep_ahead(), so no frame ever waits for the 3.4 ms byte writes.
 *
 * The EEPROM itself is reached through ee_port_*() (eeprom_port_avr.c on
 * the RFA1; a simulated EEPROM with power cuts in the host tests).
 */
#ifndef EEPROM_COUNTER_H
#define EEPROM_COUNTER_H

#include <stdbool.h>
#include <stdint.h>

#define ECTR_SLOT_BYTES         8u
#define ECTR_SLOTS              2u
#define ECTR_AREA_BYTES         (ECTR_SLOT_BYTES * ECTR_SLOTS)
#define ECTR_ERASED_BYTE        0xFFu
#define ECTR_COMMIT_MARK        0x5Au   /* neither erased (0xFF) nor cleared (0x00) */
#define ECTR_VALUE_MAX          0xFFFFFFFEul    /* 0xFFFFFFFF = exhausted */

/* Port to the EEPROM: non-blocking byte write started only when !busy. */
uint8_t ee_port_read(uint16_t addr);
bool ee_port_busy(void);
void ee_port_write(uint16_t addr, uint8_t value);

enum ectr_load {
    ECTR_LOADED = 0,    /* a valid slot was found */
    ECTR_BLANK = 1,     /* no valid slot, one fully erased (factory state,
                         * or the first update ever was cut): value 0 */
    ECTR_CORRUPT = 2,   /* no valid slot, neither erased: value unknown */
};

struct ectr {
    uint16_t base;
    uint32_t committed;     /* value of the newest complete slot */
    uint8_t seq;
    uint8_t newest;         /* slot holding 'committed' */
    bool valid;             /* false after ECTR_CORRUPT */
    bool writing;
    uint8_t marked;         /* bit k: slot k's commit byte is not erased */
    uint8_t widx;           /* next write step (ectr_poll) */
    uint8_t wslot;
    uint8_t wbuf[ECTR_SLOT_BYTES];
    uint32_t wvalue;
    uint8_t wseq;
    uint16_t writes;        /* completed updates since boot */
};

enum ectr_load ectr_load(struct ectr *c, uint16_t base);

/* Start writing 'value' into the other slot; false while a write runs or
 * the store is corrupt. */
bool ectr_begin(struct ectr *c, uint32_t value);

/* Advance a running write by one byte when the EEPROM is free; call often
 * (every main-loop pass). Returns true when an update just completed. */
bool ectr_poll(struct ectr *c);

/* If live + low_water > committed, start a write of live + block (clamped
 * to ECTR_VALUE_MAX). Returns true if a write was started. */
bool ectr_keep_ahead(struct ectr *c, uint32_t live, uint32_t low_water, uint32_t block);

#endif /* EEPROM_COUNTER_H */
