/*
 * can_app.h - the gateway's CAN application layer: received frames through
 * rx_check (each accepted sensor frame and command handed to the decision at
 * once, from the same drain), GW_Status and GW_RejectCounters out at their DBC
 * cycle times, GW_TriggerAck and GW_SelfTest on request, bus-off supervision and a
 * once-per-second console summary.
 */
#ifndef CAN_APP_H
#define CAN_APP_H

#include <stdbool.h>
#include <stdint.h>

#include "gw_frames.h"
#include "gw_link.h"
#include "rx_check.h"

/* Called for every frame that passed rx_check on channel RX_CH_SENSOR or
 * RX_CH_COMMAND, right as it is drained (main context, interrupts on: the
 * CAN ISR keeps filling the ring meanwhile). */
typedef void (*can_app_input_fn)(uint8_t channel, uint32_t now_ms);

/* Configure the controller and the checks; start the cycles at now_ms.
 * GW_Status reports *status (owned by the caller). */
void can_app_init(uint32_t now_ms, const struct gw_decision *status, can_app_input_fn on_input);

/* Queue a GW_TriggerAck (its alive counter and CRC added here); false if
 * its slot is still busy or the controller is bus-off (try again). */
bool can_app_send_trigger_ack(const struct gw_ack *ack);

/* Queue a GW_SelfTest (alive counter and CRC added here); false if its
 * slot is busy or the controller is bus-off (try again). */
struct gw_selftest_report;
bool can_app_send_selftest(const struct gw_selftest_report *r);

/* TST_Command ResetCounters. */
void can_app_reset_counters(void);

/* Count a rejection found after rx_check (TST_Command's MAC or freshness,
 * gw_auth.h): enum rx_class. */
void can_app_count_reject(uint8_t cls);

/* Drain the receive ring through the checks (on EVENT_CAN and every tick). */
/* A trigger: GW_Status is held (an instant that comes is kept due) until the
 * input's job is done and the frame reloaded with the decision's figures. */
void can_app_status_hold(void);

void can_app_poll(uint32_t now_ms);

/* Once per tick: timeouts, bus-off, the cyclic transmissions, the summary. */
void can_app_tick(uint32_t now_ms);

/* The checked inputs (read-only), for the decision logic. */
const struct rx_check *can_app_inputs(void);

#endif /* CAN_APP_H */
