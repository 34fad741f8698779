/*
 * valve.c - valve driver on PB5 / OC1A with Timer1 (ATmega128RFA1).
 */
#if defined(__AVR_ATmega128RFA1__)

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "board.h"
#include "eeprom_counter.h"
#include "valve.h"

#define PWM_TOP             ((uint16_t)(F_CPU / VALVE_HOLD_PWM_HZ - 1u))    /* prescaler 1 */
/* Fast PWM, non-inverting: OC1A is high for OCR1A + 1 of every TOP + 1 timer
 * clocks (datasheet 8266, Timer/Counter1 "Fast PWM Mode": OCR1A = 0 is a one-clock
 * spike, OCR1A = TOP constant high) */
#define PWM_HOLD_OCR        ((uint16_t)(((uint32_t)PWM_TOP + 1u) * VALVE_HOLD_DUTY_PERMILLE / 1000u - 1u))
#define PULSE_PRESCALER     8u
#define PULSE_TICKS         ((uint16_t)((F_CPU / 1000000u) * VALVE_FIRE_PULSE_US / PULSE_PRESCALER))

static volatile uint8_t state;
static bool burst;
static uint32_t pull_in_end_ms;
static bool pull_in_armed;

void valve_init(bool burst_disc)
{
    RIM_VALVE_PORT &= (uint8_t)~_BV(RIM_VALVE_BIT);
    RIM_VALVE_DDR |= _BV(RIM_VALVE_BIT);
    TCCR1B = 0;             /* timer stopped, OC1A disconnected */
    TCCR1A = 0;
    burst = burst_disc;
    state = VALVE_CLOSED;
    pull_in_armed = false;
}

#define PULL_IN_TICK_MARGIN_MS  1u

bool valve_open(void)
{
    if (state != VALVE_CLOSED) {
        return false;
    }
    RIM_VALVE_PORT |= _BV(RIM_VALVE_BIT);       /* the edge that matters */
    if (burst) {
        state = VALVE_FIRING;
        TCNT1 = 0;
        OCR1A = PULSE_TICKS;
        TIFR1 = _BV(OCF1A);
        TIMSK1 = _BV(OCIE1A);
        TCCR1B = _BV(WGM12) | _BV(CS11);        /* CTC, clk/8 */
    } else {
        state = VALVE_PULL_IN;
        pull_in_armed = true;                   /* end time set by the first poll */
    }
    return true;
}

void valve_poll(uint32_t now_ms)
{
    if (state != VALVE_PULL_IN) {
        return;
    }
    if (pull_in_armed) {
        /* now_ms's tick began up to one tick before the edge: one more, so
         * the pull-in lasts at least VALVE_PULL_IN_MS (and less than one
         * tick more) */
        pull_in_armed = false;
        pull_in_end_ms = now_ms + VALVE_PULL_IN_MS + PULL_IN_TICK_MARGIN_MS;
        return;
    }
    if ((int32_t)(now_ms - pull_in_end_ms) >= 0) {
        /* Fast PWM, TOP = ICR1 (mode 14), non-inverting OC1A, clk/1. */
        ICR1 = PWM_TOP;
        OCR1A = PWM_HOLD_OCR;
        TCNT1 = 0;
        TCCR1A = _BV(COM1A1) | _BV(WGM11);
        TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS10);
        state = VALVE_HOLD;
    }
}

void valve_close(void)
{
    TCCR1B = 0;
    TCCR1A = 0;
    TIMSK1 = 0;
    RIM_VALVE_PORT &= (uint8_t)~_BV(RIM_VALVE_BIT);
    state = VALVE_CLOSED;
    pull_in_armed = false;
}

/* ---- the EEPROM latch (valve.h) ----------------------------------------- */

#define EEPM_WRITE_ONLY     _BV(EEPM1)
#define EEPM_ERASE_ONLY     _BV(EEPM0)

enum latch_step {
    LATCH_IDLE = 0,
    LATCH_WRITE_FLAG,       /* 0x060 <- 0x00 */
    LATCH_WRITE_EVENT,      /* 0x061 <- event */
    LATCH_ERASE_EVENT,      /* 0x061 <- 0xFF, then ... */
    LATCH_ERASE_FLAG,       /* 0x060 <- 0xFF */
};

static uint8_t latch_step;
static uint8_t latch_event;

static void ee_start(uint16_t addr, uint8_t value, uint8_t mode)
{
    EEAR = addr;
    EEDR = value;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        /* EEMPE then EEPE within four cycles */
        EECR = (uint8_t)((EECR & (uint8_t)~(_BV(EEPM1) | _BV(EEPM0))) | mode | _BV(EEMPE));
        EECR |= _BV(EEPE);
    }
}

bool valve_latch_load(uint8_t *event)
{
    uint8_t flag = ee_port_read(VALVE_LATCH_EE_ADDR);      /* waits for a write in flight */
    *event = ee_port_read(VALVE_EVENT_EE_ADDR);
    return flag != VALVE_LATCH_ERASED;
}

void valve_latch_set(uint8_t event)
{
    if (latch_step == LATCH_WRITE_FLAG || latch_step == LATCH_WRITE_EVENT) {
        return;                 /* the first accepted event is the record */
    }
    latch_event = event;
    latch_step = LATCH_WRITE_FLAG;
    (void)valve_latch_poll();
}

void valve_latch_clear(void)
{
    latch_step = LATCH_ERASE_EVENT;
    (void)valve_latch_poll();
}

bool valve_latch_poll(void)
{
    if (latch_step == LATCH_IDLE) {
        return false;
    }
    if (ee_port_busy()) {
        return true;
    }
    switch (latch_step) {
    case LATCH_WRITE_FLAG:
        ee_start(VALVE_LATCH_EE_ADDR, VALVE_LATCH_SET, EEPM_WRITE_ONLY);
        latch_step = LATCH_WRITE_EVENT;
        break;
    case LATCH_WRITE_EVENT:
        ee_start(VALVE_EVENT_EE_ADDR, latch_event, EEPM_WRITE_ONLY);
        latch_step = LATCH_IDLE;
        break;
    case LATCH_ERASE_EVENT:
        ee_start(VALVE_EVENT_EE_ADDR, VALVE_LATCH_ERASED, EEPM_ERASE_ONLY);
        latch_step = LATCH_ERASE_FLAG;
        break;
    default:
        ee_start(VALVE_LATCH_EE_ADDR, VALVE_LATCH_ERASED, EEPM_ERASE_ONLY);
        latch_step = LATCH_IDLE;
        break;
    }
    return true;
}

enum valve_state valve_state(void)
{
    return (enum valve_state)state;
}

bool valve_is_burst_disc(void)
{
    return burst;
}

ISR(TIMER1_COMPA_vect)
{
    RIM_VALVE_PORT &= (uint8_t)~_BV(RIM_VALVE_BIT);
    TCCR1B = 0;
    TIMSK1 = 0;
    state = VALVE_FIRED;
}

#endif /* __AVR_ATmega128RFA1__ */
