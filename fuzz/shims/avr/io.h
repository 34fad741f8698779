/*
 * avr/io.h for the host fuzz builds: the registers gw_auth.c touches
 * (Timer3, AT90CAN128 datasheet 7679 section 13) as plain variables.
 */
#ifndef FUZZ_SHIM_AVR_IO_H
#define FUZZ_SHIM_AVR_IO_H

#include <stdint.h>

extern volatile uint8_t TCCR3A, TCCR3B;
extern volatile uint16_t TCNT3;
#define CS31 1
#define _BV(bit) (1u << (bit))

#endif
