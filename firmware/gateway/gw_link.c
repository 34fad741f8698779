/*
 * gw_link.c - trigger, delivery report and link check over SPI (gw_link.h).
 */
#include <avr/io.h>

#include "board.h"
#include "gw_frames.h"
#include "gw_link.h"
#include "radio_proto.h"
#include "spi_master.h"
#include "tick.h"
#include "trigger_link.h"
#include "uart.h"

#define LEGACY_FRAME_BYTES      4u
#define LEGACY_START_BYTE       0xA5u
#define LEGACY_END_BYTE         0x5Au
#define LEGACY_COMPLEMENT       0xFFu   /* the slave answers byte k-1 ^ 0xFF */
#define LINK_REPORT_EVERY       100u    /* "spi frames=" line once per second */

#define TIMER1_CLK_DIV64        (_BV(CS11) | _BV(CS10))     /* 4 us at 16 MHz */
#define US_PER_TIMER1           GW_LINK_US_PER_TIMER
_Static_assert(US_PER_TIMER1 == TL_TIME_UNIT_US, "gw_link: Timer1 unit = report unit");
#define US_PER_LATENCY_UNIT     10u     /* ACK_Latency: 0.01 ms */
#define ACK_LATENCY_NONE        0xFFFFu
#define ACK_LATENCY_MAX_10US    60000u  /* 600 ms, the signal's range */
#define ACK_RETRIES_MAX         15u

static struct trigger_link link;

static uint8_t legacy_seq;
static uint32_t legacy_frames;
/* The once-a-second line's decimal conversions take ~0.27 ms on the
 * AT90CAN128: in the tick before can_app_tick() they delayed that second's
 * cyclic frames (GW_RejectCounters 100.52 ms after the one before,
 * test_gateway_can's 0.5 ms jitter bound), so the line waits for them. */
static bool report_due;
static uint32_t legacy_bad;
static uint8_t fails_in_row;
static uint32_t next_check_ms;

#define REPEAT_UNITS            (GW_TRIGGER_REPEAT_US / US_PER_TIMER1)
#define REFUSED_REPEAT_UNITS    (GW_DLV_POLL_MS * 1000u / US_PER_TIMER1)
#define REPEATS_MAX             UINT8_MAX
#define REPEAT_COUNT_MAX        UINT16_MAX

/* The delivery of the latest trigger. */
static bool dlv_active;
static uint8_t dlv_event;
static uint8_t dlv_seq;             /* SPI SEQ of the TRIGGER frame (its repeats too) */
static bool dlv_taken;              /* the last report shows it accepted */
static bool dlv_echo_ok;            /* the last send was echoed: a read may answer */
static bool dlv_refused;            /* the last report refused it: repeat at the poll pace */
static uint8_t dlv_why;             /* enum gw_repeat_why of the next repeat */
static bool dlv_why_told;           /* this run of repeats is on the console */
static uint16_t dlv_t_sent;         /* Timer1 at the start of the tick of the last send */
static uint8_t dlv_repeats;
static struct gw_repeats repeats;
static uint16_t dlv_t_decision;     /* Timer1 */
static uint16_t dlv_spi_units;      /* decision -> TRIGGER CS high, Timer1 units */
static uint32_t dlv_start_ms;
static uint32_t dlv_next_ms;
static bool dlv_seen;               /* a report of this trigger was read */
static bool ack_sent_empty;         /* the GW_TriggerAck without a report went out */
static bool window_open;            /* CLOSE not sent yet for dlv_event */
static struct tl_delivery dlv_last;

static bool ack_pending;
static struct gw_ack ack;

static struct tl_rims rims;
static bool rims_ok;
static uint32_t next_rims_ms;

static void xfer(const uint8_t *tx, uint8_t *rx, uint8_t len)
{
    BOARD_DEBUG_PORT |= _BV(GW_DEBUG_SPI_ACTIVE_BIT);
    spi_master_transfer(tx, rx, len);
    BOARD_DEBUG_PORT &= (uint8_t)~_BV(GW_DEBUG_SPI_ACTIVE_BIT);
}

void gw_link_init(void)
{
    spi_master_init();
    tl_init(&link, xfer);
    TCCR1A = 0;
    TCCR1B = TIMER1_CLK_DIV64;      /* free-running, wraps every 262 ms */
    next_check_ms = tick_now_ms() + GW_LINK_CHECK_PERIOD_MS;
}

static void link_check(void)
{
    const uint8_t tx[LEGACY_FRAME_BYTES] = {
        LEGACY_START_BYTE, legacy_seq, (uint8_t)(legacy_seq ^ LEGACY_COMPLEMENT), LEGACY_END_BYTE
    };
    uint8_t rx[LEGACY_FRAME_BYTES];
    bool ok = true;

    xfer(tx, rx, LEGACY_FRAME_BYTES);
    /* rx[0] echoes the previous frame's last byte: ignored. */
    for (uint8_t i = 1; i < LEGACY_FRAME_BYTES; i++) {
        uint8_t expected = (uint8_t)(tx[i - 1u] ^ LEGACY_COMPLEMENT);
        if (rx[i] != expected) {
            ok = false;
        }
    }
    legacy_seq++;
    legacy_frames++;
    if (ok) {
        fails_in_row = 0;
    } else {
        legacy_bad++;
        if (fails_in_row < UINT8_MAX) {
            fails_in_row++;
        }
    }
    if (legacy_frames % LINK_REPORT_EVERY == 0u) {
        report_due = true;          /* printed after the tick's CAN frames */
    }
}

void gw_link_report_poll(void)
{
    if (!report_due) {
        return;
    }
    report_due = false;
    uart_puts("spi frames=");
    uart_put_u32(legacy_frames);
    uart_puts(" bad=");
    uart_put_u32(legacy_bad);
    uart_putc('\n');
}

bool gw_link_delivering(void)
{
    return dlv_active;
}

uint16_t gw_link_timer_now(void)
{
    return TCNT1;
}

bool gw_link_up(void)
{
    return fails_in_row < GW_LINK_FAIL_LIMIT;
}

void gw_link_mark_decision(void)
{
    dlv_t_decision = TCNT1;
}

static void send_trigger(void)
{
    dlv_t_sent = TCNT1;
    dlv_seq = tl_send_trigger_echo(&link, dlv_event, TL_WHEEL_MASK_ALL, &dlv_echo_ok);
    dlv_spi_units = (uint16_t)(TCNT1 - dlv_t_decision);     /* the report's times start here */
}

/* The same TRIGGER again (its SEQ too): the transmitter takes it once. */
static void repeat_trigger(uint16_t t_tick)
{
    dlv_echo_ok = tl_repeat_trigger(&link, dlv_seq, dlv_event, TL_WHEEL_MASK_ALL);
    dlv_t_sent = t_tick;
    if (dlv_repeats < REPEATS_MAX) {
        dlv_repeats++;
    }
    if (repeats.by_why[dlv_why] < REPEAT_COUNT_MAX) {
        repeats.by_why[dlv_why]++;
    }
    if (!dlv_why_told) {
        static const char *const whys[GW_REPEAT_WHYS] = { "no-answer", "lost", "refused" };
        dlv_why_told = true;
        uart_puts("trigger repeat event=");
        uart_put_u32(dlv_event);
        uart_puts(" why=");
        uart_puts(whys[dlv_why]);
        uart_puts(" repeats=");
        uart_put_u32(dlv_repeats);
        uart_putc('\n');
    }
}

void gw_link_trigger(uint8_t event)
{
    dlv_event = event;
    send_trigger();
    dlv_active = true;
    window_open = true;
    dlv_taken = false;
    dlv_refused = false;
    dlv_why = GW_REPEAT_NO_ANSWER;
    dlv_why_told = false;
    dlv_repeats = 0;
    dlv_seen = false;
    ack_sent_empty = false;
    dlv_last = (struct tl_delivery){ 0 };
    dlv_start_ms = tick_now_ms();
    dlv_next_ms = dlv_start_ms + GW_DLV_POLL_MS;
}

void gw_link_repeats(struct gw_repeats *out)
{
    *out = repeats;
    out->latest = dlv_repeats;
}

void gw_link_prepare(uint8_t event)
{
    (void)tl_send_prepare(&link, event, TL_WHEEL_MASK_ALL);
}

static void make_ack(const struct tl_delivery *d)
{
    uint32_t last_units = 0;
    bool any = false;

    ack.wheels = 0;
    for (uint8_t w = 0; w < TL_WHEELS; w++) {
        if ((d->confirmed & (1u << w)) != 0u && d->t_confirm[w] != TL_TIME_NONE) {
            ack.wheels |= (uint8_t)(1u << w);
            if (!any || d->t_confirm[w] > last_units) {
                last_units = d->t_confirm[w];
            }
            any = true;
        }
    }
    ack.seq = dlv_event;
    if (any) {
        uint32_t us = (last_units + dlv_spi_units) * US_PER_TIMER1;
        uint32_t l10 = (us + US_PER_LATENCY_UNIT / 2u) / US_PER_LATENCY_UNIT;
        ack.latency_10us = (uint16_t)(l10 > ACK_LATENCY_MAX_10US ? ACK_LATENCY_MAX_10US : l10);
    } else {
        ack.latency_10us = ACK_LATENCY_NONE;
    }
    uint8_t extra = d->frames > GW_TX_BURST_COPIES ? (uint8_t)(d->frames - GW_TX_BURST_COPIES) : 0u;
    ack.retries = extra > ACK_RETRIES_MAX ? ACK_RETRIES_MAX : extra;
    ack.spi_repeats = dlv_repeats;
    ack_pending = true;
}

/* One read of the report: taken or not, and why not (dlv_why). */
static void delivery_read(void)
{
    struct tl_delivery d;

    dlv_refused = false;
    if (!tl_read_delivery(&link, &d)) {
        dlv_why = GW_REPEAT_NO_ANSWER;          /* off, booting, or a torn read */
        dlv_taken = false;
    } else if (d.cmd_seq != dlv_seq || d.event != dlv_event || d.cmd_status == TL_ST_NONE) {
        dlv_why = GW_REPEAT_LOST;               /* another trigger's report, or none since a reset */
        dlv_taken = false;
    } else if (d.cmd_status != TL_ST_ACCEPTED) {
        dlv_why = GW_REPEAT_REFUSED;            /* radio not ready, a bad frame */
        dlv_taken = false;
        dlv_refused = true;
        if (d.cmd_status == TL_ST_BAD_ARG) {
            dlv_active = false;                 /* never with all four wheels: nothing to repeat */
        }
    } else {
        bool first = !dlv_seen;
        bool changed = d.confirmed != dlv_last.confirmed;
        if (!dlv_taken) {
            dlv_why_told = false;               /* the next run of repeats is told again */
        }
        dlv_taken = true;
        dlv_seen = true;
        dlv_last = d;
        if (first || changed) {
            make_ack(&d);
        }
        if (d.state == TL_DLV_DONE || d.state == TL_DLV_GAVE_UP) {
            dlv_active = false;
        }
    }
}

static void delivery_tick(uint32_t now_ms)
{
    uint16_t t_tick = TCNT1;        /* the pace counts from here: a read before a repeat is in it */

    if (dlv_taken) {
        if (!tick_reached(now_ms, dlv_next_ms)) {
            return;
        }
        dlv_next_ms = now_ms + GW_DLV_POLL_MS;
        delivery_read();
        if (dlv_active && !dlv_taken) {
            repeat_trigger(t_tick);             /* it had it and has lost it: at once */
        }
        return;
    }
    uint16_t pace = dlv_refused ? REFUSED_REPEAT_UNITS : REPEAT_UNITS;
    if ((uint16_t)(t_tick - dlv_t_sent) < pace) {
        return;
    }
    if (dlv_echo_ok) {
        delivery_read();
    } else {
        dlv_why = GW_REPEAT_NO_ANSWER;          /* a silent slave cannot answer a read */
    }
    if (dlv_active && !dlv_taken) {
        repeat_trigger(t_tick);
    }
}

static void delivery_follow(uint32_t now_ms)
{
    delivery_tick(now_ms);
    if (!dlv_seen && tick_reached(now_ms, dlv_start_ms + GW_DLV_TIMEOUT_MS) && !ack_sent_empty) {
        ack_sent_empty = true;
        make_ack(&dlv_last);        /* once per trigger: nothing confirmed yet */
    }
}

void gw_link_tick(uint32_t now_ms)
{
    if (tick_reached(now_ms, next_check_ms)) {
        next_check_ms += GW_LINK_CHECK_PERIOD_MS;
        link_check();
    }
    if (window_open && tick_reached(now_ms, dlv_start_ms + GW_DECISION_WINDOW_MS)) {
        window_open = false;
        (void)tl_send_close(&link, dlv_event);  /* the transmitter stops retrying */
        if (dlv_active && !dlv_seen && !ack_sent_empty) {
            make_ack(&dlv_last);
        }
        dlv_active = false;                     /* the trigger cannot matter any more */
    }
    if (dlv_active) {
        delivery_follow(now_ms);
    }
    /* not while a delivery is followed: its polls come first */
    if (!dlv_active && tick_reached(now_ms, next_rims_ms)) {
        next_rims_ms = now_ms + GW_RIMS_POLL_MS;
        struct tl_rims r;
        if (tl_read_rims(&link, &r)) {
            rims = r;
            rims_ok = true;
            gw_frames_set_air_jammed((r.air & TL_AIR_JAMMED) != 0u);
        }
    }
}

bool gw_link_rims(struct tl_rims *out)
{
    if (rims_ok) {
        *out = rims;
    }
    return rims_ok;
}

bool gw_link_ack_due(struct gw_ack *out)
{
    if (ack_pending) {
        *out = ack;
    }
    return ack_pending;
}

void gw_link_ack_sent(void)
{
    ack_pending = false;
}
