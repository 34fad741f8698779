/*
 * rim/main.c - ATmega128RFA1 rim receiver (one image for all four wheels).
 *
 * Wheel from the PG1:PG0 straps, short address 0x0010 + wheel. Listens in
 * RX_AACK_ON; every frame goes through rim_logic (length, FCS, format,
 * level, PAN, address, source, CCM* MIC-64, counter floor and ceiling); an
 * authentic trigger for this wheel opens the valve at once (PB5), before
 * anything is printed or sent. Then it confirms with a status frame in its
 * slot after the burst. Pressures (ADC0 tyre, ADC1 chamber) are sampled every
 * ADC_PERIOD_MS and reported in a status frame when the transmitter polls,
 * with the reject classes and the frames the radio's filter dropped (trx.h).
 * The rim never transmits unasked except to confirm a trigger: a rim that
 * is transmitting cannot hear a trigger, and only the transmitter knows when
 * one may come. The MCU idles between events; the radio stays in RX_AACK_ON.
 */
#include <stdbool.h>
#include <stdint.h>

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>

#include "adc.h"
#include "aes.h"
#include "board.h"
#include "build_id.h"
#include "eeprom_counter.h"
#include "idle.h"
#include "radio_proto.h"
#include "rim_logic.h"
#include "tick.h"
#include "jam_watch.h"
#include "trx.h"
#include "uart.h"
#include "valve.h"
#include "vehicle_cfg.h"

#define HEARTBEAT_PERIOD_MS     100u
#define STRAP_SETTLE_US         10u
#define RADIO_RETRY_MS          1000u
#define ADC_PERIOD_MS           100u
#define REPORT_PERIOD_MS        1000u
#define REJECT_LINES_PER_REPORT 8u      /* UART lines per reject, then only the summary */
/* Replies to stale polls (a replayed poll is authentic): at most one per
 * this interval, so replaying polls cannot keep a rim on air. */
#define STALE_REPLY_GAP_MS      50u
/* Confirmation slot after a burst (radio_proto.h): the copies' rest at
 * RADIO_BURST_COPY_PERIOD_US each (an upper bound of the real period: the
 * slot never begins during a copy), rounded up to the ms, the guard for our
 * 1 ms tick, then wheel w in slot w. */
#define BURST_COPY_PERIOD_US    RADIO_BURST_COPY_PERIOD_US
#define CONFIRM_SLOT_MS         RADIO_CONFIRM_SLOT_MS
#define CONFIRM_GUARD_MS        RADIO_CONFIRM_GUARD_MS
#define TX_CTR_BLOCK            256ul
#define TX_CTR_LOW_WATER        128ul
/* The own counter's share of a boot mark (rim_logic.h): status frames this
 * boot may send before its reservation lands (< TX_CTR_BLOCK, so that the
 * reservation covers them). */
#define OWN_BOOT_WINDOW         16ul
/* The boot announcement: a status frame (reason BOOT, its floor) as soon
 * as the boot window is open, so that the transmitter continues above the
 * floor at once, whatever its poll schedule; CSMA-CA and the ACK, again
 * after BOOT_ANNOUNCE_RETRY_MS when it got no ACK. */
#define BOOT_ANNOUNCE_TRIES     5u
#define BOOT_ANNOUNCE_RETRY_MS  10u
/* ... and after BOOT_ANNOUNCE_BUSY_RETRY_MS when CSMA-CA found the channel
 * busy (TRAC CHANNEL_ACCESS_FAILURE, datasheet 9.4.2.5): someone is on air,
 * most likely the transmitter's burst (8 copies, ~6.5 ms when not sealed
 * ahead), whose trigger this rim cannot take before the transmitter has its
 * floor; the next slot's worth later the air is free again (test_rim_reboot,
 * the cut at T-3 ms: with the 10 ms retry FL opened 28.7 ms after its boot). */
#define BOOT_ANNOUNCE_BUSY_RETRY_MS 2u
/* A notice's CSMA-CA gives up after one busy CCA more (macMaxCSMABackoffs
 * 1: <= 2.24 + 4.8 ms of backoff): with 4, each busy CCA raising BE up to 5,
 * an announcement that began during a burst kept FL in BUSY_TX_ARET, deaf,
 * for 16.5 ms (test_rim_reboot, the cut at T-3 ms); the notice's own retry
 * (BOOT_ANNOUNCE_BUSY_RETRY_MS) listens in between. */
#define NOTICE_CSMA_RETRIES     1u
#define TRAC_CHANNEL_ACCESS_FAILURE_CODE 3u
/* The four rims' announcements after a common power-up, one slot each: the
 * status frame (0.56 ms) + its ACK (0.35 ms) + a CSMA-CA backoff (<= 2.24 ms)
 * do not fit the 2 ms confirmation slot (test_boot: with 2 ms FL and FR
 * collided and FL was awake 10.2 % of the time, the bound is 10 %). */
#define BOOT_ANNOUNCE_SLOT_MS   3u
#define TRAC_SUCCESS_CODE       0u
#define US_PER_MS               1000u

enum wheel { WHEEL_FL = 0, WHEEL_FR = 1, WHEEL_RL = 2, WHEEL_RR = 3 };

static const char *const wheel_names[] = {
    [WHEEL_FL] = "FL", [WHEEL_FR] = "FR", [WHEEL_RL] = "RL", [WHEEL_RR] = "RR",
};

static struct vehicle_cfg cfg;
static bool cfg_ok;
static bool radio_ok;
static uint8_t wheel;
static uint8_t self_ext[RADIO_EXT_ADDR_BYTES];
static struct rim_logic logic;
static struct ectr own_ctr;         /* counter of this rim's status frames */
static uint32_t own_next;
static uint32_t own_boot_top;       /* own counters this boot's mark covers: < this */
static uint8_t announce_tries;      /* boot announcements left */
static bool announce_tx;            /* the announcement is on air */
static bool acked_status_tx;        /* a status frame with an ACK request is on air */
static uint32_t announce_at_ms;
static uint8_t mac_seq;
static bool fired;
static uint8_t fired_event;
static bool latched;                /* the EEPROM latch holds an accepted trigger (valve.h) */
static bool confirm_pending;
static uint8_t confirm_reason;      /* CONFIRM, or REJECT for a stale copy of a burst */
static uint32_t confirm_at_ms;
static uint8_t reply_reason = RADIO_STATUS_BOOT;  /* of the next poll reply */
static uint32_t last_stale_reply_ms;
static bool stale_replied;
static bool tx_busy;
static uint16_t tyre_mbar = PRESSURE_FAULT;
static uint16_t chamber_mbar = PRESSURE_FAULT;
static uint8_t reject_lines;
/* Jamming (radio_proto.h RADIO_JAM_*): where the transmitter will look for us. */
static struct radio_jam jam;
static bool counters_quiet;         /* counters_tick(): nothing to do until an input moves */
static uint32_t quiet_own_next;
static uint8_t tuned_ch;

static enum wheel wheel_from_straps(void)
{
    RIM_STRAP_DDR &= (uint8_t)~(_BV(RIM_STRAP_BIT0) | _BV(RIM_STRAP_BIT1));
    RIM_STRAP_PORT |= _BV(RIM_STRAP_BIT0) | _BV(RIM_STRAP_BIT1);
    _delay_us(STRAP_SETTLE_US);

    uint8_t pins = RIM_STRAP_PIN;
    uint8_t bit0 = (pins >> RIM_STRAP_BIT0) & 1u;
    uint8_t bit1 = (pins >> RIM_STRAP_BIT1) & 1u;
    return (enum wheel)((bit1 << 1) | bit0);
}

static void debug_pins_init(void)
{
    BOARD_DEBUG_PORT &= (uint8_t)~_BV(BOARD_HEARTBEAT_BIT);
    BOARD_DEBUG_DDR |= _BV(BOARD_HEARTBEAT_BIT);
}

static void radio_bring_up(void)
{
    struct trx_cfg t = { .channel = cfg.channel, .pan = vcfg_pan(&cfg),
                         .short_addr = (uint16_t)(RADIO_RIM_SHORT_BASE + wheel) };
    for (uint8_t i = 0; i < RADIO_EXT_ADDR_BYTES; i++) {
        t.ext[i] = self_ext[i];
    }
    radio_ok = trx_init(&t);
    radio_jam_init(&jam, cfg.channel);
    tuned_ch = cfg.channel;
    if (radio_ok) {
        uart_puts("radio ok\n");
    } else {
        uart_puts("radio fault state=0x");
        uart_put_hex8(trx_state());
        uart_putc('\n');
    }
}

static uint8_t valve_byte(void)
{
    uint8_t v = (uint8_t)valve_state() & RADIO_VALVE_STATE_MASK;
    if (fired) {
        v |= RADIO_FLAG_FIRED;
    }
    if (!logic.rx.counter_valid) {
        v |= RADIO_FLAG_CTR_FAULT;
    }
    if (tyre_mbar == PRESSURE_FAULT || chamber_mbar == PRESSURE_FAULT) {
        v |= RADIO_FLAG_SENSOR_FAULT;
    }
    if (valve_is_burst_disc()) {
        v |= RADIO_FLAG_BURST_DISC;
    }
    return v;
}

static uint32_t own_ceiling(void)
{
    uint32_t top = rim_logic_window_open(&logic) ? own_boot_top : 0u;
    return own_ctr.committed > top ? own_ctr.committed : top;
}

/* A poll reply goes out at once, without CSMA-CA and without ACK: the
 * transmitter has left the air to this rim and the next poll is the retry.
 * A confirmation uses CSMA-CA, the ACK and the retries. A notice (boot
 * announcement, stale trigger) uses a short CSMA-CA (NOTICE_CSMA_RETRIES) and
 * asks for the ACK but makes a single attempt: it is repeated at its own pace, and a rim that transmits
 * cannot hear a trigger (with an unreachable transmitter, 4 attempts of
 * ~2.5 ms each kept the rim deaf half of the time). */
enum status_how { STATUS_POLL_REPLY, STATUS_CONFIRM, STATUS_NOTICE };

static bool send_status(uint8_t reason, uint8_t how)
{
    bool poll_reply = how == STATUS_POLL_REPLY;
    uint8_t psdu[F154_MAX_PSDU_BYTES];
    uint8_t payload[RADIO_STATUS_BYTES];

    if (!radio_ok || !cfg_ok || tx_busy || own_next >= own_ceiling()) {
        return false;               /* own counter not reserved yet: never reuse a nonce */
    }
    struct trx_filtered filt;
    trx_filtered_get(&filt);
    struct radio_status s = {
        .wheel = wheel, .reason = reason, .valve = valve_byte(), .event = fired_event,
        .tyre_mbar = tyre_mbar, .chamber_mbar = chamber_mbar, .rx_floor = logic.rx.highest,
        .rej_mic = rim_logic_rej_class(&logic, RIM_REJ_CLASS_MIC),
        .rej_replay = rim_logic_rej_class(&logic, RIM_REJ_CLASS_REPLAY),
        .rej_addr = rim_logic_rej_class(&logic, RIM_REJ_CLASS_ADDR),
        .rej_format = rim_logic_rej_class(&logic, RIM_REJ_CLASS_FORMAT),
        .last_reject = logic.last_reject,
        .filt_addr = filt.addr, .filt_fcs = filt.fcs,
    };
    struct f154_tx h = { .ack_request = !poll_reply, .seq = mac_seq++, .pan = vcfg_pan(&cfg),
                         .dst = RADIO_TX_SHORT_ADDR,
                         .src = (uint16_t)(RADIO_RIM_SHORT_BASE + wheel),
                         .sec_level = RADIO_SEC_LEVEL, .frame_counter = own_next };
    uint8_t n = radio_seal(psdu, &h, payload, radio_status_encode(payload, &s), self_ext);
    bool on = poll_reply ? trx_tx_aret_on(TRX_RETRIES_NONE, TRX_CSMA_OFF)
            : how == STATUS_CONFIRM ? trx_tx_aret_on(TRX_FRAME_RETRIES, TRX_CSMA_RETRIES)
            : trx_tx_aret_on(TRX_RETRIES_NONE, NOTICE_CSMA_RETRIES);
    if (n == 0u || !on) {
        (void)trx_rx_aack_on();
        return false;
    }
    own_next++;
    trx_tx_start(psdu, n);
    tx_busy = true;
    acked_status_tx = !poll_reply;
    return true;
}

static void schedule_confirm(const struct radio_trigger *t, uint8_t reason)
{
    uint32_t delay_ms = CONFIRM_GUARD_MS;
    if (t->copies) {
        uint32_t rest_us = (uint32_t)(t->copies - 1u - t->copy_index) * BURST_COPY_PERIOD_US;
        delay_ms += (rest_us + US_PER_MS - 1u) / US_PER_MS + (uint32_t)wheel * CONFIRM_SLOT_MS;
    }
    if (!confirm_pending) {
        confirm_pending = true;
        confirm_reason = reason;
        confirm_at_ms = tick_now_ms() + delay_ms;
    } else if (reason == RADIO_STATUS_CONFIRM) {
        confirm_reason = reason;    /* a fresh copy after a stale one: confirm */
    }
}

/* At most one stale-frame answer per STALE_REPLY_GAP_MS (a replayed frame is
 * authentic, and must not keep a rim on air). */
static bool stale_reply_allowed(void)
{
    uint32_t now = tick_now_ms();
    if (stale_replied && !tick_reached(now, last_stale_reply_ms + STALE_REPLY_GAP_MS)) {
        return false;
    }
    stale_replied = true;
    last_stale_reply_ms = now;
    return true;
}

static void on_frame(const uint8_t *psdu, uint8_t len, bool crc_ok)
{
    struct radio_trigger t;
    enum radio_verdict v;
    enum rim_action a = rim_logic_frame(&logic, psdu, len, crc_ok, &t, &v);


    if (a == RIM_POLLED) {
        if (send_status(reply_reason, STATUS_POLL_REPLY)) {
            if (reply_reason == RADIO_STATUS_BOOT) {
                announce_tries = 0;     /* the transmitter has our floor */
            }
            reply_reason = RADIO_STATUS_PERIODIC;
        }
        return;
    }
    if (a == RIM_POLLED_STALE) {
        if (stale_reply_allowed()) {
            (void)send_status(RADIO_STATUS_REJECT, STATUS_POLL_REPLY);
        }
    }
    if (a == RIM_FIRE) {
        bool first = valve_open();  /* the valve edge: before anything else */
        if (!latched) {
            valve_latch_set(t.event);   /* kept open across a power cut from here on */
            latched = true;
        }
        fired = true;
        fired_event = t.event;      /* confirm the latest event, valve already open or not */
        schedule_confirm(&t, RADIO_STATUS_CONFIRM);
        if (first) {
            uart_puts("fire event=");
            uart_put_u32(t.event);
            uart_puts(" ctr=");
            uart_put_u32(logic.rx.highest);
            uart_puts(" copy=");
            uart_put_u32(t.copy_index);
            uart_putc('/');
            uart_put_u32(t.copies);
            uart_putc('\n');
        }
        return;
    }
    if (a == RIM_DISARM) {
        valve_close();
        valve_latch_clear();
        latched = false;
        fired = false;
        uart_puts("disarm\n");
        return;
    }
    if (v == RV_OK || v == RV_OVERHEARD) {
        return;                     /* authentic for other wheels; sibling traffic */
    }
    if (a == RIM_REJECTED_STALE) {
        reply_reason = RADIO_STATUS_REJECT;     /* the next poll reply says so */
        /* A stale trigger for this wheel (this rim rebooted, its floor is
         * ahead of the transmitter): say so now, with the floor, so the
         * transmitter's next attempt passes it. A unicast at once (the
         * transmitter listens for the confirmation), a burst copy in this
         * wheel's confirmation slot. */
        if ((t.wheel_mask & (1u << wheel)) && stale_reply_allowed()) {
            if (t.copies == RADIO_COPY_UNICAST) {
                (void)send_status(RADIO_STATUS_REJECT, STATUS_NOTICE);
            } else {
                schedule_confirm(&t, RADIO_STATUS_REJECT);
            }
        }
    }
    if (reject_lines < REJECT_LINES_PER_REPORT) {
        reject_lines++;
        uart_puts("reject v=");
        uart_put_u32(v);
        uart_puts(" len=");
        uart_put_u32(len);
        uart_putc('\n');
    }
}

/* One sample of the primary per tick (when idle); the move to the second
 * channel when it is jammed, and back for a new look after the hold. */
static void jam_tick(uint32_t now)
{
    if (!radio_ok || tx_busy) {
        return;
    }
    (void)jam_watch_sample(&jam, tuned_ch, now);
    uint8_t want = radio_jam_channel(&jam);
    if (want != tuned_ch && trx_state() == RX_AACK_ON) {
        trx_set_channel(want);
        tuned_ch = want;
    }
}

static void report_line(void)
{
    uart_puts("status tyre=");
    uart_put_u32(tyre_mbar);
    uart_puts(" chamber=");
    uart_put_u32(chamber_mbar);
    uart_puts(" valve=");
    uart_put_u32(valve_state());
    uart_puts(" floor=");
    uart_put_u32(logic.rx.highest);
    uart_puts(" rej=");
    for (uint8_t c = RIM_REJ_CLASS_MIC; c <= RIM_REJ_CLASS_FORMAT; c++) {
        uart_put_u32(rim_logic_rej_class(&logic, c));
        uart_putc(c == RIM_REJ_CLASS_FORMAT ? ' ' : '/');
    }
    struct trx_filtered filt;
    trx_filtered_get(&filt);
    uart_puts("filt=");
    uart_put_u32(filt.addr);
    uart_putc('/');
    uart_put_u32(filt.fcs);
    uart_putc('\n');
}

static void config_load(void)
{
    cfg_ok = vcfg_load(&cfg);
    valve_init(cfg_ok && cfg.valve_kind == VCFG_VALVE_BURST_DISC);
    uint8_t ev;
    if (valve_latch_load(&ev)) {
        /* An authentic trigger was accepted before this reset: open again. */
        (void)valve_open();
        latched = true;
        fired = true;
        fired_event = ev;
        uart_puts("valve latched event=");
        uart_put_u32(ev);
        uart_puts(": driven again\n");
    }
    if (!cfg_ok) {
        uart_puts("cfg invalid: radio off\n");
        return;
    }
    radio_node_ext_addr(cfg.eui_base, (uint8_t)(RADIO_RIM_NODE_BASE + wheel), self_ext);
    rim_logic_init(&logic, &cfg, wheel, vcfg_ctr_a_addr());
    if (ectr_load(&own_ctr, vcfg_ctr_b_addr()) == ECTR_CORRUPT) {
        own_ctr.committed = 0;      /* status frames off; triggers unaffected */
    }
    /* Everything below the ceiling, and the windows of the boot marks
     * found, may have been used before the reset; 0 is never accepted (the
     * transmitter needs counter > highest = 0). */
    own_next = (own_ctr.committed ? own_ctr.committed : 1u)
               + (uint32_t)logic.boot_marks * OWN_BOOT_WINDOW;
    if (own_ctr.valid) {
        own_boot_top = own_next + OWN_BOOT_WINDOW;
        logic.own_covered = false;
    } else {
        own_boot_top = 0u;          /* corrupt store: status frames off */
        logic.own_covered = true;
    }
    announce_tries = BOOT_ANNOUNCE_TRIES;
    /* in the wheel's slot: four rims powered up together do not collide */
    announce_at_ms = tick_now_ms() + (uint32_t)wheel * BOOT_ANNOUNCE_SLOT_MS;
    uart_puts("cfg ok short=0x00");
    uart_put_hex8((uint8_t)(RADIO_RIM_SHORT_BASE + wheel));
    uart_puts(valve_is_burst_disc() ? " valve=burst-disc" : " valve=solenoid");
    uart_puts(" floor=");
    uart_put_u32(logic.rx.highest);
    uart_puts(logic.load == ECTR_CORRUPT ? " counter=corrupt\n" : "\n");
}

static uint8_t rx_psdu[TRX_MAX_PSDU];   /* serve_rx's (main loop only, never re-entered) */
static uint8_t rx_len;
static bool rx_crc_ok;

/* The frame serve_rx() took and those behind it; apart so that the two or
 * three calls per tick that find nothing cost one trx_take_rx() call, not
 * this function's saved registers (~50 cycles each on an idle rim). */
static void __attribute__((noinline)) serve_rx_taken(void)
{
    do {
        on_frame(rx_psdu, rx_len, rx_crc_ok);
    } while (trx_take_rx(rx_psdu, &rx_len, &rx_crc_ok));
    counters_quiet = false;         /* the floor's inputs may have moved */
    valve_poll(tick_now_ms());
}

/* The received frames, now. Also between the tick's jobs: a trigger copy
 * whose RX_END came during the tick waits for one job, not for all of them
 * (~30 us in one run in 8 of test_latency, issue 16). valve_poll right after:
 * a valve a frame opened arms its pull-in in the millisecond of its edge
 * (valve.c counts VALVE_PULL_IN_MS + 1 tick from the tick it is armed in),
 * wherever the frame came relative to the tick (with the 1000 kb/s PSDU the
 * edge moved, and an arming one tick late made the pull-in 31.6 ms:
 * test_valve_drive). */
static inline void serve_rx(void)
{
    if (trx_take_rx(rx_psdu, &rx_len, &rx_crc_ok)) {
        serve_rx_taken();
    }
}

/* The replay floor's reservation and boot mark (rim_logic_poll) and the own
 * counter's reservation, once a tick while they have work. A pass that begins
 * and ends with no EEPROM write or boot-mark step in flight
 * (rim_logic_eeprom_idle, own_ctr.writing) and leaves own_covered as it was
 * changed nothing, so the next pass would do the same: they rest until a
 * frame (serve_rx: the floor's counters) or a status frame (own_next) moves
 * their inputs. Each write in flight is still polled every tick (EEPROM
 * completion is read from EECR, not assumed). An idle rim's tick spent
 * ~310 cycles here (issue 13 point 10). */
static void counters_tick(void)
{
    if (counters_quiet && own_next == quiet_own_next) {
        return;
    }
    bool settled = rim_logic_eeprom_idle(&logic) && !own_ctr.writing;
    bool covered = logic.own_covered;
    uint32_t next = own_next;
    rim_logic_poll(&logic);
    if (rim_logic_eeprom_idle(&logic)) {
        (void)ectr_poll(&own_ctr);
        (void)ectr_keep_ahead(&own_ctr, own_next, TX_CTR_LOW_WATER, TX_CTR_BLOCK);
    }
    if (!logic.own_covered && !own_ctr.writing && own_ctr.committed >= own_boot_top) {
        logic.own_covered = true;   /* the marks may go */
    }
    counters_quiet = settled && covered == logic.own_covered
                     && rim_logic_eeprom_idle(&logic) && !own_ctr.writing;
    quiet_own_next = next;
}

int main(void)
{
    valve_init(false);              /* closed first thing; kind set below */
    debug_pins_init();
    wheel = (uint8_t)wheel_from_straps();
    uart_init();
    tick_init();
    sei();

    uart_puts("rim ");
    uart_puts(wheel_names[wheel]);
    uart_puts(" " BOARD_MCU_NAME " build " BUILD_ID "\n");

    config_load();
    adc_init();
    if (cfg_ok) {
        radio_bring_up();
    }

    uint32_t now = tick_now_ms();
    uint32_t next_heartbeat_ms = now + HEARTBEAT_PERIOD_MS;
    uint32_t next_radio_retry_ms = now + RADIO_RETRY_MS;
    uint32_t next_adc_ms = now + ADC_PERIOD_MS;
    uint32_t next_report_ms = now + REPORT_PERIOD_MS;

    for (;;) {
        uint8_t ev = idle_wait_events();

        if (ev & EVENT_TRX_RX) {
            serve_rx();
        }
        if (ev & EVENT_TRX_TX) {
            uint8_t trac;
            if (trx_tx_done(&trac)) {
                tx_busy = false;
                (void)trx_rx_aack_on();
                if (announce_tx) {
                    announce_tx = false;
                    if (trac != TRAC_SUCCESS_CODE) {
                        announce_at_ms = tick_now_ms()
                                       + (trac == TRAC_CHANNEL_ACCESS_FAILURE_CODE
                                          ? BOOT_ANNOUNCE_BUSY_RETRY_MS : BOOT_ANNOUNCE_RETRY_MS);
                    }
                }
                if (acked_status_tx && trac == TRAC_SUCCESS_CODE) {
                    /* the transmitter has our floor (every status frame
                     * carries it: a REJECT notice after a boot is its
                     * announcement, and a second one would keep our radio
                     * deaf through its CSMA-CA when the unicast comes) */
                    announce_tries = 0;
                }
                acked_status_tx = false;
            }
        }
        if (ev & EVENT_TICK) {
            now = tick_now_ms();
            /* first: the heartbeat's jitter is tested (test_boot.py) */
            if (tick_reached(now, next_heartbeat_ms)) {
                next_heartbeat_ms += HEARTBEAT_PERIOD_MS;
                BOARD_DEBUG_PIN = _BV(BOARD_HEARTBEAT_BIT);
            }
            valve_poll(now);
            if (radio_ok) {
                trx_filtered_poll();
            }
            jam_tick(now);
            serve_rx();     /* a trigger that came during the tick: before its other jobs */
            /* The EEPROM's users by urgency: the valve latch, the replay
             * floor and its boot mark (the rim is deaf to new counters until the mark lands after a
             * boot), then the rim's own counter. */
            (void)valve_latch_poll();
            if (cfg_ok) {
                counters_tick();
                if (announce_tries && !announce_tx && !tx_busy && !confirm_pending
                    && rim_logic_window_open(&logic) && tick_reached(now, announce_at_ms)
                    && send_status(RADIO_STATUS_BOOT, STATUS_NOTICE)) {
                    announce_tries--;
                    announce_tx = true;
                }
            }
            serve_rx();
            if (confirm_pending && tick_reached(now, confirm_at_ms)
                && send_status(confirm_reason, confirm_reason == RADIO_STATUS_CONFIRM
                                               ? STATUS_CONFIRM : STATUS_NOTICE)) {
                confirm_pending = false;
            }
            if (tick_reached(now, next_adc_ms)) {
                next_adc_ms += ADC_PERIOD_MS;
                if (adc_scan_done()) {
                    tyre_mbar = adc_code_to_mbar(adc_code(ADC_CH_TYRE));
                    chamber_mbar = adc_code_to_mbar(adc_code(ADC_CH_CHAMBER));
                }
                adc_start_scan();
            }
            if (tick_reached(now, next_report_ms)) {
                serve_rx();
                next_report_ms += REPORT_PERIOD_MS;
                reject_lines = 0;
                report_line();
            }
            if (cfg_ok && !radio_ok && tick_reached(now, next_radio_retry_ms)) {
                next_radio_retry_ms = now + RADIO_RETRY_MS;
                radio_bring_up();
            }
        }
    }
}
