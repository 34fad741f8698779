/*
 * gw_auth_avr.c - gateway/gw_auth.c, unmodified, with its AVR part (key and
 * FV store in EEPROM, the MAC check) compiled for the host against the
 * shims in fuzz/shims/avr/. Only this translation unit sees __AVR__.
 * Adds two read-only views for the harness: the EEPROM image the gateway
 * ships (its .eeprom section) and whether the FV store is idle.
 */
#define __AVR__ 1
#include "gw_auth.c"
#undef __AVR__

void fuzz_gw_auth_image(uint8_t *out, size_t n)
{
    memcpy(out, &gw_eeprom, n < sizeof gw_eeprom ? n : sizeof gw_eeprom);
}

size_t fuzz_gw_auth_image_size(void)
{
    return sizeof gw_eeprom;
}

/* The FV store holds the last accepted FV (no write in flight). */
bool fuzz_gw_auth_store_idle(void)
{
    return fv_ok && !fv_store.writing && fv_store.committed == last_fv;
}
