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
 * Delivery: after a trigger the report (TL_CMD_READ_DLV, 27 bytes, ~0.5 ms of
 * SPI) is read every GW_DLV_POLL_MS until it is final (done, gave up, or a
 * refused command) or GW_DLV_TIMEOUT_MS passed. A report that does not show
 * the trigger's SEQ, or says bad frame / not ready, makes the gateway send the
 * trigger again (at most GW_TRIGGER_RESENDS times). One GW_TriggerAck goes
 * out with the first report of the trigger (or at the time-out without one),
 * and one more on every change of the acknowledged set.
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
#define GW_TRIGGER_RESENDS          3u
/* The transmitter keeps delivering to rims that have not confirmed until
 * the gateway closes the trigger's decision window (TL_CMD_CLOSE): the
 * trigger is decided when the collision is inevitable, and the tyre must
 * have begun to deflate before the impact; half a second covers the time
 * to collision at which the criterion fires at urban speeds (the brake's
 * t_dead + t_ramp = 0.25 s with the defaults, gw_cal.h) with margin. */
#define GW_DECISION_WINDOW_MS       500u
#define GW_TX_BURST_COPIES          3u      /* transmitter's broadcast copies (radio_protocol.md 3) */

/* One GW_TriggerAck's content. */
struct gw_ack {
    uint8_t wheels;             /* bit w: wheel w confirmed (FL, FR, RL, RR) */
    uint8_t seq;                /* trigger event number */
    uint16_t latency_10us;      /* decision -> last confirmation; 0xFFFF none */
    uint8_t retries;            /* trigger frames beyond the burst, saturated to 15 */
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

bool gw_link_up(void);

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
