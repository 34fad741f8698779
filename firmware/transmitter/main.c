/*
 * transmitter/main.c - ATmega128RFA1 transmitter: SPI commands from the
 * gateway in, secured 802.15.4 triggers to the four rims out, delivery and
 * rim status back over SPI (docs/radio_protocol.md).
 *
 * The transmitter owns the air: the rims speak only when polled (one rim
 * every POLL_PERIOD_MS, reply at once without CSMA) or to confirm a trigger,
 * so a trigger never finds a rim deaf because it is transmitting. A PREPARE
 * (the gateway's first inevitable frame) stops the polls and seals the
 * burst ahead; the TRIGGER that follows only loads and starts it. A TRIGGER
 * while a poll's reply is due waits for the reply (at most POLL_REPLY_MS).
 *
 * Delivery scheme for a TRIGGER(event, mask):
 *   1. burst: TX_BURST_COPIES broadcast copies back to back, no CSMA, no
 *      ACK (TX_ARET_ON with MAX_CSMA_RETRIES = 7, no retries), each with a
 *      fresh frame counter and its copy index; a copy is ~1.1 ms on air;
 *   2. confirm: RX_AACK_ON; each rim answers with an authenticated status
 *      frame (reason CONFIRM) in its own slot after the burst;
 *   3. unicast: every rim not confirmed gets a unicast trigger with the
 *      hardware's ACK and retries (3 retries, CSMA-CA), then a confirmation
 *      wait that grows with the attempts; round robin until all confirmed
 *      or the decision window closes (the gateway's CLOSE, or
 *      DLV_WINDOW_MAX_MS without one). A rim that does not confirm its
 *      first unicast may have rebooted with its replay floor ahead of our
 *      counter (a stale frame gets a REJECT notice with the floor once the
 *      rim can speak; before that nothing): the counter then jumps past
 *      any floor such a rim can hold (RADIO_RX_RESERVE_BLOCK above the
 *      counter at the TRIGGER; docs/radio_protocol.md 4).
 * The radio idles in RX_AACK_ON (PLL locked): TX_ARET_ON is 2 us away.
 */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include <avr/interrupt.h>
#include <avr/io.h>

#include "aes.h"
#include "board.h"
#include "build_id.h"
#include "eeprom_counter.h"
#include "idle.h"
#include "radio_proto.h"
#include "spi_slave.h"
#include "tick.h"
#include "trigger_link.h"
#include "jam_watch.h"
#include "trx.h"
#include "trx24_id.h"
#include "uart.h"
#include "vehicle_cfg.h"

#define HEARTBEAT_PERIOD_MS     100u
#define SPI_REPORT_EVERY_FRAMES 100u
#define RADIO_RETRY_MS          1000u
#define RIMS_PUBLISH_MS         100u
#define RIM_AGE_UNIT_MS         100u
#define BOOT_TELL_MS            50u     /* the boot time's line: the ring has drained, clear of the first poll */

/* Legacy link-check frame (gateway/main.c). */
#define SPI_FRAME_BYTES         4u
#define SPI_FRAME_START_BYTE    0xA5u
#define SPI_FRAME_END_BYTE      0x5Au
#define SPI_COMPLEMENT_MASK     0xFFu

/* Delivery (see the header comment and docs/radio_protocol.md). */
#define TX_BURST_COPIES         RADIO_BURST_COPIES
#define TX_BURST_SEALED_AHEAD   RADIO_BURST_SEALED_AHEAD
/* A wheel's confirmation slot (radio_proto.h) is over this long after its
 * nominal end as the transmitter counts it from the last copy's TX_END: the
 * rim's rounding of the copies' rest up to the ms (1 ms), the copy period's
 * bound above the real one (5 x 0.1 ms), its CSMA-CA backoff (<= 7 x 320 us
 * = 2.24 ms) and our own tick (1 ms): 4.7 ms, of which the slot's 1 ms tick
 * jitter is already in RADIO_CONFIRM_SLOT_MS (test_latency, run 35 with a
 * margin of 2 ms: the last rim's confirmation came 10.3 ms after the burst,
 * into the unicast meant for it). The unicast phase begins when all four
 * slots are over, 13 ms after the burst (the fixed confirmation window was
 * 20 ms). A confirmation later than that costs one harmless unicast (the
 * rim's trigger path is idempotent: the valve is open, the latch set, it
 * confirms again). */
#define CONFIRM_SLOT_MARGIN_MS  4u
#define UNICAST_CONFIRM_MS      5u
#define UNICAST_TOLD_RETRY_MS   2u      /* a told rim's unicast got no ACK: again after this */
#define UNICAST_BACKOFF_STEP_MS 1u      /* + per attempt to that rim ... */
#define UNICAST_BACKOFF_MAX_MS  8u      /* ... up to this: ~80 attempts per rim in a 1 s window */
/* The gateway closes the window (TL_CMD_CLOSE); without it (a gateway
 * reset) the transmitter stops on its own after this. */
#define DLV_WINDOW_MAX_MS       1000u
#define UNICAST_OTHER_CHANNEL_EVERY 3u
#define RESYNC_AFTER_TRIES      3u      /* unconfirmed unicasts before the floor is assumed */
/* < RIM_RX_LOW_WATER (2048), so a transmitter reset stays inside every
 * rim's ceiling; polls use ~8 counters a second: one reservation (one
 * EEPROM record) every ~2 minutes of operation. */
#define TX_CTR_BLOCK            1024ul
#define TX_CTR_LOW_WATER        128ul
#define TRAC_SUCCESS_CODE       0u
#define TIME_UNIT_US            4u      /* Timer3 clk/64 */
/* Polls: one rim every 125 ms, each rim every 500 ms. The reply is due
 * ~3 ms after the poll starts (poll 1.0 ms on air, the rim's check and seal
 * ~1 ms, status 1.66 ms); POLL_REPLY_MS adds the 1 ms tick and a margin. */
#define POLL_PERIOD_MS          125u
#define POLL_FIRST_MS           100u    /* after boot: the rims' counter reservation first */
#define POLL_REPLY_MS           6u
/* A PREPARE holds the air this long for its TRIGGER (several sensor
 * periods), then the sealed burst is dropped and the polls go on. */
#define PREPARE_HOLD_MS         100u
#define POLL_REPORT_EVERY       40u     /* "polls sent= answered=" every 5 s */

uint32_t spi_rx_frames;
uint32_t spi_rx_bad_frames;
uint32_t spi_rx_bytes;
uint32_t link_frames;
uint32_t link_bad_frames;
uint16_t trigger_repeats;           /* TRIGGERs taken as repeats (trigger_is_repeat) */
static bool repeat_told;            /* the console has this delivery's first repeat */

static struct vehicle_cfg cfg;
static bool cfg_ok;
static bool radio_ok;
static uint8_t self_ext[RADIO_EXT_ADDR_BYTES];
static struct ectr tx_ctr;
static uint32_t next_counter;
static uint8_t mac_seq;
static uint16_t tx_unreserved;      /* frames sent before the reservation landed */

/* Per-rim view from status frames. */
struct rim_view {
    struct radio_status st;
    bool seen;
    uint32_t last_ms;
    uint32_t highest;               /* their counter: RAM-only replay check */
    uint8_t rim_ext[RADIO_EXT_ADDR_BYTES];
};
/* .noinit (see spi_slave.c: start-up time); cleared in main(). */
static struct rim_view rims[RADIO_WHEELS] __attribute__((section(".noinit")));

/* Delivery state. */
static struct tl_delivery dlv;
static bool dlv_dirty;
static uint16_t dlv_t0;             /* Timer3 at the command's SS edge */
static uint32_t dlv_start_ms;
static uint32_t dlv_deadline_ms;
static uint8_t burst_index;
static uint32_t burst_end_ms;       /* the last copy's TX_END: the slots count from it */
static uint8_t dlv_due_now;         /* wheels whose unicast is due whatever their slot */
static bool dlv_in_slots;           /* after the burst, before the first unicast */
static uint8_t unicast_wheel;
static uint8_t unicast_tries[TL_WHEELS];
static uint32_t dlv_first_ctr;      /* next_counter at the TRIGGER */
static uint8_t dlv_jumped;          /* wheels whose floor was assumed past any reboot's */
static bool dlv_close;              /* the gateway closed the window */
/* Two counter lanes (docs/radio_protocol.md 4): a rim that rebooted has its
 * floor up to a reservation block above our counter; frames for it take
 * counters above its floor from an upper lane, so that the others never see
 * a counter beyond their ceilings; the normal lane skips the upper one's
 * range when it gets there, and the lanes merge. */
static uint32_t rim_floor[RADIO_WHEELS];    /* the highest floor each rim told us */
static uint32_t hi_lo;              /* the upper lane in use: [hi_lo, hi_next), none if 0 */
static uint32_t hi_next;

/* Jamming (radio_proto.h RADIO_JAM_*): the channel the rims are believed to
 * listen on, and the one the radio is tuned to (a unicast retry may go to
 * the other one, and its confirmation wait stays there). */
static struct radio_jam jam;
static uint8_t tuned_ch;
static bool tx_busy;
static bool go_pending;             /* a TRIGGER waits for a poll's reply */

/* Polls. */
static bool poll_active;            /* a poll is on air or its reply is due */
static bool poll_tx;                /* the poll frame itself is on air */
static uint8_t poll_wheel = RADIO_WHEELS - 1u;  /* the rim the current/last poll went to */
static uint32_t poll_until_ms;
static uint32_t next_poll_ms;
static uint32_t polls_sent;
static uint32_t polls_answered;

/* The burst sealed ahead by a PREPARE (counters already taken). */
static bool prep_valid;
static uint8_t prep_event;
static uint32_t prep_first_ctr;     /* the lowest counter of the sealed copies */
static uint8_t prep_mask;
static uint32_t prep_until_ms;
static uint8_t prep_len[TX_BURST_COPIES];
/* .noinit: read only where prep_len says sealed; not cleared by the C
 * start-up (762 bytes: the transmitter's boot, see rims[] above). */
static uint8_t prep_psdu[TX_BURST_COPIES][F154_MAX_PSDU_BYTES] __attribute__((section(".noinit")));

static void debug_pins_init(void)
{
    BOARD_DEBUG_PORT &= (uint8_t)~(_BV(BOARD_HEARTBEAT_BIT) | _BV(TX_DEBUG_FRAME_END_BIT));
    BOARD_DEBUG_DDR |= _BV(BOARD_HEARTBEAT_BIT) | _BV(TX_DEBUG_FRAME_END_BIT);
}

static void print_banner(void)
{
    struct trx24_id id;

    trx24_read_id(&id);
    uart_puts("transmitter " BOARD_MCU_NAME " build " BUILD_ID " radio part=0x");
    uart_put_hex8(id.part_num);
    uart_puts(" version=0x");
    uart_put_hex8(id.version_num);
    uart_puts(" man=0x");
    uart_put_hex8(id.man_id_1);
    uart_put_hex8(id.man_id_0);
    uart_putc('\n');
}

static uint16_t elapsed_units(uint16_t t0)
{
    uint16_t d = (uint16_t)(spi_slave_now() - t0);
    return d == TL_TIME_NONE ? (uint16_t)(TL_TIME_NONE - 1u) : d;
}

/* ---- radio ------------------------------------------------------------------ */

static void radio_bring_up(void)
{
    struct trx_cfg t = { .channel = cfg.channel, .pan = vcfg_pan(&cfg),
                         .short_addr = RADIO_TX_SHORT_ADDR };
    for (uint8_t i = 0; i < RADIO_EXT_ADDR_BYTES; i++) {
        t.ext[i] = self_ext[i];
    }
    radio_ok = trx_init(&t);
    radio_jam_init(&jam, cfg.channel);
    tuned_ch = cfg.channel;
    uart_puts(radio_ok ? "radio ok ch=" : "radio fault state=0x");
    if (radio_ok) {
        uart_put_u32(cfg.channel);
    } else {
        uart_put_hex8(trx_state());
    }
    uart_putc('\n');
}

static void tune(uint8_t ch)
{
    if (ch != tuned_ch) {
        trx_set_channel(ch);
        tuned_ch = ch;
    }
}

/* The rims of mask whose floor lies at or above the normal lane. */
static uint8_t upper_rims(uint8_t mask)
{
    uint8_t up = 0;
    for (uint8_t w = 0; w < RADIO_WHEELS; w++) {
        if ((mask & (1u << w)) && rim_floor[w] >= next_counter) {
            up |= (uint8_t)(1u << w);
        }
    }
    return up;
}

/* A fresh counter above the floor of every rim in mask. */
static uint32_t take_counter(uint8_t mask)
{
    uint32_t need = 0;
    for (uint8_t w = 0; w < RADIO_WHEELS; w++) {
        if ((mask & (1u << w)) && rim_floor[w] >= need) {
            need = rim_floor[w] + 1u;
        }
    }
    uint32_t c;
    if (next_counter >= need) {
        c = next_counter++;
        if (hi_next && next_counter >= hi_lo) {
            next_counter = hi_next;         /* past the upper lane's range: merged */
            hi_lo = 0;
            hi_next = 0;
        }
    } else {
        if (!hi_next) {
            hi_lo = need;
            hi_next = need;
        } else if (hi_next < need) {
            hi_next = need;                 /* the gap stays unused */
        }
        c = hi_next++;
    }
    if (c >= tx_ctr.committed) {
        tx_unreserved++;            /* availability first; see radio_protocol.md */
    }
    return c;
}

/* The highest counter taken so far (what the reservation must cover). */
static uint32_t counter_top(void)
{
    return hi_next > next_counter ? hi_next : next_counter;
}

static uint8_t seal_trigger(uint8_t *psdu, uint16_t dst, bool unicast, uint8_t event,
                            uint8_t mask, uint8_t copy_index, uint8_t ctr_mask)
{
    uint8_t payload[RADIO_TRIGGER_BYTES];
    struct radio_trigger t = {
        .event = event, .wheel_mask = mask,
        .copies = unicast ? RADIO_COPY_UNICAST : TX_BURST_COPIES, .copy_index = unicast ? 0u : copy_index,
    };
    struct f154_tx h = { .ack_request = unicast, .seq = mac_seq++, .pan = vcfg_pan(&cfg),
                         .dst = dst, .src = RADIO_TX_SHORT_ADDR, .sec_level = RADIO_SEC_LEVEL,
                         .frame_counter = take_counter(ctr_mask) };
    return radio_seal(psdu, &h, payload, radio_trigger_encode(payload, &t), self_ext);
}

/* The counters of a burst's copies: every copy for all of mask, unless some
 * of its rims need the upper lane: then the odd copies are theirs and the
 * even ones the others' (the others' first copy keeps its time; each side
 * has half the burst). */
static uint8_t copy_ctr_mask(uint8_t mask, uint8_t copy_index)
{
    uint8_t up = upper_rims(mask);
    if (up == 0u || up == mask) {
        return mask;
    }
    return (copy_index & 1u) ? up : (uint8_t)(mask & (uint8_t)~up);
}

/* Copy i of the burst for event/mask into its buffer, with its own counters;
 * its length (0: no seal, the counter store refused). */
static uint8_t seal_copy(uint8_t i, uint8_t event, uint8_t mask)
{
    prep_len[i] = seal_trigger(prep_psdu[i], F154_BROADCAST_ADDR, false, event, mask, i,
                               copy_ctr_mask(mask, i));
    return prep_len[i];
}

/* Seal the first `copies` frames of the burst now, so that the TRIGGER only
 * loads them (PREPARE: TX_BURST_SEALED_AHEAD; a TRIGGER waiting for a poll's
 * reply: the first); the others are sealed while the one before is on air. */
static void prepare(uint8_t event, uint8_t mask, uint8_t copies)
{
    uint32_t now = tick_now_ms();
    if (prep_valid && prep_event == event && prep_mask == mask) {
        prep_until_ms = now + PREPARE_HOLD_MS;  /* the same event: keep it */
        return;
    }
    prep_valid = false;
    if (!radio_ok || !cfg_ok || mask == 0u || (mask & (uint8_t)~TL_WHEEL_MASK_ALL)) {
        return;
    }
    prep_first_ctr = next_counter;
    for (uint8_t i = 0; i < TX_BURST_COPIES; i++) {
        prep_len[i] = 0;
    }
    for (uint8_t i = 0; i < copies && i < TX_BURST_COPIES; i++) {
        if (seal_copy(i, event, mask) == 0u) {
            return;
        }
    }
    prep_event = event;
    prep_mask = mask;
    prep_until_ms = now + PREPARE_HOLD_MS;
    prep_valid = true;
}

/* A burst not sealed ahead (no PREPARE, or a TRIGGER that waited for a
 * poll's reply): the next copy is sealed while this one is on air (0.42 ms
 * of the seal's ~0.6 ms), so that the burst is not 6 x (air + seal) long:
 * the rims' slots, and a rebooting rim's announcement, come after it. */
static void seal_next_copy(uint8_t mask)
{
    uint8_t i = (uint8_t)(burst_index + 1u);
    bool ours = prep_valid && prep_event == dlv.event && prep_mask == mask;
    if (i >= TX_BURST_COPIES || (ours && prep_len[i] != 0u)) {
        return;
    }
    if (!ours) {
        for (uint8_t k = 0; k < TX_BURST_COPIES; k++) {
            prep_len[k] = 0;
        }
        prep_event = dlv.event;
        prep_mask = mask;
        prep_first_ctr = next_counter;
        prep_until_ms = tick_now_ms() + PREPARE_HOLD_MS;
        prep_valid = true;
    }
    (void)seal_copy(i, dlv.event, mask);
}

/* The copies a PREPARE left unsealed (TX_BURST_SEALED_AHEAD of TX_BURST_COPIES),
 * one a tick while the TRIGGER is awaited: a seal holds the main loop ~0.6 ms,
 * one a tick leaves the SPI slave served in between, and the TRIGGER (a sensor
 * period after the PREPARE, ~8.8 ms in test_latency's sample) finds all eight
 * ready: copies 7 and 8 then follow at the sealed-ahead period (0.47 ms)
 * instead of one seal each after copy 6 (0.72 and 0.96 ms). A TRIGGER before
 * that seals the rest during the burst (seal_next_copy). */
static void prep_seal_tick(void)
{
    if (!prep_valid || dlv.state == TL_DLV_BURST) {
        return;
    }
    for (uint8_t i = 0; i < TX_BURST_COPIES; i++) {
        if (prep_len[i] == 0u) {
            if (seal_copy(i, prep_event, prep_mask) == 0u) {
                prep_valid = false;     /* no seal (counter store): the TRIGGER seals its own */
                uart_puts("prepare: copy ");
                uart_put_u32((uint32_t)i + 1u);
                uart_puts(" not sealed (counter store), dropped: the TRIGGER seals its own\n");
            }
            return;
        }
    }
}

/* Seal (or take the prepared copy) and start one trigger frame. */
static bool send_trigger(uint16_t dst, bool unicast)
{
    uint8_t fresh[F154_MAX_PSDU_BYTES];
    uint8_t mask = (uint8_t)(dlv.requested & (uint8_t)~dlv.confirmed);
    const uint8_t *psdu = fresh;
    uint8_t n;
    if (!unicast && prep_valid && prep_event == dlv.event && prep_mask == mask
        && burst_index < TX_BURST_COPIES && prep_len[burst_index] != 0u) {
        psdu = prep_psdu[burst_index];
        n = prep_len[burst_index];
    } else {
        n = seal_trigger(fresh, dst, unicast, dlv.event, mask, burst_index,
                         unicast ? (uint8_t)(1u << (dst - RADIO_RIM_SHORT_BASE))
                                 : copy_ctr_mask(mask, burst_index));
    }
    if (n == 0u) {
        return false;
    }
    /* The hardware's retries only for a rim that told its floor since the
     * trigger (it listens): one not heard may be booting and cannot ACK, and
     * three retries with their CSMA-CA backoffs keep our radio deaf for up to
     * ~12 ms, to its boot announcement too (test_rim_reboot: the cut at T-1 ms;
     * the 50 ms cut, whose announcement met the retries of the second unicast:
     * FL 19 ms after its power returned); the round robin repeats it after
     * unicast_wait_ms. */
    uint8_t retries = unicast && (dlv_due_now & (uint8_t)(1u << (dst - RADIO_RIM_SHORT_BASE)))
                    ? TRX_FRAME_RETRIES : TRX_RETRIES_NONE;
    if (!(unicast ? trx_tx_aret_on(retries, TRX_CSMA_RETRIES)
                  : trx_tx_aret_on(TRX_RETRIES_NONE, TRX_CSMA_OFF))) {
        return false;
    }
    trx_tx_start(psdu, n);
    tx_busy = true;
    if (dlv.t_first_tx == TL_TIME_NONE) {
        dlv.t_first_tx = elapsed_units(dlv_t0);
    }
    if (!unicast) {
        seal_next_copy(mask);
    }
    return true;
}

/* A delivery holds the air and the channel: its copies, the rims'
 * confirmations, its unicasts. */
static bool delivery_under_way(void)
{
    return dlv.state == TL_DLV_BURST || dlv.state == TL_DLV_CONFIRM || dlv.state == TL_DLV_UNICAST;
}

/* The end of wheel w's confirmation slot after the burst (radio_proto.h). */
static uint32_t confirm_slot_end_ms(uint8_t w)
{
    return burst_end_ms + RADIO_CONFIRM_GUARD_MS + (uint32_t)(w + 1u) * RADIO_CONFIRM_SLOT_MS
           + CONFIRM_SLOT_MARGIN_MS;
}

/* Wheel w may get its unicast: it is due now (it told its floor: REJECT,
 * BOOT; or no copy went out), or all four slots are over. Not before: a
 * unicast inside the slots keeps our radio in TX_ARET_ON through its CSMA-CA
 * and retries, deaf to the confirmations, whose retries keep the channel
 * busy in turn, and a rim that is booting (deaf until its announcement)
 * finds the channel busy for its announcement (test_rim_reboot: the cuts
 * at T-3 and T+0 ms, FL 16-60 ms instead of 8.5-12 ms when the unicast
 * went as soon as the other rims had confirmed). */
static bool unicast_due(uint8_t w, uint32_t now)
{
    return (dlv_due_now & (1u << w)) || tick_reached(now, confirm_slot_end_ms(TL_WHEELS - 1u));
}

static void dlv_set_state(uint8_t s)
{
    dlv.state = s;
    dlv_dirty = true;
}

/* The burst is over (sent, or not startable): the rims' slots begin. */
static void confirm_after_burst(void)
{
    prep_valid = false;             /* the prepared copies are used */
    (void)trx_rx_aack_on();
    dlv_set_state(TL_DLV_CONFIRM);
    burst_end_ms = tick_now_ms();
    dlv_deadline_ms = burst_end_ms; /* dlv_next_unicast waits for the slots' end */
    dlv_in_slots = true;
}

static void dlv_finish_if_done(void)
{
    if ((dlv.confirmed & dlv.requested) == dlv.requested) {
        dlv_set_state(TL_DLV_DONE);
        uart_puts("delivery done event=");
        uart_put_u32(dlv.event);
        uart_puts(" frames=");
        uart_put_u32(dlv.frames);
        uart_putc('\n');
    }
}

static void burst_start(void)
{
    go_pending = false;
    if (!send_trigger(F154_BROADCAST_ADDR, false)) {
        confirm_after_burst();
        /* no copy went out: no rim has a slot to wait for */
        burst_end_ms -= confirm_slot_end_ms(TL_WHEELS - 1u) - burst_end_ms;
    }
}

static void dlv_start(uint8_t seq, uint8_t event, uint8_t mask, uint16_t t0)
{
    dlv.cmd_seq = seq;
    dlv_dirty = true;
    if (mask == 0u || (mask & (uint8_t)~TL_WHEEL_MASK_ALL)) {
        dlv.cmd_status = TL_ST_BAD_ARG;
        return;
    }
    if (!radio_ok || !cfg_ok) {
        dlv.cmd_status = TL_ST_NOT_READY;
        return;
    }
    dlv.cmd_status = TL_ST_ACCEPTED;
    dlv.event = event;
    dlv.requested = mask;
    dlv.confirmed = 0;
    dlv.acked = 0;
    dlv.frames = 0;
    dlv.t_first_tx = TL_TIME_NONE;
    for (uint8_t w = 0; w < TL_WHEELS; w++) {
        dlv.t_confirm[w] = TL_TIME_NONE;
    }
    dlv_t0 = t0;
    dlv_start_ms = tick_now_ms();
    burst_index = 0;
    unicast_wheel = 0;
    dlv_due_now = 0;
    dlv_set_state(TL_DLV_BURST);
    if (poll_active) {
        /* The polled rim is about to answer: seal the burst while it does. */
        prepare(event, mask, 1u);
        go_pending = true;
    } else {
        burst_start();
    }
    /* after the first copy has started: its time counts. The counter now
     * bounds every counter a rim saw before the TRIGGER (the resync jump). */
    dlv_first_ctr = counter_top();
    for (uint8_t w = 0; w < TL_WHEELS; w++) {
        unicast_tries[w] = 0;
    }
    dlv_jumped = 0;
    dlv_close = false;
}

/* The next unconfirmed rim whose unicast is due, round robin; with none
 * due yet, the wait for the next slot's end. */
static void dlv_next_unicast(uint32_t now)
{
    uint8_t waiting = (uint8_t)(dlv.requested & (uint8_t)~dlv.confirmed);
    for (uint8_t k = 0; k < TL_WHEELS; k++) {
        uint8_t w = (uint8_t)((unicast_wheel + k) % TL_WHEELS);
        uint8_t bit = (uint8_t)(1u << w);
        if ((waiting & bit) && unicast_due(w, now)) {
            unicast_wheel = (uint8_t)((w + 1u) % TL_WHEELS);
            dlv_set_state(TL_DLV_UNICAST);
            if (unicast_tries[w] != UINT8_MAX) {
                unicast_tries[w]++;
            }
            if (unicast_tries[w] > RESYNC_AFTER_TRIES && !(dlv_jumped & bit)) {
                /* Tried again and again without a confirmation and without
                 * its floor: it may have rebooted with a floor up to one
                 * reservation block above the counters it had seen
                 * (<= dlv_first_ctr) and its announcement got lost. Its
                 * frames come from above that from now on (the upper lane:
                 * the other rims never see them); a rim that was only out
                 * of reach loses one reservation write (~32 ms) by it. */
                uint32_t past = dlv_first_ctr + RADIO_RX_RESERVE_BLOCK;
                if (rim_floor[w] < past) {
                    rim_floor[w] = past;
                }
                dlv_jumped |= bit;
                uart_puts("resync wheel=");
                uart_put_u32(w);
                uart_puts(" floor>=");
                uart_put_u32(rim_floor[w]);
                uart_putc('\n');
            }
            /* Every third attempt to a rim on the other channel: it may
             * judge the primary differently (its jam detection is its own). */
            uint8_t ch = radio_jam_channel(&jam);
            if (dlv_due_now & bit) {
                ch = tuned_ch;      /* it has been heard here; due until it ACKs */
            } else if (unicast_tries[w] % UNICAST_OTHER_CHANNEL_EVERY == 0u) {
                ch = ch == jam.primary ? radio_alt_channel(jam.primary) : jam.primary;
            }
            tune(ch);
            if (send_trigger((uint16_t)(RADIO_RIM_SHORT_BASE + w), true)) {
                dlv_in_slots = false;
                return;
            }
            break;
        }
    }
    (void)trx_rx_aack_on();
    dlv_set_state(TL_DLV_CONFIRM);
    dlv_deadline_ms = now + UNICAST_CONFIRM_MS;
    if (!tick_reached(now, confirm_slot_end_ms(TL_WHEELS - 1u))) {
        dlv_deadline_ms = confirm_slot_end_ms(TL_WHEELS - 1u);  /* the slots' end */
    }
}

/* The wait for a unicast's confirmation: longer with every attempt to that
 * rim (an unreachable rim does not take the air from the others). */
static uint32_t unicast_wait_ms(void)
{
    uint8_t w = (uint8_t)((unicast_wheel + TL_WHEELS - 1u) % TL_WHEELS);
    uint32_t extra = (uint32_t)unicast_tries[w] * UNICAST_BACKOFF_STEP_MS;
    return UNICAST_CONFIRM_MS + (extra > UNICAST_BACKOFF_MAX_MS ? UNICAST_BACKOFF_MAX_MS : extra);
}

/* The poll exchange is over (reply, or its time is up): a waiting trigger goes. */
static void poll_done(void)
{
    poll_active = false;
    if (go_pending) {
        burst_start();
    }
}

static void send_poll(uint32_t now)
{
    uint8_t psdu[F154_MAX_PSDU_BYTES];
    uint8_t payload[RADIO_POLL_BYTES];
    uint16_t dst = (uint16_t)(RADIO_RIM_SHORT_BASE + poll_wheel);
    struct f154_tx h = { .ack_request = false, .seq = mac_seq++, .pan = vcfg_pan(&cfg),
                         .dst = dst, .src = RADIO_TX_SHORT_ADDR, .sec_level = RADIO_SEC_LEVEL,
                         .frame_counter = take_counter((uint8_t)(1u << poll_wheel)) };
    uint8_t n = radio_seal(psdu, &h, payload, radio_poll_encode(payload, poll_wheel), self_ext);
    if (n == 0u || !trx_tx_aret_on(TRX_RETRIES_NONE, TRX_CSMA_OFF)) {
        (void)trx_rx_aack_on();
        return;
    }
    trx_tx_start(psdu, n);
    tx_busy = true;
    poll_tx = true;
    poll_active = true;
    poll_until_ms = now + POLL_REPLY_MS;
    polls_sent++;
    if (polls_sent % POLL_REPORT_EVERY == 0u) {
        uart_puts("polls sent=");
        uart_put_u32(polls_sent);
        uart_puts(" answered=");
        uart_put_u32(polls_answered);   /* the last poll's reply is still due */
        uart_putc('\n');
    }
}

/* One jam-detection sample per tick on the primary, the channel change when
 * the verdict changes, and a new burst on the second channel when the
 * primary turns out jammed during a delivery that is not complete. */
static void jam_tick(uint32_t now)
{
    bool delivering = delivery_under_way();
    if (!radio_ok || !cfg_ok || tx_busy) {
        return;
    }
    bool changed = jam_watch_sample(&jam, tuned_ch, now);
    if (delivering) {
        if (changed && jam.on_alt && dlv.state == TL_DLV_CONFIRM
            && (dlv.confirmed & dlv.requested) != dlv.requested) {
            /* The burst went into a jammed primary: again, where the rims
             * have gone (fresh counters; the sealed copies are used). */
            prep_valid = false;
            burst_index = 0;
            dlv_set_state(TL_DLV_BURST);
            tune(radio_alt_channel(jam.primary));
            burst_start();
        }
        return;                     /* the delivery picks its channels */
    }
    if (trx_state() == RX_AACK_ON || trx_state() == PLL_ON) {
        tune(radio_jam_channel(&jam));
    }
}

/* The frame counter's reservation, once a tick: a write in flight is polled
 * (its completion read from EECR), and ectr_keep_ahead() decides again only
 * when one of its inputs moved (the counter in use, the committed value, a
 * write that began or ended); with none moved it would return false again.
 * An idle transmitter's tick spent ~125 cycles here (issue 13 point 10). */
static void counter_tick(void)
{
    static bool kept;               /* keep_ahead said false at kept_top, kept_committed */
    static uint32_t kept_top;
    static uint32_t kept_committed;
    if (tx_ctr.writing) {
        kept = false;
        (void)ectr_poll(&tx_ctr);
    }
    if (tx_ctr.writing) {
        return;                     /* ectr_keep_ahead() waits for it too */
    }
    uint32_t top = counter_top();
    if (kept && top == kept_top && tx_ctr.committed == kept_committed) {
        return;
    }
    kept = !ectr_keep_ahead(&tx_ctr, top, TX_CTR_LOW_WATER, TX_CTR_BLOCK);
    kept_top = top;
    kept_committed = tx_ctr.committed;
}

/* Idle air: poll the next rim, unless a trigger may come (PREPARE) or is on. */
static void poll_tick(uint32_t now)
{
    if (poll_active && tick_reached(now, poll_until_ms)) {
        if (poll_tx) {
            /* The poll (1 ms on air) never reported its TX_END: do not let a
             * waiting trigger hang on it. */
            poll_tx = false;
            tx_busy = false;
            (void)trx_rx_aack_on();
        }
        poll_done();                /* no answer: the next round asks again */
    }
    if (prep_valid && tick_reached(now, prep_until_ms) && dlv.state != TL_DLV_BURST) {
        prep_valid = false;         /* no trigger came: its counters stay unused */
    }
    bool delivering = delivery_under_way();
    if (poll_active || tx_busy || delivering || prep_valid || !radio_ok || !cfg_ok) {
        return;
    }
    if (!tick_reached(now, next_poll_ms)) {
        return;
    }
    next_poll_ms = now + POLL_PERIOD_MS;
    poll_wheel = (uint8_t)((poll_wheel + 1u) % RADIO_WHEELS);
    send_poll(now);
}

static void on_tx_end(uint8_t trac)
{
    tx_busy = false;
    if (poll_tx) {
        poll_tx = false;
        (void)trx_rx_aack_on();     /* the reply comes within ~2 ms; a trigger waits for it */
        return;
    }
    dlv.frames++;
    dlv_dirty = true;
    if (dlv.state == TL_DLV_BURST) {
        if (++burst_index < TX_BURST_COPIES && send_trigger(F154_BROADCAST_ADDR, false)) {
            return;
        }
        confirm_after_burst();
        return;
    }
    if (dlv.state == TL_DLV_UNICAST) {
        if (trac == TRAC_SUCCESS_CODE) {
            uint8_t w = (uint8_t)((unicast_wheel + TL_WHEELS - 1u) % TL_WHEELS);
            dlv.acked |= (uint8_t)(1u << w);
            /* Told rims stay due until a unicast reaches them (test_rim_reboot,
             * the cut at T-1 ms: the told unicast collided with a sibling's
             * confirmation and the next waited for the slots' end, 21.6 ms). */
            dlv_due_now &= (uint8_t)~(1u << w);
        }
        (void)trx_rx_aack_on();
        dlv_set_state(TL_DLV_CONFIRM);
        uint8_t last = (uint8_t)((unicast_wheel + TL_WHEELS - 1u) % TL_WHEELS);
        /* a told rim listens: without its ACK no confirmation is coming,
         * the next try need not wait for one */
        dlv_deadline_ms = tick_now_ms()
                        + ((dlv_due_now & (1u << last)) ? UNICAST_TOLD_RETRY_MS : unicast_wait_ms());
        return;
    }
    (void)trx_rx_aack_on();
}

static void dlv_tick(uint32_t now)
{
    if (dlv.state != TL_DLV_CONFIRM && dlv.state != TL_DLV_UNICAST) {
        return;
    }
    if (dlv_close || tick_reached(now, dlv_start_ms + DLV_WINDOW_MAX_MS)) {
        if (!tx_busy) {
            (void)trx_rx_aack_on();
            dlv_set_state(TL_DLV_GAVE_UP);
            uart_puts("delivery gave up event=");
            uart_put_u32(dlv.event);
            uart_puts(" confirmed=0x");
            uart_put_hex8(dlv.confirmed);
            uart_putc('\n');
        }
        return;
    }
    if (dlv.state == TL_DLV_CONFIRM && !tx_busy && tick_reached(now, dlv_deadline_ms)) {
        dlv_next_unicast(now);
    }
}

/* The end of a frame from the polled rim to us frees the air: checked on
 * the header alone, so that a waiting burst need not wait for the MIC check
 * (a forged header can only start the burst early, over the real reply:
 * its first copy is then lost and the later ones arrive). */
static bool reply_from_polled(const uint8_t *psdu, uint8_t len)
{
    struct f154_frame f;
    return poll_active && !poll_tx
        && f154_parse(psdu, len, true, RADIO_SEC_LEVEL, &f) == F154_OK
        && f.dst == RADIO_TX_SHORT_ADDR && f.src == RADIO_RIM_SHORT_BASE + poll_wheel;
}

/* A status frame from a rim: source address tells the wheel. */
static void on_rx(const uint8_t *psdu, uint8_t len, bool crc_ok)
{
    struct f154_frame f;
    if (f154_parse(psdu, len, crc_ok, RADIO_SEC_LEVEL, &f) != F154_OK
        || f.src < RADIO_RIM_SHORT_BASE || f.src >= RADIO_RIM_SHORT_BASE + RADIO_WHEELS) {
        return;
    }
    uint8_t w = (uint8_t)(f.src - RADIO_RIM_SHORT_BASE);
    struct rim_view *r = &rims[w];
    struct radio_rx_ctx ctx = { .pan = vcfg_pan(&cfg), .my_short = RADIO_TX_SHORT_ADDR,
                                .accept_broadcast = false, .peer_short = f.src,
                                .highest = r->highest, .ceiling = RADIO_COUNTER_EXHAUSTED - 1u,
                                .wanted = 0, .counter_valid = true };
    for (uint8_t i = 0; i < RADIO_EXT_ADDR_BYTES; i++) {
        ctx.peer_ext[i] = r->rim_ext[i];
    }
    struct radio_rx rx;
    struct radio_status st;
    if (radio_open(&ctx, psdu, len, crc_ok, &rx) != RV_OK
        || !radio_status_decode(rx.payload, rx.f.payload_len, &st) || st.wheel != w) {
        return;
    }
    r->highest = ctx.highest;
    r->st = st;
    r->seen = true;
    r->last_ms = tick_now_ms();
    /* Stay above each rim's replay floor (it moves ahead at a rim reset): its
     * frames take counters above it (take_counter, the upper lane). */
    if (st.rx_floor > rim_floor[w] && st.rx_floor < RADIO_COUNTER_EXHAUSTED - 1u) {
        rim_floor[w] = st.rx_floor;     /* its frames stay above it (take_counter) */
        if (prep_valid && (prep_mask & (1u << w)) && st.rx_floor >= prep_first_ctr
            && dlv.state != TL_DLV_BURST) {
            prep_valid = false;         /* it might refuse the sealed copies */
        }
    }
    if (poll_active && !poll_tx && w == poll_wheel) {
        polls_answered++;
        poll_done();
    }
    if ((st.reason == RADIO_STATUS_REJECT || st.reason == RADIO_STATUS_BOOT)
        && delivery_under_way()
        && (dlv.requested & (1u << w)) && !(dlv.confirmed & (1u << w))) {
        /* It refused a stale trigger, or has just booted, and told its floor
         * (its frames come from above it now): that rim next, at once (after
         * the burst, if one is on air: the copies after its floor are
         * sealed below it). */
        unicast_wheel = w;
        dlv_due_now |= (uint8_t)(1u << w);
        if (dlv.state == TL_DLV_CONFIRM) {
            dlv_deadline_ms = tick_now_ms();    /* due at once (unicast_due) */
        }
    }
    if (dlv.cmd_status == TL_ST_ACCEPTED && (st.valve & RADIO_FLAG_FIRED)
        && st.event == dlv.event && (dlv.requested & (1u << w))
        && !(dlv.confirmed & (1u << w))) {
        dlv.confirmed |= (uint8_t)(1u << w);
        dlv.t_confirm[w] = elapsed_units(dlv_t0);
        dlv_dirty = true;
        if (dlv.state == TL_DLV_CONFIRM && !dlv_in_slots
            && w == (uint8_t)((unicast_wheel + TL_WHEELS - 1u) % TL_WHEELS)) {
            dlv_deadline_ms = tick_now_ms();    /* its unicast's wait is over */
        }
        dlv_finish_if_done();
    }
}

/* ---- SPI ------------------------------------------------------------------- */

static void publish_delivery(void)
{
    uint8_t payload[TL_DLV_PAYLOAD];
    uint8_t frame[TL_MAX_FRAME];
    uint8_t n = tl_encode(frame, TL_RSP_DLV, dlv.cmd_seq, payload, tl_delivery_encode(payload, &dlv));
    if (spi_slave_publish(SPI_RESP_DLV, frame, n)) {
        dlv_dirty = false;
    }
}

static void publish_rims(void)
{
    static uint8_t pub_seq;
    struct tl_rims out;
    uint8_t payload[TL_RIMS_PAYLOAD];
    uint8_t frame[TL_MAX_FRAME];
    uint32_t now = tick_now_ms();
    for (uint8_t w = 0; w < TL_WHEELS; w++) {
        struct rim_view *r = &rims[w];
        struct tl_rim_status *o = &out.rim[w];
        uint32_t age = (now - r->last_ms) / RIM_AGE_UNIT_MS;
        o->age_100ms = (!r->seen || age >= TL_AGE_NEVER) ? TL_AGE_NEVER : (uint8_t)age;
        o->valve = r->st.valve;
        o->tyre_mbar = r->st.tyre_mbar;
        o->chamber_mbar = r->st.chamber_mbar;
        o->rej_mic = r->st.rej_mic;
        o->rej_replay = r->st.rej_replay;
        o->rej_addr = r->st.rej_addr;
        o->rej_format = r->st.rej_format;
    }
    out.air = (uint8_t)((radio_jam_recent(&jam, now) ? TL_AIR_JAMMED : 0u)
                        | (jam.on_alt ? TL_AIR_ON_ALT : 0u));
    uint8_t n = tl_encode(frame, TL_RSP_RIMS, pub_seq, payload, tl_rims_encode(payload, &out));
    if (spi_slave_publish(SPI_RESP_RIMS, frame, n)) {
        pub_seq++;
    }
}

/* A TRIGGER the gateway repeats (same SEQ, event and wheels) while that
 * delivery runs or is done: already taken. After a reset dlv is idle, so a
 * repeat that reaches a rebooted transmitter starts the delivery afresh. */
static bool trigger_is_repeat(uint8_t seq, uint8_t event, uint8_t mask)
{
    bool running = delivery_under_way() || dlv.state == TL_DLV_DONE;
    return running && dlv.cmd_seq == seq && dlv.event == event && dlv.requested == mask;
}

static bool legacy_frame_ok(const struct spi_slave_frame *f)
{
    uint8_t seq_complement = (uint8_t)(f->data[1] ^ SPI_COMPLEMENT_MASK);
    return f->len == SPI_FRAME_BYTES && f->data[0] == SPI_FRAME_START_BYTE
        && f->data[2] == seq_complement && f->data[3] == SPI_FRAME_END_BYTE;
}

static void spi_frame_handle(const struct spi_slave_frame *f)
{
    if (f->len > 0u && f->data[0] == TL_START) {
        uint8_t cmd, seq, plen;
        uint8_t n = f->len < SPI_SLAVE_FRAME_MAX_BYTES ? f->len : SPI_SLAVE_FRAME_MAX_BYTES;
        link_frames++;
        if (!tl_decode(f->data, n, &cmd, &seq, &plen)) {
            link_bad_frames++;
            if (n > TL_PAYLOAD_OFFSET && f->data[2] == TL_CMD_TRIGGER) {
                dlv.cmd_seq = f->data[3];
                dlv.cmd_status = TL_ST_BAD_FRAME;
                dlv_dirty = true;
            }
            return;
        }
        if (cmd == TL_CMD_PREPARE && plen == TL_TRIGGER_PAYLOAD) {
            if (dlv.state != TL_DLV_BURST) {    /* a burst on air uses the sealed copies */
                prepare(f->data[TL_PAYLOAD_OFFSET], f->data[TL_PAYLOAD_OFFSET + 1u], TX_BURST_SEALED_AHEAD);
            }
            uart_puts("prepare event=");
            uart_put_u32(f->data[TL_PAYLOAD_OFFSET]);
            uart_puts(prep_valid ? " sealed\n" : " refused\n");
            return;
        }
        if (cmd == TL_CMD_TRIGGER && plen == TL_TRIGGER_PAYLOAD) {
            uint8_t event = f->data[TL_PAYLOAD_OFFSET];
            uint8_t mask = f->data[TL_PAYLOAD_OFFSET + 1u];
            if (trigger_is_repeat(seq, event, mask)) {
                /* The gateway repeats a TRIGGER until a report shows it
                 * (gw_link.h): the delivery goes on, no second burst, no
                 * counters burnt; the report shows it taken again (a bad
                 * frame in between may have overwritten the status). */
                dlv.cmd_status = TL_ST_ACCEPTED;
                dlv_dirty = true;
                if (trigger_repeats != UINT16_MAX) {
                    trigger_repeats++;
                }
                if (!repeat_told) {
                    repeat_told = true;     /* once a delivery: a line can wait for room */
                    uart_puts("trigger repeat seq=");
                    uart_put_u32(seq);
                    uart_puts(" taken repeats=");
                    uart_put_u32(trigger_repeats);
                    uart_putc('\n');
                }
                return;
            }
            repeat_told = false;
            dlv_start(seq, event, mask, f->t_end);
            uart_puts("trigger seq=");
            uart_put_u32(seq);
            uart_puts(" event=");
            uart_put_u32(f->data[TL_PAYLOAD_OFFSET]);
            uart_puts(" status=");
            uart_put_u32(dlv.cmd_status);
            uart_putc('\n');
        }
        if (cmd == TL_CMD_CLOSE && plen == TL_CLOSE_PAYLOAD) {
            /* The decision window of that event has closed: a trigger
             * cannot matter any more. */
            if (f->data[TL_PAYLOAD_OFFSET] == dlv.event) {
                dlv_close = true;
            }
            return;
        }
        return;
    }
    spi_rx_frames++;
    spi_rx_bytes += f->len;
    if (!legacy_frame_ok(f)) {
        spi_rx_bad_frames++;
    }
    if (spi_rx_frames % SPI_REPORT_EVERY_FRAMES == 0) {
        uart_puts("spi rx frames=");
        uart_put_u32(spi_rx_frames);
        uart_puts(" bad=");
        uart_put_u32(spi_rx_bad_frames);
        uart_putc('\n');
    }
}

static void config_load(void)
{
    cfg_ok = vcfg_load(&cfg);
    if (!cfg_ok) {
        uart_puts("cfg invalid: radio off\n");
        return;
    }
    radio_node_ext_addr(cfg.eui_base, RADIO_TX_NODE_ID, self_ext);
    for (uint8_t w = 0; w < RADIO_WHEELS; w++) {
        radio_node_ext_addr(cfg.eui_base, (uint8_t)(RADIO_RIM_NODE_BASE + w), rims[w].rim_ext);
    }
    aes128_set_key(cfg.key);
    enum ectr_load l = ectr_load(&tx_ctr, vcfg_ctr_a_addr());
    if (l == ECTR_CORRUPT) {
        cfg_ok = false;             /* counter unknown: never reuse a nonce */
        uart_puts("counter store corrupt: radio off\n");
        return;
    }
    /* Everything below the ceiling may have been used before the reset;
     * 0 is never accepted by a fresh rim (it needs counter > floor = 0). */
    next_counter = tx_ctr.committed ? tx_ctr.committed : 1u;
    (void)ectr_keep_ahead(&tx_ctr, next_counter, TX_CTR_LOW_WATER, TX_CTR_BLOCK);
    uart_puts("cfg ok ch=");
    uart_put_u32(cfg.channel);
    uart_puts(" pan=0x");
    uart_put_hex8(cfg.pan_hi);
    uart_put_hex8(cfg.pan_lo);
    uart_puts(" counter=");
    uart_put_u32(next_counter);
    uart_putc('\n');
}

int main(void)
{
    debug_pins_init();
    uart_init();
    tick_init();
    spi_slave_init();
    sei();

    memset(rims, 0, sizeof rims);
    print_banner();
    config_load();
    if (cfg_ok) {
        radio_bring_up();
    }
    /* From Timer3's start in .init3 (spi_slave_early: a few cycles after the
     * reset vector, before the C start-up) to the radio ready and the main
     * loop about to take the SPI frames that came meanwhile: a TRIGGER among
     * them goes at once. */
    uint16_t boot_units = spi_slave_now();
    dlv.cmd_status = TL_ST_NONE;
    dlv.t_first_tx = TL_TIME_NONE;
    for (uint8_t w = 0; w < TL_WHEELS; w++) {
        dlv.t_confirm[w] = TL_TIME_NONE;
    }
    dlv_dirty = true;

    uint32_t now = tick_now_ms();
    uint32_t next_heartbeat_ms = now + HEARTBEAT_PERIOD_MS;
    uint32_t next_radio_retry_ms = now + RADIO_RETRY_MS;
    uint32_t next_rims_ms = now + RIMS_PUBLISH_MS;
    next_poll_ms = now + POLL_FIRST_MS;
    bool boot_told = false;
    uint32_t boot_tell_ms = now + BOOT_TELL_MS;

    for (;;) {
        uint8_t ev = idle_wait_events();

        if (ev & EVENT_SPI_FRAME) {
            struct spi_slave_frame f;
            while (spi_slave_take_frame(&f)) {
                spi_frame_handle(&f);
            }
        }
        if (ev & EVENT_TRX_TX) {
            uint8_t trac;
            if (trx_tx_done(&trac)) {
                on_tx_end(trac);
            }
        }
        if (ev & EVENT_TRX_RX) {
            uint8_t psdu[TRX_MAX_PSDU];
            uint8_t len;
            bool crc_ok;
            while (trx_take_rx(psdu, &len, &crc_ok)) {
                if (go_pending && reply_from_polled(psdu, len)) {
                    poll_done();    /* the burst first, then the reply's checks */
                }
                on_rx(psdu, len, crc_ok);
            }
        }
        if (ev & EVENT_TICK) {
            now = tick_now_ms();
            /* first: the heartbeat's jitter is tested (test_boot.py) */
            if (tick_reached(now, next_heartbeat_ms)) {
                next_heartbeat_ms += HEARTBEAT_PERIOD_MS;
                BOARD_DEBUG_PIN = _BV(BOARD_HEARTBEAT_BIT);
            }
            if (!boot_told && tick_reached(now, boot_tell_ms)) {
                /* told this late: the boot lines fill the UART ring, and a
                 * line that waits for room in it would hold the first pass
                 * of the loop (a TRIGGER waiting in the SPI slave) */
                boot_told = true;
                uart_puts("ready boot_us=");
                uart_put_u32((uint32_t)boot_units * TIME_UNIT_US);
                uart_putc('\n');
            }
            jam_tick(now);
            dlv_tick(now);
            poll_tick(now);
            prep_seal_tick();
            /* Not while a prepared burst waits for its TRIGGER: nothing new
             * to relay (no polls), and the ~0.1 ms it takes would delay it. */
            if (tick_reached(now, next_rims_ms) && !prep_valid) {
                next_rims_ms += RIMS_PUBLISH_MS;
                publish_rims();
            }
            if (cfg_ok && !radio_ok && tick_reached(now, next_radio_retry_ms)) {
                next_radio_retry_ms = now + RADIO_RETRY_MS;
                radio_bring_up();
            }
            if (cfg_ok) {
                counter_tick();
            }
        }
        if (dlv_dirty) {
            publish_delivery();
        }
    }
}
