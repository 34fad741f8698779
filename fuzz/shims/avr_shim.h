/* avr_shim.h - the fuzz harness's handle on the simulated EEPROM (avr_shim.c). */
#ifndef FUZZ_AVR_SHIM_H
#define FUZZ_AVR_SHIM_H

#include <stdbool.h>
#include <stdint.h>

#define FUZZ_EE_BYTES       4096u       /* AT90CAN128 / ATmega128RFA1: 4 KiB */
#define FUZZ_EE_BUSY_POLLS  2u

extern uint8_t fuzz_ee[FUZZ_EE_BYTES];
void fuzz_ee_cut_after(long n, uint8_t torn);
bool fuzz_ee_dead(void);
void fuzz_ee_power_on(void);

#endif
