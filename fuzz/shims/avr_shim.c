/*
 * avr_shim.c - the simulated EEPROM and registers behind fuzz/shims/avr/.
 * A byte write keeps the EEPROM busy for FUZZ_EE_BUSY_POLLS readiness
 * polls; fuzz_ee_cut_after(n, torn) cuts the power at the n-th byte write
 * from then on: that byte gets the value torn, later writes are lost, until
 * fuzz_ee_power_on().
 */
#include <string.h>

#include "avr/eeprom.h"
#include "avr/io.h"
#include "avr_shim.h"

volatile uint8_t TCCR3A, TCCR3B;
volatile uint16_t TCNT3;

uint8_t fuzz_ee[FUZZ_EE_BYTES];
static unsigned busy_left;
static long writes_left = -1;
static uint8_t torn_value;
static bool dead;

uint8_t eeprom_read_byte(const uint8_t *addr)
{
    return fuzz_ee[(uintptr_t)addr % FUZZ_EE_BYTES];
}

void eeprom_read_block(void *dst, const void *src, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        ((uint8_t *)dst)[i] = eeprom_read_byte((const uint8_t *)src + i);
    }
}

bool eeprom_is_ready(void)
{
    if (busy_left) {
        busy_left--;
        return false;
    }
    return true;
}

void eeprom_busy_wait(void)
{
    busy_left = 0;
}

void eeprom_write_byte(uint8_t *addr, uint8_t value)
{
    if (dead) {
        return;
    }
    if (writes_left == 0) {
        fuzz_ee[(uintptr_t)addr % FUZZ_EE_BYTES] = torn_value;
        dead = true;
        return;
    }
    if (writes_left > 0) {
        writes_left--;
    }
    fuzz_ee[(uintptr_t)addr % FUZZ_EE_BYTES] = value;
    busy_left = FUZZ_EE_BUSY_POLLS;
}

void fuzz_ee_cut_after(long n, uint8_t torn)
{
    writes_left = n;
    torn_value = torn;
}

bool fuzz_ee_dead(void)
{
    return dead;
}

void fuzz_ee_power_on(void)
{
    dead = false;
    writes_left = -1;
    busy_left = 0;
}
