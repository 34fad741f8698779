/*
 * trx.c - TRX24 driver (see trx.h).
 */
#if defined(__AVR_ATmega128RFA1__)

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>

#include "events.h"
#include "aes.h"
#include "trx.h"

#define TRX_STATUS_MASK         0x1Fu
#define TRX_CMD_MASK            0x1Fu
#define TRAC_SHIFT              5u
#define CHANNEL_MASK            0x1Fu
#define MAX_FRAME_RETRIES_SHIFT 4u
#define MAX_CSMA_RETRIES_SHIFT  1u
/* One poll ~ 6 cycles; 2000 polls ~ 0.75 ms >> 110 us (TRX_OFF -> PLL_ON). */
#define TRX_STATE_POLLS_MAX     2000u
#define TRX_FB                  (&TRXFBST)

static volatile bool rx_pending;
/* A received frame not yet taken when a transmission is loaded: the frame
 * buffer is shared by RX and TX (datasheet 9.3.1.2, Frame Buffer), so the
 * frame is moved here first (a rebooting rim's boot announcement once went
 * into the buffer over a trigger copy received while its banner was printed,
 * and the rim then read its own status frame as that copy: reject v=4). */
static uint8_t held_psdu[TRX_MAX_PSDU];
static uint8_t held_len;
static bool held_crc_ok;
static volatile bool rx_held;
static volatile bool tx_pending;
static volatile bool tx_done;
static volatile uint8_t tx_trac;
/* Filtered frames (see trx.h): a frame is "open" from its RX_START until its
 * RX_END; one that ends without RX_END is counted by whether AMI came. */
static volatile bool frame_open;
static volatile bool frame_ami;
static volatile uint16_t filt_addr;
static volatile uint16_t filt_fcs;
/* After a frame that asked for an ACK the radio sends it 192 us later
 * (aTurnaroundTime) and stays BUSY_RX_AACK until it is out (datasheet 8266
 * 9.4.2.4.2, Figure 9-11): BUSY_RX_AACK with no frame open (its RX_END has
 * come, no new RX_START) is that ACK, and a state change meanwhile must wait
 * (on the bench a PLL_ON then put the next frame on air over the ACK). */
#define BUSY_RX_AACK_STATE      0x11u

uint8_t trx_state(void)
{
    return (uint8_t)(TRX_STATUS & TRX_STATUS_MASK);
}

static bool trx_goto(uint8_t cmd, uint8_t status)
{
    TRX_STATE = cmd;
    for (uint16_t i = 0; i < TRX_STATE_POLLS_MAX; i++) {
        if (trx_state() == status) {
            return true;
        }
    }
    return false;
}

bool trx_init(const struct trx_cfg *cfg)
{
    PRR1 &= (uint8_t)~_BV(PRTRX24);
    aes128_key_lost();
    TRXPR &= (uint8_t)~_BV(SLPTR);
    IRQ_MASK = 0;
    if (!trx_goto(CMD_FORCE_TRX_OFF, TRX_OFF)) {
        return false;
    }
    PHY_CC_CCA = (uint8_t)((PHY_CC_CCA & (uint8_t)~CHANNEL_MASK) | (cfg->channel & CHANNEL_MASK));
    PAN_ID_0 = (uint8_t)cfg->pan;
    PAN_ID_1 = (uint8_t)(cfg->pan >> 8);
    SHORT_ADDR_0 = (uint8_t)cfg->short_addr;
    SHORT_ADDR_1 = (uint8_t)(cfg->short_addr >> 8);
    volatile uint8_t *ieee = &IEEE_ADDR_0;
    for (uint8_t i = 0; i < TRX_EXT_ADDR_BYTES; i++) {
        ieee[i] = cfg->ext[i];
    }
    CSMA_SEED_0 = (uint8_t)(cfg->ext[0] ^ cfg->ext[1] ^ (uint8_t)cfg->short_addr);
    TRX_CTRL_1 |= _BV(TX_AUTO_CRC_ON);
    TRX_CTRL_2 = (uint8_t)((TRX_CTRL_2 & (uint8_t)~TRX_OQPSK_DATA_RATE_MASK) | _BV(RX_SAFE_MODE)
                           | TRX_PSDU_RATE);
    if (cfg->promiscuous) {
        XAH_CTRL_1 |= _BV(AACK_PROM_MODE);
    } else {
        XAH_CTRL_1 &= (uint8_t)~_BV(AACK_PROM_MODE);
    }
    IRQ_STATUS = 0xFF;                      /* write 1 clears */
    IRQ_MASK = _BV(RX_START_EN) | _BV(AMI_EN) | _BV(RX_END_EN) | _BV(TX_END_EN);
    frame_open = false;
    rx_pending = false;
    rx_held = false;
    tx_pending = false;
    tx_done = false;
    if (!trx_goto(CMD_PLL_ON, PLL_ON)) {
        return false;
    }
    return trx_rx_aack_on();
}

bool trx_rx_aack_on(void)
{
    uint8_t st = trx_state();
    if (st == RX_AACK_ON || st == BUSY_RX_AACK_STATE) {
        /* There already, or receiving in it: a PLL_ON now would hold the
         * caller until the frame and its ACK are over (datasheet 9.4.2.2)
         * and leave the radio in PLL_ON, deaf (the transmitter's 1 ms tick
         * re-armed RX_AACK during a rebooted rim's announcement and lost
         * it: test_rim_reboot, the cut at T-1 ms). */
        return true;
    }
    if (st != PLL_ON && !trx_goto(CMD_PLL_ON, PLL_ON)) {
        return false;
    }
    return trx_goto(CMD_RX_AACK_ON, RX_AACK_ON);
}

bool trx_tx_aret_on(uint8_t frame_retries, uint8_t csma_retries)
{
    uint8_t st = trx_state();
    for (uint16_t i = 0; st == BUSY_RX_AACK_STATE && !frame_open && i < TRX_STATE_POLLS_MAX; i++) {
        st = trx_state();       /* the automatic ACK is on its way (<= 0.55 ms) */
    }
    /* A frame coming in (its RX_START seen, no RX_END yet): ours goes first.
     * PLL_ON would wait for that frame and its ACK (datasheet 9.4.2.2, State
     * Control); FORCE_PLL_ON cancels the reception. */
    uint8_t to_pll = (st == BUSY_RX_AACK_STATE && frame_open) ? CMD_FORCE_PLL_ON : CMD_PLL_ON;
    if (st != PLL_ON && !trx_goto(to_pll, PLL_ON)) {
        return false;
    }
    XAH_CTRL_0 = (uint8_t)((frame_retries << MAX_FRAME_RETRIES_SHIFT)
                           | (uint8_t)((csma_retries & 0x07u) << MAX_CSMA_RETRIES_SHIFT));
    return trx_goto(CMD_TX_ARET_ON, TX_ARET_ON);
}

static void rx_copy(uint8_t *psdu, uint8_t *len, bool *crc_ok)
{
    uint8_t n = TST_RX_LENGTH;
    if (n > TRX_MAX_PSDU) {
        n = TRX_MAX_PSDU;
    }
    *crc_ok = (PHY_RSSI & _BV(RX_CRC_VALID)) != 0;
    /* the frame buffer is plain memory to the CPU ("single cycle read/write",
     * ATmega128RFA1 datasheet 9.3.1.2): memcpy, not a volatile loop (the
     * rim's first step after RX_END, issue 16) */
    memcpy(psdu, (const void *)TRX_FB, n);
    *len = n;
}

void trx_tx_start(const uint8_t *psdu, uint8_t len)
{
    volatile uint8_t *fb = TRX_FB;
    uint8_t sreg = SREG;
    cli();
    if (rx_pending && !rx_held) {
        rx_copy(held_psdu, &held_len, &held_crc_ok);
        rx_pending = false;
        rx_held = true;
    }
    SREG = sreg;
    fb[0] = len;                            /* PHR */
    for (uint8_t i = 0; i < len; i++) {
        fb[1u + i] = psdu[i];
    }
    tx_done = false;
    tx_pending = true;
    TRX_STATE = CMD_TX_START;
}

bool trx_tx_done(uint8_t *trac)
{
    if (!tx_done) {
        return false;
    }
    tx_done = false;
    *trac = tx_trac;
    return true;
}

bool trx_take_rx(uint8_t *psdu, uint8_t *len, bool *crc_ok)
{
    if (rx_held) {              /* the older frame: moved out by a TX load */
        memcpy(psdu, held_psdu, held_len);
        *len = held_len;
        *crc_ok = held_crc_ok;
        rx_held = false;
        return true;
    }
    if (!rx_pending) {
        return false;
    }
    rx_copy(psdu, len, crc_ok);
    rx_pending = false;
    return true;
}

void trx_set_channel(uint8_t channel)
{
    PHY_CC_CCA = (uint8_t)((PHY_CC_CCA & (uint8_t)~CHANNEL_MASK) | (channel & CHANNEL_MASK));
}

/* The CCA mode-1 threshold RSSI_BASE_VAL + 2 x CCA_ED_THRES [dBm] in PHY_RSSI
 * units (RSSI = (P - RSSI_BASE_VAL) / 3 + 1, datasheet 8266 9.12.10). */
#define RSSI_MASK               0x1Fu
#define CCA_ED_THRES_MASK       0x0Fu
#define RSSI_DB_PER_STEP        3u

/* rssi >= ceil(thres_db / 3) + 1  <=>  3 * (rssi - 1) >= thres_db: one MUL
 * instead of the library's 16-bit division (~190 cycles) in every tick's jam
 * sample (issue 13 point 10: an idle radio chip's tick). */
bool trx_energy_busy(void)
{
    uint8_t thres_db = (uint8_t)(2u * (CCA_THRES & CCA_ED_THRES_MASK));
    if (trx_state() != RX_AACK_ON) {
        return false;
    }
    uint8_t rssi = PHY_RSSI & RSSI_MASK;
    return rssi != 0u && (uint8_t)(RSSI_DB_PER_STEP * (uint8_t)(rssi - 1u)) >= thres_db;
}

static void count_filtered(void)
{
    volatile uint16_t *c = frame_ami ? &filt_fcs : &filt_addr;
    if (*c != TRX_FILTERED_SATURATED) {
        (*c)++;
    }
    frame_open = false;
}

void trx_filtered_poll(void)
{
    uint8_t sreg = SREG;
    cli();
    /* The frame is over (back in RX_AACK_ON) and no RX_END is pending:
     * the hardware dropped it. */
    if (frame_open && trx_state() == RX_AACK_ON
        && !(IRQ_STATUS & (_BV(RX_END) | _BV(RX_START)))) {
        count_filtered();
    }
    SREG = sreg;
}

void trx_filtered_get(struct trx_filtered *out)
{
    uint8_t sreg = SREG;
    cli();
    out->addr = filt_addr;
    out->fcs = filt_fcs;
    SREG = sreg;
}

ISR(TRX24_RX_START_vect)
{
    /* A frame still open with no RX_END pending ended filtered. */
    if (frame_open && !(IRQ_STATUS & _BV(RX_END))) {
        count_filtered();
    }
    /* Only receptions in RX_AACK (not an ACK awaited in TX_ARET). */
    frame_open = trx_state() == BUSY_RX_AACK;
    frame_ami = false;
}

ISR(TRX24_XAH_AMI_vect)
{
    frame_ami = true;
}

ISR(TRX24_RX_END_vect)
{
    frame_open = false;
    rx_pending = true;
    event_post_from_isr(EVENT_TRX_RX);
}

ISR(TRX24_TX_END_vect)
{
    /* In RX_AACK_ON this also follows an automatic ACK: ignore those. */
    if (tx_pending) {
        tx_pending = false;
        tx_trac = (uint8_t)(TRX_STATE >> TRAC_SHIFT);
        tx_done = true;
        event_post_from_isr(EVENT_TRX_TX);
    }
}

#endif /* __AVR_ATmega128RFA1__ */
