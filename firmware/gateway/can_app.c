/*
 * can_app.c - the gateway's CAN application layer (see can_app.h).
 *
 * The identifiers, lengths and cycle times all come from the code generated
 * from dbc/trigger_chain.dbc.
 */
#include <stdbool.h>
#include <stdint.h>

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "can.h"
#include "can_app.h"
#include "e2e.h"
#include "gw_frames.h"
#include "gw_link.h"
#include "trigger_link.h"
#include "rx_check.h"
#include "secoc_rx.h"
#include "tick.h"
#include "trigger_chain.h"
#include "uart.h"

#define CAN_APP_REPORT_PERIOD_MS    1000u   /* console summary */

/* GW_Status is started by the Timer1 compare-B interrupt every cycle, not by
 * the main loop: a main loop busy with a decision (~1.2 ms), a drain of the
 * receive ring or a command's CMAC (~1.5 ms) no longer delays it (issue 13
 * point 4: gaps of 11.5-14 ms under moderate hostile traffic). The main loop
 * loads the frame (can_load) when its slot is empty, rebuilds it every tick
 * and after every job in the last 2 ms before its instant, and at once after
 * a trigger (can_app_status_hold), so its content is at most one tick and one
 * such job old when it goes out. Timer1 runs free at clk/64 (4 us,
 * gw_link.c): OCR1B advances by one cycle per match, exact to the crystal. */
#define STATUS_TIMER_US             GW_LINK_US_PER_TIMER
#define STATUS_CYCLE_TIMER          ((uint16_t)(TRIGGER_CHAIN_GW_STATUS_CYCLE_TIME_MS * 1000UL / STATUS_TIMER_US))
_Static_assert(TRIGGER_CHAIN_GW_STATUS_CYCLE_TIME_MS * 1000UL % STATUS_TIMER_US == 0,
               "can_app: the status cycle is not a whole number of Timer1 counts");
/* A loaded frame is refreshed only in the last 2 ms before its instant (every
 * tick builds it there, and every job): building it every tick cost the idle
 * gateway ~6 % of its sleep (test_boot). */
#define STATUS_REFRESH_LEAD_TIMER   ((uint16_t)(2000u / STATUS_TIMER_US))
_Static_assert(TRIGGER_CHAIN_GW_STATUS_CYCLE_TIME_MS * 1000UL / STATUS_TIMER_US < 65536UL,
               "can_app: the status cycle does not fit Timer1's 16 bits");
#define CAN_APP_FRAMES_PER_POLL     (2u * CAN_RX_RING_SLOTS)   /* bounds one drain */

/* Receive every other frame too (the catch-all MOb), to count identifiers
 * that are not in the database. Right for the chain's own CAN segment, where
 * every frame is in the DBC; on a shared vehicle bus set it to false: the
 * foreign traffic would only load the ISR and saturate the counter. */
#define CAN_APP_MONITOR_ALL_IDS     true

/* Transmit slots: a lower slot wins the controller's selection, so they are
 * in the order of the identifiers' priority. */
enum {
    TX_SLOT_STATUS = 0,         /* 0x0A0 */
    TX_SLOT_TRIGGER_ACK,        /* 0x0A8 */
    TX_SLOT_COUNTERS,           /* 0x310 */
    TX_SLOT_RIM_FIRST,          /* 0x300..0x303, one slot per wheel */
    TX_SLOT_SELFTEST = TX_SLOT_RIM_FIRST + TL_WHEELS,   /* 0x311 */
};

_Static_assert(CAN_FRAME_EXTENDED == RX_FRAME_EXTENDED && CAN_FRAME_REMOTE == RX_FRAME_REMOTE,
               "can_app: frame flags of the driver and the checks differ");
_Static_assert(CAN_TIMER_TICK_US == RX_TICK_US, "can_app: the checks count in CAN timer ticks");

/* Exactly the consumed frames, in priority order (MOb 0 first). */
static const struct can_filter consumed[] = {
    { TRIGGER_CHAIN_SNS_OBJECT_FRAME_ID, CAN_STD_ID_MASK, TRIGGER_CHAIN_SNS_OBJECT_LENGTH },
    { TRIGGER_CHAIN_ESC_VEHICLE_DYNAMICS_FRAME_ID, CAN_STD_ID_MASK,
      TRIGGER_CHAIN_ESC_VEHICLE_DYNAMICS_LENGTH },
    { TRIGGER_CHAIN_TST_COMMAND_FRAME_ID, CAN_STD_ID_MASK, TRIGGER_CHAIN_TST_COMMAND_LENGTH },
    /* the inputs' SecOC authenticators (secoc_rx.h; ignored while the calibration is off) */
    { TRIGGER_CHAIN_SNS_OBJECT_MAC_FRAME_ID, CAN_STD_ID_MASK, TRIGGER_CHAIN_SNS_OBJECT_MAC_LENGTH },
    { TRIGGER_CHAIN_ESC_VEHICLE_DYNAMICS_MAC_FRAME_ID, CAN_STD_ID_MASK,
      TRIGGER_CHAIN_ESC_VEHICLE_DYNAMICS_MAC_LENGTH },
};
#define CONSUMED_COUNT  ((uint8_t)(sizeof consumed / sizeof consumed[0]))

static struct rx_check rx;
static const struct gw_decision *decision;
static can_app_input_fn input_cb;
static uint8_t status_alive_counter;
static uint8_t ack_alive_counter;
static uint8_t selftest_alive_counter;
static volatile uint8_t status_started;     /* GW_Status frames the ISR started (mod 256) */
static volatile uint8_t status_missed;      /* cycles the ISR found no frame loaded */
/* Set at a trigger until the decision's figures are in GW_Status (~1.2 ms,
 * gw_logic_finish): an instant inside that window is kept due, not sent with
 * the state from before, and the frame goes out as soon as it is reloaded. */
static volatile bool status_hold, status_due;
static uint8_t status_started_seen, status_missed_seen;
static uint32_t next_counters_ms;
static uint32_t next_secoc_ms;      /* GW_SecOcCounters, half a cycle after GW_RejectCounters */
static uint32_t next_rims_ms;
static uint32_t next_report_ms;
static uint32_t tx_busy_skips;      /* cycles whose frame could not be queued */

static void load_status(void);

void can_app_init(uint32_t now_ms, const struct gw_decision *status, can_app_input_fn on_input)
{
    decision = status;
    input_cb = on_input;
    can_init(consumed, CONSUMED_COUNT, CAN_APP_MONITOR_ALL_IDS);
    rx_check_init(&rx, can_time_now());
    status_alive_counter = E2E_P02_FIRST_COUNTER;
    ack_alive_counter = E2E_P02_FIRST_COUNTER;
    selftest_alive_counter = E2E_P02_FIRST_COUNTER;
    next_counters_ms = now_ms + TRIGGER_CHAIN_GW_REJECT_COUNTERS_CYCLE_TIME_MS;
    next_rims_ms = now_ms + TRIGGER_CHAIN_GW_RIM_STATUS_FL_CYCLE_TIME_MS;
    next_secoc_ms = next_counters_ms + TRIGGER_CHAIN_GW_SEC_OC_COUNTERS_CYCLE_TIME_MS / 2u;
    next_report_ms = now_ms + CAN_APP_REPORT_PERIOD_MS;
    tx_busy_skips = 0;
    status_started = status_missed = status_started_seen = status_missed_seen = 0;
    status_hold = status_due = false;
    load_status();
    /* the first GW_Status one cycle from now (gw_link_init started Timer1) */
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        OCR1B = (uint16_t)(TCNT1 + STATUS_CYCLE_TIMER);
        TIFR1 = _BV(OCF1B);             /* write 1 clears a stale match */
        TIMSK1 |= _BV(OCIE1B);
    }
}

/* Kept short: the slot is loaded already, only its MOb is enabled. */
ISR(TIMER1_COMPB_vect)
{
    OCR1B = (uint16_t)(OCR1B + STATUS_CYCLE_TIMER);
    if (status_hold) {
        status_due = true;
    } else if (can_start_loaded(TX_SLOT_STATUS)) {
        status_started++;
    } else {
        status_missed++;
    }
}

void can_app_poll(uint32_t now_ms)
{
    struct can_frame f;

    for (uint8_t n = 0; n < CAN_APP_FRAMES_PER_POLL && can_receive(&f); n++) {
        struct can_frame authentic;
        uint8_t sec = secoc_rx_frame(&f, &authentic);   /* SecOC below E2E, as AUTOSAR layers them */
        if (sec == SECOC_HELD || sec == SECOC_DROPPED) {
            continue;
        }
        if (sec == SECOC_RELEASE) {
            f = authentic;
        }
        uint8_t res = rx_check_frame(&rx, f.id, f.flags, f.dlc, f.data, f.t_rx);
        if ((res == RX_ACCEPTED || res == RX_SYNCED) && input_cb != 0) {
            if (f.id == TRIGGER_CHAIN_SNS_OBJECT_FRAME_ID) {
                input_cb(RX_CH_SENSOR, now_ms);
            } else if (f.id == TRIGGER_CHAIN_TST_COMMAND_FRAME_ID) {
                rx.command_pending = false;
                input_cb(RX_CH_COMMAND, now_ms);
            }
            /* after a job of up to ~1.5 ms (a decision, a CMAC): a drain of
             * many such jobs cannot leave the slot empty at its instant, and
             * a trigger's frame goes out with the trigger in it */
            load_status();
        }
    }
    for (uint8_t lost = can_take_overruns(); lost != 0u; lost--) {
        rx_check_count(&rx, RX_CLASS_RX_OVERRUN);
    }
}

void can_app_status_hold(void)
{
    status_hold = true;
}

/* The next GW_Status into its slot, with the state as of now; the ISR
 * starts it at its instant. Each frame the ISR started advances the alive
 * counter (only frames that go out do); each cycle it found nothing loaded
 * (the last frame still pending on the bus, bus-off, or a main loop that did
 * not come round for a whole cycle) is a skip. */
static void load_status(void)
{
    uint8_t started, missed;

    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        started = status_started;
        missed = status_missed;
    }
    status_alive_counter = (uint8_t)(status_alive_counter + (uint8_t)(started - status_started_seen));
    tx_busy_skips += (uint8_t)(missed - status_missed_seen);
    status_started_seen = started;
    status_missed_seen = missed;

    uint16_t to_go;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        to_go = (uint16_t)(OCR1B - TCNT1);      /* 16-bit registers share TEMP with the ISR */
    }
    if (!status_hold && can_is_loaded(TX_SLOT_STATUS) && to_go > STATUS_REFRESH_LEAD_TIMER) {
        return;                         /* loaded, its instant is not near yet, no trigger held */
    }

    uint8_t buf[TRIGGER_CHAIN_GW_STATUS_LENGTH];
    int len = gw_frames_status(buf, sizeof buf, decision, &rx, status_alive_counter);
    if (len > 0) {
        (void)can_load(TX_SLOT_STATUS, TRIGGER_CHAIN_GW_STATUS_FRAME_ID, buf, (uint8_t)len);
    }
    if (status_hold) {                  /* the trigger's job is done (main loop only) */
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
            status_hold = false;
            if (status_due) {               /* its instant passed while held: now */
                status_due = false;
                if (can_start_loaded(TX_SLOT_STATUS)) {
                    status_started++;
                } else {
                    status_missed++;
                }
            }
        }
    }
}

bool can_app_send_trigger_ack(const struct gw_ack *ack)
{
    uint8_t buf[TRIGGER_CHAIN_GW_TRIGGER_ACK_LENGTH];
    int len = gw_frames_trigger_ack(buf, sizeof buf, ack->wheels, ack->seq, ack->latency_10us,
                                    ack->retries, ack->spi_repeats, ack_alive_counter);

    if (len > 0 && can_send(TX_SLOT_TRIGGER_ACK, TRIGGER_CHAIN_GW_TRIGGER_ACK_FRAME_ID, buf, (uint8_t)len)
                   == CAN_TX_QUEUED) {
        ack_alive_counter++;
        return true;
    }
    return false;
}

bool can_app_send_selftest(const struct gw_selftest_report *r)
{
    uint8_t buf[TRIGGER_CHAIN_GW_SELF_TEST_LENGTH];
    int len = gw_frames_selftest(buf, sizeof buf, r, selftest_alive_counter);

    if (len > 0 && can_send(TX_SLOT_SELFTEST, TRIGGER_CHAIN_GW_SELF_TEST_FRAME_ID, buf, (uint8_t)len)
                   == CAN_TX_QUEUED) {
        selftest_alive_counter++;
        return true;
    }
    return false;
}

void can_app_reset_counters(void)
{
    rx_check_reset_counters(&rx);
    secoc_rx_reset_counters();
}

void can_app_count_reject(uint8_t cls)
{
    rx_check_count(&rx, cls);
}

static void send_counters(void)
{
    uint8_t buf[TRIGGER_CHAIN_GW_REJECT_COUNTERS_LENGTH];
    int len = gw_frames_counters(buf, sizeof buf, &rx);

    if (len <= 0 || can_send(TX_SLOT_COUNTERS, TRIGGER_CHAIN_GW_REJECT_COUNTERS_FRAME_ID, buf,
                             (uint8_t)len) != CAN_TX_QUEUED) {
        tx_busy_skips++;
    }
}

/* Only while the calibration is on (off, the frame would only load the bus).
 * Shares GW_RejectCounters' slot, 50 ms after it. */
static void send_secoc_counters(void)
{
    uint8_t buf[TRIGGER_CHAIN_GW_SEC_OC_COUNTERS_LENGTH];
    if (!secoc_rx_enabled()) {
        return;
    }
    int len = secoc_rx_counters_frame(buf, sizeof buf);
    if (len <= 0 || can_send(TX_SLOT_COUNTERS, TRIGGER_CHAIN_GW_SEC_OC_COUNTERS_FRAME_ID, buf,
                             (uint8_t)len) != CAN_TX_QUEUED) {
        tx_busy_skips++;
    }
}

static const uint16_t rim_ids[TL_WHEELS] = {
    TRIGGER_CHAIN_GW_RIM_STATUS_FL_FRAME_ID, TRIGGER_CHAIN_GW_RIM_STATUS_FR_FRAME_ID,
    TRIGGER_CHAIN_GW_RIM_STATUS_RL_FRAME_ID, TRIGGER_CHAIN_GW_RIM_STATUS_RR_FRAME_ID,
};
_Static_assert(TX_SLOT_SELFTEST < CAN_TX_SLOT_COUNT, "can_app: no slots for the rims and the self test");

static void send_rims(void)
{
    struct tl_rims r;
    bool known = gw_link_rims(&r);
    for (uint8_t w = 0; w < TL_WHEELS; w++) {
        uint8_t buf[TRIGGER_CHAIN_GW_RIM_STATUS_FL_LENGTH];
        int len = gw_frames_rim_status(buf, sizeof buf, w, known ? &r.rim[w] : NULL);
        if (len <= 0 || can_send((uint8_t)(TX_SLOT_RIM_FIRST + w), rim_ids[w], buf, (uint8_t)len)
                != CAN_TX_QUEUED) {
            tx_busy_skips++;
        }
    }
}

static void report(void)
{
    static const char *const names[RX_CLASS_COUNT] = {
        " dlc=", " id=", " crc=", " cnt=", " rng=", " tmo=", " ovr=", " boff=", " early="
    };

    uart_puts("can acc=");
    uart_put_u32(rx_check_accepted(&rx));
    for (uint8_t c = 0; c < RX_CLASS_COUNT; c++) {
        uart_puts(names[c]);
        uart_put_u32(rx_check_counter(&rx, c));
    }
    uart_puts(" skip=");
    uart_put_u32(tx_busy_skips);
    uart_puts(" sns_cycle_us=");
    uart_put_u32((uint32_t)rx_check_cycle(&rx, RX_CH_SENSOR) * CAN_TIMER_TICK_US);
    uart_puts(" sns_jitter_us=");
    uart_put_u32((uint32_t)rx_check_jitter(&rx, RX_CH_SENSOR) * CAN_TIMER_TICK_US);
    uart_puts(" sns_timing=");
    uart_put_u32(rx_check_timing(&rx, RX_CH_SENSOR));
    uart_puts(" tec=");
    uart_put_u32(can_tx_error_count());
    uart_putc('\n');
}

void can_app_tick(uint32_t now_ms)
{
    can_app_poll(now_ms);
    uint8_t bus_offs = can_service(now_ms);
    if (bus_offs != 0u) {
        /* Off the bus, frames went by unseen: not the senders' fault. */
        rx_check_lost_sync(&rx);
        for (; bus_offs != 0u; bus_offs--) {
            rx_check_count(&rx, RX_CLASS_BUS_OFF);
        }
    }
    (void)rx_check_poll(&rx, can_time_now());

    /* The received frames before each job: a sensor frame that came in
     * during the tick waits for one job (~0.1 ms), not for all of them (a
     * GW_Status build, the counters, the rims, the report: 0.21 ms in one
     * run in 8 of test_latency, issue 16). */
    can_app_poll(now_ms);
    load_status();
    if (tick_reached(now_ms, next_counters_ms)) {
        next_counters_ms += TRIGGER_CHAIN_GW_REJECT_COUNTERS_CYCLE_TIME_MS;
        can_app_poll(now_ms);
        send_counters();
    }
    if (tick_reached(now_ms, next_secoc_ms)) {
        next_secoc_ms += TRIGGER_CHAIN_GW_SEC_OC_COUNTERS_CYCLE_TIME_MS;
        can_app_poll(now_ms);
        send_secoc_counters();
    }
    if (tick_reached(now_ms, next_rims_ms)) {
        next_rims_ms += TRIGGER_CHAIN_GW_RIM_STATUS_FL_CYCLE_TIME_MS;
        can_app_poll(now_ms);
        send_rims();
    }
    if (tick_reached(now_ms, next_report_ms)) {
        next_report_ms += CAN_APP_REPORT_PERIOD_MS;
        can_app_poll(now_ms);
        report();
    }
}

const struct rx_check *can_app_inputs(void)
{
    return &rx;
}
