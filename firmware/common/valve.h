/*
 * valve.h - the rim's valve output PB5 (OC1A): solenoid or burst disc.
 *
 * Solenoid: valve_open() drives PB5 high at once (full current for the
 * pull-in), after VALVE_PULL_IN_MS Timer1 takes over with a fast PWM on
 * OC1A at VALVE_HOLD_PWM_HZ and VALVE_HOLD_DUTY_PERMILLE (the hold current
 * of a solenoid is a fraction of its pull-in current; less heat, same
 * holding force). The valve then stays open: a deflating tyre is not
 * re-inflated by closing it, and a closed valve after a crash trigger has
 * no use. Burst disc: one firing pulse of VALVE_FIRE_PULSE_US, ended by the
 * Timer1 compare interrupt (a few cycles of jitter, independent of the main
 * loop); the disc is spent afterwards.
 *
 * The valve never closes again until a disarm (valve_close); valve_init()
 * drives PB5 low before making it an output, so it never floats high.
 *
 * Latch (issue 13): a rim that opened on an authentic trigger must keep the
 * valve open across resets and brown-outs, so valve_latch_set() records it
 * in two EEPROM bytes that the factory image leaves erased (0xFF): the latch
 * byte is programmed to 0x00 with the RFA1's write-only mode (EEPM = 10,
 * 1.8 ms, datasheet 8266 "EEPROM Data Memory", EECR: programming only clears
 * bits), then the event byte the same way. At boot valve_latch_load() reads
 * them: a latch byte other than 0xFF means an authentic trigger was accepted
 * and its record started (a write torn by a power cut leaves some bits
 * cleared, still "latched": the record is only ever started after the valve
 * edge of an authentic trigger), so the caller drives the valve again. A
 * disarm erases the event byte, then the latch byte (erase-only, EEPM = 01,
 * 1.8 ms each); a disarm torn by a power cut leaves the latch set (the safe
 * side for a tyre that has already deflated; the disarm is repeated). The
 * writes start when the EEPROM is free (the counter stores use it too) and
 * are advanced by valve_latch_poll(); the first byte lands <= 1.8 ms after
 * the edge when the EEPROM is idle, <= 5.2 ms when a counter byte (3.4 ms)
 * was in flight.
 */
#ifndef VALVE_H
#define VALVE_H

#include <stdbool.h>
#include <stdint.h>

#define VALVE_PULL_IN_MS            30u     /* solenoid switching time < 10 ms, x3 */
#define VALVE_HOLD_PWM_HZ           20000u  /* above hearing */
#define VALVE_HOLD_DUTY_PERMILLE    400u
#define VALVE_FIRE_PULSE_US         2000u   /* initiator all-fire pulse (1-2 ms class) */
#define VALVE_LATCH_EE_ADDR         0x060u  /* EEPROM map: vehicle_cfg.h, radio_protocol.md 7 */
#define VALVE_EVENT_EE_ADDR         0x061u
#define VALVE_LATCH_ERASED          0xFFu
#define VALVE_LATCH_SET             0x00u

enum valve_state {
    VALVE_CLOSED = 0,
    VALVE_PULL_IN = 1,      /* solenoid at full current */
    VALVE_HOLD = 2,         /* solenoid on PWM hold */
    VALVE_FIRING = 3,       /* burst disc pulse running */
    VALVE_FIRED = 4,        /* burst disc pulse done */
};

void valve_init(bool burst_disc);

/* Open now (idempotent). Returns true on the first call. */
bool valve_open(void);

/* From the main loop, every tick: ends the pull-in. */
void valve_poll(uint32_t now_ms);

/* Close now (an authenticated disarm): PB5 low, timer stopped. */
void valve_close(void);

enum valve_state valve_state(void);

/* True when the EEPROM latch is set; *event gets the recorded event (0xFF if
 * its byte was not written). Waits for a write in flight (after a reset). */
bool valve_latch_load(uint8_t *event);
/* Record an accepted trigger / clear the record (disarm); both return at
 * once, valve_latch_poll() does the EEPROM work. */
void valve_latch_set(uint8_t event);
void valve_latch_clear(void);
/* Every main-loop pass, before the counter stores: starts the next byte
 * when the EEPROM is free. True while latch work is pending. */
bool valve_latch_poll(void);
bool valve_is_burst_disc(void);

#endif /* VALVE_H */
