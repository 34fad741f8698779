/*
 * avr/eeprom.h for the host fuzz builds (docs/fuzzing.md): the avr-libc
 * calls gw_auth.c uses, over a simulated EEPROM (fuzz/shims/avr_shim.c)
 * with the byte write time of the ATmega/AT90CAN EEPROM as a number of
 * busy polls and a power cut after a chosen number of byte writes.
 */
#ifndef FUZZ_SHIM_AVR_EEPROM_H
#define FUZZ_SHIM_AVR_EEPROM_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define EEMEM __attribute__((used))

uint8_t eeprom_read_byte(const uint8_t *addr);
void eeprom_write_byte(uint8_t *addr, uint8_t value);
void eeprom_read_block(void *dst, const void *src, size_t n);
bool eeprom_is_ready(void);
void eeprom_busy_wait(void);

#endif
