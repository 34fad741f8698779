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
uint32_t can_time_compose(uint16_t wraps, uint16_t cantim, bool overflow_pending);

/* A 16-bit stamp taken at most one wrap before now, extended. */
uint32_t can_time_extend(uint32_t now, uint16_t stamp);

#endif /* CAN_TIME_H */
