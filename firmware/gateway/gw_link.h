/*
 * gw_link.h - the gateway's SPI link to the transmitter: the trigger
 * (common/trigger_link), the delivery report read back after it, and the
 * periodic link check.
 *
 * Link check: the legacy 4-byte 0xA5 frame every 10 ms, answered byte by
 * byte with the complement (docs/radio_protocol.md: the transmitter serves
 * both framings). GW_LINK_FAIL_LIMIT bad answers in a row make the link
 * "down" (GW_State Fault); one good answer brings it back. A trigger is sent
 * whatever the link check says (nothing is lost by trying).
 *
 * Delivery: the TRIGGER is repeated, unchanged (same SEQ), until a delivery
 * report shows the transmitter has it (cmd_seq, event, accepted), and again
 * whenever a later report stops showing it (the transmitter lost power or
 * reset: its report is "none" then) or cannot be read, while the decision
 * window is open and not every wheel has confirmed. The transmitter takes a
 * repeat of the delivery it runs as done (no second burst, no counters).
 * Until the trigger is taken, at every repeat (GW_TRIGGER_REPEAT_US, every
 * 1 ms tick; every GW_DLV_POLL_MS after a refusal: radio not ready) the
 * report is read first if the last send's echo says a transmitter's SPI
 * interrupt answered (a silent slave cannot answer a read: 8 bytes ~0.15 ms
 * a repeat instead of 35), and the TRIGGER goes again unless it shows it.
 * Once taken: the report every GW_DLV_POLL_MS until it is final (done, gave
 * up) or the window closes (GW_DECISION_WINDOW_MS, TL_CMD_CLOSE). Each
 * repeat is counted with its reason (gw_link_repeats) and the first of a run
 * is told on the console ("trigger repeat event= why=").
 * One GW_TriggerAck goes out with the first report of the trigger (or after
 * GW_DLV_TIMEOUT_MS without one), and one more on every change of the
 * acknowledged set.
 */
#ifndef GW_LINK_H
#define GW_LINK_H

#include <stdbool.h>
#include <stdint.h>

#define GW_LINK_CHECK_PERIOD_MS     10u
#define GW_LINK_FAIL_LIMIT          3u
#define GW_DLV_POLL_MS              5u
/* the rims' relayed status, read from the transmitter (GW_RimStatus* cycle) */
#define GW_RIMS_POLL_MS             100u
#define GW_DLV_TIMEOUT_MS           300u
/* A TRIGGER not yet shown by a report goes again at the first tick at least
 * this long after the tick that sent the last (Timer1): every 1 ms tick, the
 * margin below 1000 us for the tick's jitter. A transmitter that booted takes
 * the next one (its SPI answers ~0.3 ms after power-on, its radio is ready
 * ~1.6 ms after; docs/radio_protocol.md 1). */
#define GW_TRIGGER_REPEAT_US        750u
/* The transmitter keeps delivering to rims that have not confirmed until
 * the gateway closes the trigger's decision window (TL_CMD_CLOSE): the
 * trigger is decided when the collision is inevitable, and the tyre must
 * have begun to deflate before the impact; half a second covers the time
 * to collision at which the criterion fires at urban speeds (the brake's
 * t_dead + t_ramp = 0.25 s with the defaults, gw_cal.h) with margin. */
#define GW_DECISION_WINDOW_MS       500u
#define GW_TX_BURST_COPIES          RADIO_BURST_COPIES  /* transmitter's broadcast copies (radio_proto.h) */

/* One GW_TriggerAck's content. */
struct gw_ack {
    uint8_t wheels;             /* bit w: wheel w confirmed (FL, FR, RL, RR) */
    uint8_t seq;                /* trigger event number */
    uint16_t latency_10us;      /* decision -> last confirmation; 0xFFFF none */
    uint8_t retries;            /* trigger frames beyond the burst, saturated to 15 */
    uint8_t spi_repeats;        /* TRIGGER repeats over SPI so far (gw_link_repeats) */
};

/* SPI master, Timer1 (clk/64, 4 us: the transmitter's report unit). */
void gw_link_init(void);

/* Mark the decision instant (Timer1), just before gw_link_trigger(). */
void gw_link_mark_decision(void);

/* Send the trigger for event (all four wheels) now and follow its delivery. */
void gw_link_trigger(uint8_t event);

/* A trigger for this event may follow with the next sensor frame: the
 * transmitter seals the burst now and keeps the air free for it. */
void gw_link_prepare(uint8_t event);

/* Every tick: link check, delivery polling. */
void gw_link_tick(uint32_t now_ms);
/* The "spi frames=" line gw_link_tick() made due, once a second: call after
 * the tick's CAN frames are queued. */
void gw_link_report_poll(void);

bool gw_link_up(void);

/* Why a TRIGGER was repeated. */
enum gw_repeat_why {
    GW_REPEAT_NO_ANSWER = 0,    /* no echo, or the report could not be read */
    GW_REPEAT_LOST = 1,         /* the report shows another trigger, or none */
    GW_REPEAT_REFUSED = 2,      /* the transmitter answered not ready / bad frame */
    GW_REPEAT_WHYS = 3,
};

/* TRIGGER repeats since boot by reason (saturated), and of the latest trigger. */
struct gw_repeats {
    uint16_t by_why[GW_REPEAT_WHYS];
    uint8_t latest;             /* repeats of the latest trigger (saturated) */
};
void gw_link_repeats(struct gw_repeats *out);

/* A trigger's delivery is being followed (report polling, resends). */
bool gw_link_delivering(void);

/* Timer1 now (free-running, GW_LINK_US_PER_TIMER us per unit, wraps every
 * 262 ms): for timing work on the gateway itself. Main context only. */
#define GW_LINK_US_PER_TIMER        4u
uint16_t gw_link_timer_now(void);

/* The rims' status as the transmitter relayed it at the last poll; false
 * before the first good read. */
struct tl_rims;
bool gw_link_rims(struct tl_rims *out);

/* A GW_TriggerAck is due: *out filled; call gw_link_ack_sent() once queued. */
bool gw_link_ack_due(struct gw_ack *out);
void gw_link_ack_sent(void);

#endif /* GW_LINK_H */
