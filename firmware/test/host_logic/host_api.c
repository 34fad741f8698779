/*
 * host_api.c - the trigger protocol's pure logic as a host shared object
 * (libtrigger_logic.so) for tests/test_rim_logic.py, with a simulated
 * EEPROM behind ee_port_*() that models the byte write time (as a number
 * of busy polls) and a power cut after a chosen number of byte writes.
 *
 * Not an image (no MCU file): built by `make -C firmware host`.
 */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "adc.h"
#include "aes.h"
#include "ccm.h"
#include "crc16.h"
#include "eeprom_counter.h"
#include "frame802154.h"
#include "radio_proto.h"
#include "rim_logic.h"
#include "trigger_link.h"
#include "vehicle_cfg.h"

#define EE_SIM_BYTES        4096u
#define EE_NO_CUT           (-1)

/* ---- simulated EEPROM ------------------------------------------------- */
static uint8_t ee[EE_SIM_BYTES];
static unsigned ee_busy_left;       /* polls until the running write ends */
static unsigned ee_busy_polls = 3;  /* "3.4 ms" in polls */
static long ee_writes;              /* byte writes started since reset */
static long ee_cut_after = EE_NO_CUT;
static int ee_torn_value = -1;      /* value left in the byte hit by the cut */
static bool ee_dead;                /* power is gone: writes are lost */

uint8_t ee_port_read(uint16_t addr) { return ee[addr % EE_SIM_BYTES]; }

bool ee_port_busy(void)
{
    if (ee_busy_left) {
        ee_busy_left--;
        return true;
    }
    return false;
}

void ee_port_write(uint16_t addr, uint8_t value)
{
    if (ee_dead) {
        return;
    }
    if (ee_cut_after != EE_NO_CUT && ee_writes >= ee_cut_after) {
        if (ee_torn_value >= 0) {
            ee[addr % EE_SIM_BYTES] = (uint8_t)ee_torn_value;
        }
        ee_dead = true;
        return;
    }
    ee[addr % EE_SIM_BYTES] = value;
    ee_writes++;
    ee_busy_left = ee_busy_polls;
}

void h_ee_fill(uint8_t v) { memset(ee, v, sizeof ee); ee_writes = 0; ee_dead = false; ee_busy_left = 0; }
void h_ee_write_raw(uint16_t a, const uint8_t *p, uint16_t n) { memcpy(&ee[a], p, n); }
void h_ee_read_raw(uint16_t a, uint8_t *p, uint16_t n) { memcpy(p, &ee[a], n); }
void h_ee_set_busy_polls(unsigned n) { ee_busy_polls = n; }
/* cut after n byte writes; torn < 0: the hit byte keeps its old value */
void h_ee_set_cut(long n, int torn) { ee_cut_after = n; ee_torn_value = torn; ee_dead = false; }
bool h_ee_dead(void) { return ee_dead; }   /* the cut has happened: the chip is off */
void h_ee_power_on(void) { ee_cut_after = EE_NO_CUT; ee_dead = false; ee_busy_left = 0; ee_writes = 0; }
long h_ee_writes(void) { return ee_writes; }

/* ---- counter store ------------------------------------------------------ */
static struct ectr ctr;
int h_ectr_load(uint16_t base) { return (int)ectr_load(&ctr, base); }
uint32_t h_ectr_committed(void) { return ctr.committed; }
bool h_ectr_valid(void) { return ctr.valid; }
bool h_ectr_begin(uint32_t v) { return ectr_begin(&ctr, v); }
bool h_ectr_writing(void) { return ctr.writing; }
bool h_ectr_keep_ahead(uint32_t live, uint32_t low, uint32_t block)
{
    return ectr_keep_ahead(&ctr, live, low, block);
}
/* Poll until the write is finished or max polls; returns polls used. */
unsigned h_ectr_run(unsigned max)
{
    unsigned i = 0;
    while (ctr.writing && i < max) {
        (void)ectr_poll(&ctr);
        i++;
    }
    return i;
}

/* ---- crypto and framing ------------------------------------------------- */
uint16_t h_crc16_ccitt_false(const uint8_t *p, uint8_t n) { return crc16_ccitt_false(p, n); }
uint16_t h_crc16_kermit(const uint8_t *p, uint8_t n) { return crc16_kermit(p, n); }
void h_aes_set_key(const uint8_t *k) { aes128_set_key(k); }
void h_aes_encrypt(const uint8_t *in, uint8_t *out) { (void)aes128_encrypt(in, out); }

int h_ccm_seal(const uint8_t *nonce, const uint8_t *a, uint8_t alen, uint8_t *m, uint8_t mlen,
               bool enc, uint8_t miclen, uint8_t *mic)
{
    return (int)ccm_star_seal(nonce, a, alen, m, mlen, enc, miclen, mic);
}

int h_ccm_open(const uint8_t *nonce, const uint8_t *a, uint8_t alen, uint8_t *m, uint8_t mlen,
               bool enc, uint8_t miclen, const uint8_t *mic)
{
    return (int)ccm_star_open(nonce, a, alen, m, mlen, enc, miclen, mic);
}

void h_radio_nonce(const uint8_t *ext, uint32_t ctr_v, uint8_t level, uint8_t *nonce)
{
    radio_nonce(ext, ctr_v, level, nonce);
}

/* Seal a frame as the transmitter does (key set by h_aes_set_key). */
uint8_t h_radio_seal(uint8_t *psdu, bool ack, uint8_t seq, uint16_t pan, uint16_t dst,
                     uint16_t src, uint32_t fc, const uint8_t *payload, uint8_t plen,
                     const uint8_t *self_ext)
{
    struct f154_tx h = { .ack_request = ack, .seq = seq, .pan = pan, .dst = dst, .src = src,
                         .sec_level = RADIO_SEC_LEVEL, .frame_counter = fc };
    return radio_seal(psdu, &h, payload, plen, self_ext);
}

/* ---- rim logic ------------------------------------------------------------ */
static struct rim_logic rim;
#define H_CTR_AREA  0x040u

/* cfg: 32-byte vehicle record. Returns the ectr load result, or -1 if the
 * record is invalid. */
int h_rim_init(const uint8_t *cfg, uint8_t wheel)
{
    struct vehicle_cfg c;
    memcpy(&c, cfg, sizeof c);
    if (!vcfg_valid(&c)) {
        return -1;
    }
    rim_logic_init(&rim, &c, wheel, H_CTR_AREA);
    return (int)rim.load;
}

static uint8_t h_rim_mask = 0xFFu;      /* the last frame's trigger wheel mask */

int h_rim_frame(const uint8_t *psdu, uint8_t len, bool crc_ok, int *verdict, uint8_t *event)
{
    struct radio_trigger t = { .wheel_mask = 0xFFu };   /* not 0: a mask left unset shows */
    enum radio_verdict v;
    enum rim_action a = rim_logic_frame(&rim, psdu, len, crc_ok, &t, &v);
    *verdict = (int)v;
    *event = t.event;
    h_rim_mask = t.wheel_mask;
    return (int)a;
}
uint8_t h_rim_last_mask(void) { return h_rim_mask; }

void h_rim_poll(unsigned n)
{
    for (unsigned i = 0; i < n; i++) {
        rim_logic_poll(&rim);
    }
}

uint32_t h_rim_highest(void) { return rim.rx.highest; }
uint32_t h_rim_committed(void) { return rim.ctr.committed; }
bool h_rim_writing(void) { return rim.ctr.writing; }
uint16_t h_rim_rej(int v) { return (v >= 0 && v < RV_COUNT) ? rim.rej[v] : 0; }
uint8_t h_rim_rej_class(uint8_t c) { return rim_logic_rej_class(&rim, c); }

/* ---- SPI link codec ------------------------------------------------------ */
uint8_t h_tl_encode(uint8_t *buf, uint8_t cmd, uint8_t seq, const uint8_t *p, uint8_t n)
{
    return tl_encode(buf, cmd, seq, p, n);
}

int h_tl_decode(const uint8_t *buf, uint8_t len, uint8_t *cmd, uint8_t *seq, uint8_t *plen)
{
    return tl_decode(buf, len, cmd, seq, plen) ? 1 : 0;
}

/* ---- SPI link, the master's side (the gateway's gw_link) over a scripted slave */
#define H_XFER_MAX 64u
static uint8_t h_xfer_tx[H_XFER_MAX];
static uint8_t h_xfer_len;
static bool h_slave_echo;                   /* each MISO byte: the MOSI byte before it XOR 0xFF */
static uint8_t h_slave_miso[H_XFER_MAX];    /* else these bytes */
static struct trigger_link h_link;

static void h_xfer(const uint8_t *tx, uint8_t *rx, uint8_t n)
{
    h_xfer_len = n;
    for (uint8_t i = 0; i < n && i < H_XFER_MAX; i++) {
        h_xfer_tx[i] = tx[i];
        rx[i] = h_slave_echo ? (i ? (uint8_t)(tx[i - 1u] ^ 0xFFu) : 0u) : h_slave_miso[i];
    }
}

void h_tl_master_init(uint8_t seq) { tl_init(&h_link, h_xfer); h_link.seq = seq; }
void h_tl_slave(bool echo, const uint8_t *miso, uint8_t n)
{
    h_slave_echo = echo;
    memset(h_slave_miso, 0, sizeof h_slave_miso);
    memcpy(h_slave_miso, miso, n < H_XFER_MAX ? n : H_XFER_MAX);
}
uint8_t h_tl_last_mosi(uint8_t *out) { memcpy(out, h_xfer_tx, h_xfer_len); return h_xfer_len; }
uint8_t h_tl_send_trigger_echo(uint8_t event, uint8_t mask, bool *echo_ok)
{
    return tl_send_trigger_echo(&h_link, event, mask, echo_ok);
}
bool h_tl_repeat_trigger(uint8_t seq, uint8_t event, uint8_t mask)
{
    return tl_repeat_trigger(&h_link, seq, event, mask);
}
bool h_tl_read_delivery(uint8_t *event, uint8_t *confirmed)
{
    struct tl_delivery d = { 0 };   /* a failed read leaves it unwritten: the caller gets zeros */
    bool ok = tl_read_delivery(&h_link, &d);
    *event = d.event;
    *confirmed = d.confirmed;
    return ok;
}
bool h_tl_delivery_decode(const uint8_t *p, uint8_t plen)
{
    struct tl_delivery d;
    return tl_delivery_decode(p, plen, &d);
}

/* ---- ADC ------------------------------------------------------------------- */
uint16_t h_adc_code_to_mbar(uint16_t code) { return adc_code_to_mbar(code); }
uint16_t h_adc_code_to_sensor_mv(uint16_t code) { return adc_code_to_sensor_mv(code); }
