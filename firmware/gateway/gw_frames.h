/*
 * gw_frames.h - payloads of the frames the gateway sends (GW_Status,
 * GW_TriggerAck, GW_RejectCounters, GW_RimStatus*, GW_SelfTest), packed with the code generated from the
 * DBC.
 *
 * Pure logic like rx_check.c: the CAN driver only copies the bytes into a
 * MOb; the host tests decode them with cantools.
 */
#ifndef GW_FRAMES_H
#define GW_FRAMES_H

#include <stdbool.h>
#include "trigger_link.h"
#include <stddef.h>
#include <stdint.h>

#include "rx_check.h"

/* What the decision reports (raw DBC values); gw_logic.c fills it. */
struct gw_decision {
    uint8_t state;          /* GW_State */
    uint8_t decision;       /* GW_Decision */
    uint8_t reason;         /* GW_TriggerReason */
    uint16_t ttc_raw;       /* GW_TTC [1 ms], or its NotAvailable value */
    uint16_t d_req_raw;     /* GW_DReq [0.01 m/s^2], or its NotAvailable value */
    bool armed;             /* GW_Armed */
    bool inconsistent;      /* GW_SensorInconsistent (GW_SensorTiming comes from rx_check) */
};

/* State Monitoring, decision None, reason None, TTC and d_req NotAvailable,
 * disarmed. */
void gw_decision_none(struct gw_decision *d);

/* GW_Status with the input validity and accepted-frame count of rx, the
 * alive counter (mod 16) and its E2E CRC. Returns the length or < 0. */
/* GW_AirJammed of the next GW_Status frames (gw_link.c, from the transmitter's
 * relayed air state). */
void gw_frames_set_air_jammed(bool jammed);

int gw_frames_status(uint8_t *out, size_t size, const struct gw_decision *d,
                     const struct rx_check *rx, uint8_t alive_counter);

/* GW_TriggerAck: wheel bit w = wheel w acknowledged (FL, FR, RL, RR), the
 * trigger's event number, latency [0.01 ms] (0xFFFF NotAvailable), radio
 * retries and the TRIGGER's repeats over SPI (each saturated to 15), alive
 * counter and E2E CRC. */
int gw_frames_trigger_ack(uint8_t *out, size_t size, uint8_t wheels, uint8_t seq,
                          uint16_t latency_raw, uint8_t retries, uint8_t spi_repeats,
                          uint8_t alive_counter);

/* GW_RejectCounters: every rx_check counter, saturated to its signal's width. */
int gw_frames_counters(uint8_t *out, size_t size, const struct rx_check *rx);

/* GW_RimStatusFL..RR (wheel 0..3) from the relayed rim status; r == NULL:
 * nothing known yet (all "not available"). Returns the length or -1. */
int gw_frames_rim_status(uint8_t *out, size_t size, uint8_t wheel, const struct tl_rim_status *r);

/* GW_SelfTest from a self-test report (gw_selftest.h), alive counter and
 * E2E CRC. Returns the length or < 0. */
struct gw_selftest_report;
int gw_frames_selftest(uint8_t *out, size_t size, const struct gw_selftest_report *r, uint8_t alive_counter);

#endif /* GW_FRAMES_H */
