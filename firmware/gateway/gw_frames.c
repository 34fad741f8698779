/*
 * gw_frames.c - payloads of GW_Status, GW_TriggerAck, GW_RejectCounters,
 * GW_RimStatus* and GW_SelfTest (gw_frames.h).
 */
#include "adc.h"
#include "e2e.h"
#include "gw_frames.h"
#include "gw_selftest.h"
#include "radio_proto.h"
#include "trigger_chain.h"
#include "trigger_chain_e2e.h"

#define GW_COUNTER_SIGNAL_MAX   UINT8_MAX   /* the counters' 8-bit signals saturate here */
#define GW_COUNTER4_SIGNAL_MAX  15u         /* ... and the 4-bit ones here */
#define GW_ACCEPTED_SIGNAL_MASK 0xFFu       /* GW_RxAccepted: modulo 256 */

#define GW_ACK_RETRIES_MAX      15u         /* ACK_RadioRetries: 4 bits */
#define GW_ACK_SPI_REPEATS_MAX  15u         /* ACK_SpiRepeats: 4 bits */

static const uint8_t status_data_ids[E2E_P02_DATA_ID_COUNT] = TRIGGER_CHAIN_GW_STATUS_E2E_DATA_IDS;
static const uint8_t ack_data_ids[E2E_P02_DATA_ID_COUNT] = TRIGGER_CHAIN_GW_TRIGGER_ACK_E2E_DATA_IDS;
static const uint8_t selftest_data_ids[E2E_P02_DATA_ID_COUNT] = TRIGGER_CHAIN_GW_SELF_TEST_E2E_DATA_IDS;

static bool air_jammed;

void gw_frames_set_air_jammed(bool jammed)
{
    air_jammed = jammed;
}

void gw_decision_none(struct gw_decision *d)
{
    d->state = TRIGGER_CHAIN_GW_STATUS_GW_STATE_MONITORING_CHOICE;
    d->decision = TRIGGER_CHAIN_GW_STATUS_GW_DECISION_NONE_CHOICE;
    d->reason = TRIGGER_CHAIN_GW_STATUS_GW_TRIGGER_REASON_NONE_CHOICE;
    d->ttc_raw = TRIGGER_CHAIN_GW_STATUS_GW_TTC_NOT_AVAILABLE_CHOICE;
    d->d_req_raw = TRIGGER_CHAIN_GW_STATUS_GW_D_REQ_NOT_AVAILABLE_CHOICE;
    d->armed = false;
    d->inconsistent = false;
}

int gw_frames_status(uint8_t *out, size_t size, const struct gw_decision *d,
                     const struct rx_check *rx, uint8_t alive_counter)
{
    struct trigger_chain_gw_status_t m;

    (void)trigger_chain_gw_status_init(&m);
    m.gw_alive_counter = (uint8_t)(alive_counter & E2E_P02_COUNTER_MASK);
    m.gw_state = d->state;
    m.gw_decision = d->decision;
    m.gw_trigger_reason = d->reason;
    m.gw_ttc = d->ttc_raw;
    m.gw_d_req = d->d_req_raw;
    m.gw_sensor_valid = rx_check_valid(rx, RX_CH_SENSOR) ? 1u : 0u;
    m.gw_dynamics_valid = rx_check_valid(rx, RX_CH_DYNAMICS) ? 1u : 0u;
    m.gw_armed = d->armed ? 1u : 0u;
    m.gw_sensor_timing = rx_check_timing(rx, RX_CH_SENSOR);
    m.gw_sensor_inconsistent = d->inconsistent ? 1u : 0u;
    m.gw_air_jammed = air_jammed ? 1u : 0u;
    m.gw_rx_accepted = (uint8_t)(rx_check_accepted(rx) & GW_ACCEPTED_SIGNAL_MASK);

    int len = trigger_chain_gw_status_pack(out, &m, size);
    if (len < (int)E2E_P02_MIN_LENGTH) {
        return -1;
    }
    e2e_p02_protect(out, (uint8_t)len, status_data_ids, m.gw_alive_counter);
    return len;
}

int gw_frames_trigger_ack(uint8_t *out, size_t size, uint8_t wheels, uint8_t seq,
                          uint16_t latency_raw, uint8_t retries, uint8_t spi_repeats,
                          uint8_t alive_counter)
{
    struct trigger_chain_gw_trigger_ack_t m;

    (void)trigger_chain_gw_trigger_ack_init(&m);
    m.ack_alive_counter = (uint8_t)(alive_counter & E2E_P02_COUNTER_MASK);
    m.ack_wheel_fl = (wheels >> 0) & 1u;
    m.ack_wheel_fr = (wheels >> 1) & 1u;
    m.ack_wheel_rl = (wheels >> 2) & 1u;
    m.ack_wheel_rr = (wheels >> 3) & 1u;
    m.ack_trigger_seq = seq;
    m.ack_latency = latency_raw;
    m.ack_radio_retries = retries > GW_ACK_RETRIES_MAX ? GW_ACK_RETRIES_MAX : retries;
    m.ack_spi_repeats = spi_repeats > GW_ACK_SPI_REPEATS_MAX ? GW_ACK_SPI_REPEATS_MAX : spi_repeats;

    int len = trigger_chain_gw_trigger_ack_pack(out, &m, size);
    if (len < (int)E2E_P02_MIN_LENGTH) {
        return -1;
    }
    e2e_p02_protect(out, (uint8_t)len, ack_data_ids, m.ack_alive_counter);
    return len;
}

static uint8_t sat8(uint16_t v)
{
    return (v > GW_COUNTER_SIGNAL_MAX) ? (uint8_t)GW_COUNTER_SIGNAL_MAX : (uint8_t)v;
}

static uint8_t sat4(uint16_t v)
{
    return (v > GW_COUNTER4_SIGNAL_MAX) ? (uint8_t)GW_COUNTER4_SIGNAL_MAX : (uint8_t)v;
}

int gw_frames_counters(uint8_t *out, size_t size, const struct rx_check *rx)
{
    struct trigger_chain_gw_reject_counters_t m;

    (void)trigger_chain_gw_reject_counters_init(&m);
    m.gwc_wrong_dlc = sat8(rx_check_counter(rx, RX_CLASS_WRONG_DLC));
    m.gwc_unknown_id = sat8(rx_check_counter(rx, RX_CLASS_UNKNOWN_ID));
    m.gwc_bad_crc = sat8(rx_check_counter(rx, RX_CLASS_BAD_CRC));
    m.gwc_bad_counter = sat8(rx_check_counter(rx, RX_CLASS_BAD_COUNTER));
    m.gwc_out_of_range = sat8(rx_check_counter(rx, RX_CLASS_OUT_OF_RANGE));
    m.gwc_timeout = sat8(rx_check_counter(rx, RX_CLASS_TIMEOUT));
    m.gwc_rx_overrun = sat4(rx_check_counter(rx, RX_CLASS_RX_OVERRUN));
    m.gwc_bus_off = sat4(rx_check_counter(rx, RX_CLASS_BUS_OFF));
    m.gwc_too_early = sat8(rx_check_counter(rx, RX_CLASS_TOO_EARLY));
    return trigger_chain_gw_reject_counters_pack(out, &m, size);
}

/* --- GW_RimStatus* ------------------------------------------------------- */

#define RIM_P_NOT_AVAILABLE     1023u   /* DBC: NotAvailable */
#define RIM_P_RAW_MAX           1000u   /* 10 bar at 0.01 bar */
#define MBAR_PER_RAW            10u     /* 0.01 bar */
#define ATM_MBAR                1013u   /* gauge = absolute - 1013.25 mbar */
#define VALVE_SIG_CLOSED        0u      /* DBC ValveState */
#define VALVE_SIG_OPEN          1u
#define VALVE_SIG_FAULT         2u
#define VALVE_SIG_UNKNOWN       3u
/* Link quality is the freshness of the last status frame the transmitter got:
 * 100 % within one rim status period (500 ms), none after three. */
#define RIM_STATUS_PERIOD_100MS 5u
#define RIM_LINK_LOST_100MS     15u
#define PERCENT                 100u

static uint16_t rim_pressure_raw(uint16_t mbar_abs)
{
    if (mbar_abs == PRESSURE_FAULT) {
        return RIM_P_NOT_AVAILABLE;
    }
    if (mbar_abs <= ATM_MBAR) {
        return 0u;
    }
    uint16_t raw = (uint16_t)((mbar_abs - ATM_MBAR + MBAR_PER_RAW / 2u) / MBAR_PER_RAW);
    return raw > RIM_P_RAW_MAX ? RIM_P_RAW_MAX : raw;
}

int gw_frames_rim_status(uint8_t *out, size_t size, uint8_t wheel, const struct tl_rim_status *r)
{
    uint16_t tyre = RIM_P_NOT_AVAILABLE, chamber = RIM_P_NOT_AVAILABLE;
    uint8_t valve = VALVE_SIG_UNKNOWN, quality = 0u, link_ok = 0u;

    if (r != NULL && r->age_100ms != TL_AGE_NEVER) {
        tyre = rim_pressure_raw(r->tyre_mbar);
        chamber = rim_pressure_raw(r->chamber_mbar);
        if (r->valve & RADIO_FLAG_CTR_FAULT) {
            valve = VALVE_SIG_FAULT;
        } else {
            valve = (r->valve & RADIO_VALVE_STATE_MASK) == 0u ? VALVE_SIG_CLOSED : VALVE_SIG_OPEN;
        }
        uint8_t age = r->age_100ms;
        if (age <= RIM_STATUS_PERIOD_100MS) {
            quality = PERCENT;
        } else if (age < RIM_LINK_LOST_100MS) {
            quality = (uint8_t)(PERCENT * (RIM_LINK_LOST_100MS - age)
                                / (RIM_LINK_LOST_100MS - RIM_STATUS_PERIOD_100MS));
        }
        link_ok = age < RIM_LINK_LOST_100MS;
    }
    if (wheel >= TL_WHEELS) {
        return -1;
    }
    /* The four GW_RimStatus messages share one layout (tests/test_gateway_rim_status.py
     * checks the DBC for it): FL's packer serves every wheel, the frame id differs. */
    struct trigger_chain_gw_rim_status_fl_t m;
    (void)trigger_chain_gw_rim_status_fl_init(&m);
    m.rim_fl_tyre_pressure = tyre;
    m.rim_fl_chamber_pressure = chamber;
    m.rim_fl_valve_state = valve;
    m.rim_fl_link_quality = quality;
    m.rim_fl_link_ok = link_ok;
    return trigger_chain_gw_rim_status_fl_pack(out, &m, size);
}

/* --- GW_SelfTest ----------------------------------------------------------- */

#define GW_SELFTEST_ERR_MAX_MM  UINT8_MAX   /* STR_CriterionError: 8 bits, saturating */
#define GW_SELFTEST_STATES_MAX  15u         /* STR_CriterionStates: 4 bits */

int gw_frames_selftest(uint8_t *out, size_t size, const struct gw_selftest_report *r, uint8_t alive_counter)
{
    struct trigger_chain_gw_self_test_t m;

    (void)trigger_chain_gw_self_test_init(&m);
    m.str_alive_counter = (uint8_t)(alive_counter & E2E_P02_COUNTER_MASK);
    m.str_result = r->result;
    m.str_criterion = r->criterion_ok ? 1u : 0u;
    m.str_link = r->link_ok ? 1u : 0u;
    m.str_calibration = r->cal;
    m.str_rim_ready_fl = (r->rims_ready >> 0) & 1u;
    m.str_rim_ready_fr = (r->rims_ready >> 1) & 1u;
    m.str_rim_ready_rl = (r->rims_ready >> 2) & 1u;
    m.str_rim_ready_rr = (r->rims_ready >> 3) & 1u;
    m.str_test_seq = r->seq;
    m.str_criterion_error = r->kat_err_mm > GW_SELFTEST_ERR_MAX_MM ? GW_SELFTEST_ERR_MAX_MM
                                                                   : (uint8_t)r->kat_err_mm;
    m.str_criterion_time = r->kat_time_units;
    m.str_criterion_states = r->kat_states > GW_SELFTEST_STATES_MAX ? GW_SELFTEST_STATES_MAX : r->kat_states;

    int len = trigger_chain_gw_self_test_pack(out, &m, size);
    if (len < (int)E2E_P02_MIN_LENGTH) {
        return -1;
    }
    e2e_p02_protect(out, (uint8_t)len, selftest_data_ids, m.str_alive_counter);
    return len;
}
