/*
 * can_time.h - the CAN timer (AT90CAN128 datasheet 7679, 19.6 "CAN Timer")
 * extended past its 16-bit wrap. Pure arithmetic, shared by the driver
 * (can.c) and the host tests.
 *
 * The driver counts the OVRTIM overflows in the OVRIT ISR (wraps). With
 * interrupts off, "now" is wraps:CANTIM, one more wrap if OVRTIM is pending
 * and CANTIM has already rolled over (then it is small: the ISR that would
 * count it runs within far less than half a wrap). A 16-bit stamp (CANSTM,
 * captured at RXOK) taken at most one wrap before now is now minus the
 * 16-bit distance between the two.
 */
#ifndef CAN_TIME_H
#define CAN_TIME_H

#include <stdbool.h>
#include <stdint.h>

#define CAN_TIME_HALF_WRAP      0x8000u

/* The extended count from the wrap counter, CANTIM and OVRTIM pending. */
static inline uint32_t can_time_compose_inline(uint16_t wraps, uint16_t cantim, bool overflow_pending)
{
    if (overflow_pending && cantim < CAN_TIME_HALF_WRAP) {
        wraps++;                        /* rolled over; OVRIT has not run yet */
    }
    return ((uint32_t)wraps << 16) | cantim;
}

/* A 16-bit stamp taken at most one wrap before now, extended. */
static inline uint32_t can_time_extend_inline(uint32_t now, uint16_t stamp)
{
    return now - (uint16_t)((uint16_t)now - stamp);
}

/* The same as functions (can_time.c: the host tests' entry points; the
 * driver's ISR uses the inline ones, so that it saves no more registers). */
uint32_t can_time_compose(uint16_t wraps, uint16_t cantim, bool overflow_pending);
uint32_t can_time_extend(uint32_t now, uint16_t stamp);

#endif /* CAN_TIME_H */
