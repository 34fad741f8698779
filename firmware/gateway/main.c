/*
 * gateway/main.c - AT90CAN128 gateway.
 *
 * Boot banner, 1 kHz tick, heartbeat on PA0. CAN (can_app.c): the consumed
 * frames are checked as they arrive (EVENT_CAN wakes the loop at once, not at
 * the next tick); every accepted SNS_Object frame goes straight to the
 * decision (gw_logic.c) with the latest ESC_VehicleDynamics, and a trigger
 * goes out over SPI (gw_link.c) from that same pass, before anything else.
 * The decision runs in the main context with interrupts enabled: the CAN ISR
 * keeps receiving into its ring meanwhile. Per tick: the SPI link check and
 * the delivery report, the calibration's background EEPROM write, GW_State,
 * GW_TriggerAck, one step of a running self test (gw_selftest.h) and the
 * cyclic CAN frames. Idles between events.
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>

#include "board.h"
#include "build_id.h"
#include "can.h"
#include "can_app.h"
#include "gw_auth.h"
#include "gw_cal.h"
#include "gw_link.h"
#include "gw_logic.h"
#include "gw_selftest.h"
#include "idle.h"
#include "secoc_rx.h"
#include "tick.h"
#include "uart.h"

#define HEARTBEAT_PERIOD_MS     100u
#define MM_PER_M                1000.0f

static struct gw_logic logic;
static struct gw_selftest selftest;
static struct gw_selftest_report selftest_report;
static bool selftest_report_due;        /* waiting for its CAN slot */

_Static_assert(GW_SELFTEST_US_PER_TIMER == GW_LINK_US_PER_TIMER, "main: self-test timer unit");

static void debug_pins_init(void)
{
    BOARD_DEBUG_PORT &= (uint8_t)~(_BV(BOARD_HEARTBEAT_BIT) | _BV(GW_DEBUG_SPI_ACTIVE_BIT));
    BOARD_DEBUG_DDR |= _BV(BOARD_HEARTBEAT_BIT) | _BV(GW_DEBUG_SPI_ACTIVE_BIT);
}

static void put_i32(int32_t v)
{
    if (v < 0) {
        uart_putc('-');
        v = -v;
    }
    uart_put_u32((uint32_t)v);
}

static void print_cal(const char *what, uint8_t source)
{
    static const char *const sources[] = { "eeprom", "default-blank", "default-corrupt" };

    uart_puts(what);
    if (source <= GW_CAL_DEFAULT_CORRUPT) {
        uart_puts(" src=");
        uart_puts(sources[source]);
    }
    uart_puts(" dmax_cmps2=");
    uart_put_u32(logic.cal.d_max_cmps2);
    uart_puts(" td_ms=");
    uart_put_u32(logic.cal.t_dead_ms);
    uart_puts(" tr_ms=");
    uart_put_u32(logic.cal.t_ramp_ms);
    uart_putc('\n');
}

static void print_secoc(uint8_t source, uint8_t status)
{
    static const char *const sources[] = { "eeprom", "default-blank", "default-corrupt" };

    uart_puts("secoc inputs=");
    uart_puts(secoc_rx_enabled() ? "on" : "off");
    uart_puts(" src=");
    uart_puts(sources[source <= GW_CAL_DEFAULT_CORRUPT ? source : GW_CAL_DEFAULT_CORRUPT]);
    uart_puts(" fv_sns=");
    uart_put_u32(secoc_rx_last_fv(0));
    uart_puts(" fv_esc=");
    uart_put_u32(secoc_rx_last_fv(1));
    if (source == GW_CAL_DEFAULT_CORRUPT) {
        uart_puts(" error: calibration record corrupt, inputs authenticated (fail safe)");
    }
    if (secoc_rx_enabled() && status != 0u) {
        uart_puts(" error: freshness ceiling corrupt, that input refused");
    }
    uart_putc('\n');
}

/* The k-th of NUL-separated names in flash (the console's enum names). */
static void put_name_P(const char *names_flash, uint8_t k)
{
    while (k-- > 0u) {
        while (pgm_read_byte(names_flash++) != 0u) {
        }
    }
    uart_puts_P(names_flash);
}

static const char selftest_results[] PROGMEM = "pass\0fail\0refused-moving\0refused-busy";
static const char selftest_cals[] PROGMEM = "stored\0defaults\0corrupt\0mismatch";
static const char selftest_rims[] PROGMEM = "ready\0stale\0valve\0sensor\0drop";
static const char selftest_wheels[] PROGMEM = " FL=\0 FR=\0 RL=\0 RR=";

static void selftest_report_out(void)
{
    const struct gw_selftest_report *r = &selftest_report;

    selftest_report_due = !can_app_send_selftest(r);
    uart_puts_P(PSTR("selftest seq="));
    uart_put_u32(r->seq);
    uart_puts_P(PSTR(" result="));
    put_name_P(selftest_results, r->result & 3u);
    if (r->result == GW_ST_PASS || r->result == GW_ST_FAIL) {
        uart_puts_P(r->criterion_ok ? PSTR(" criterion=ok") : PSTR(" criterion=FAIL"));
        uart_puts_P(PSTR(" states="));
        uart_put_u32(r->kat_states);
        uart_puts_P(PSTR(" err_mm="));
        uart_put_u32(r->kat_err_mm);
        uart_puts_P(PSTR(" time_us="));
        uart_put_u32((uint32_t)r->kat_time_units * GW_LINK_US_PER_TIMER);
        uart_puts_P(PSTR(" cal="));
        put_name_P(selftest_cals, r->cal & 3u);
        uart_puts_P(r->link_ok ? PSTR(" link=ok") : PSTR(" link=lost"));
        for (uint8_t w = 0; w < TL_WHEELS; w++) {
            put_name_P(selftest_wheels, w);
            put_name_P(selftest_rims, r->rim_why[w] <= GW_ST_RIM_DROP ? r->rim_why[w] : GW_ST_RIM_STALE);
        }
    }
    uart_putc('\n');
}

/* TST_Command SelfTest, authentic: refuse it, or start it (the steps run
 * from decision_tick, one known-answer state per tick). */
static void selftest_command(void)
{
    if (selftest_report_due) {
        /* the last report still waits for its slot (bus-off): keep it */
        uart_puts_P(PSTR("selftest: previous report not sent yet, command dropped\n"));
        return;
    }
    if (gw_logic_trigger_possible(can_app_inputs())) {
        gw_selftest_refusal(&selftest, GW_ST_REFUSED_MOVING, &selftest_report);
    } else if (selftest.running || gw_link_delivering() || gw_cal_store_busy()) {
        gw_selftest_refusal(&selftest, GW_ST_REFUSED_BUSY, &selftest_report);
    } else {
        gw_selftest_begin(&selftest);
        return;
    }
    selftest_report_out();
}

static void selftest_tick(void)
{
    if (selftest_report_due) {
        selftest_report_due = !can_app_send_selftest(&selftest_report);
    }
    if (!selftest.running) {
        return;
    }
    if (gw_logic_trigger_possible(can_app_inputs())) {
        gw_selftest_abort(&selftest, &selftest_report);     /* moving off: the trigger comes first */
        selftest_report_out();
        return;
    }
    if (selftest.next_kat < GW_SELFTEST_KAT_COUNT) {
        uint16_t t0 = gw_link_timer_now();
        (void)gw_selftest_kat_step(&selftest);
        gw_selftest_kat_timed(&selftest, (uint16_t)(gw_link_timer_now() - t0));
        return;                         /* one state per tick */
    }
    if (!gw_cal_eeprom_idle()) {
        return;                         /* the read-back would wait for a write in flight */
    }
    struct gw_cal stored;
    struct tl_rims rims;
    uint8_t source = gw_cal_load(&stored);
    bool rims_known = gw_link_rims(&rims);
    gw_selftest_finish(&selftest, gw_selftest_cal(source, &stored, &logic.cal), gw_link_up(),
                       rims_known ? &rims : NULL, &selftest_report);
    selftest_report_out();
}

/* Act on an authentic command (rx->command). */
static void command_act(const struct rx_check *rx)
{
    uint8_t act = gw_logic_on_command(&logic, rx, true);
    if (act == GW_CMD_STORE_CAL) {
        gw_cal_store_start(&logic.cal);
        print_cal("cal set", UINT8_MAX);
    } else if (act == GW_CMD_RESET_COUNTERS) {
        can_app_reset_counters();
    } else if (act == GW_CMD_SELF_TEST) {
        selftest_command();
    }
}

/* One accepted sensor frame or command (from can_app_poll). */
static void on_input(uint8_t channel, uint32_t now_ms)
{
    const struct rx_check *rx = can_app_inputs();
    (void)now_ms;

    if (channel == RX_CH_SENSOR) {
        bool fire = gw_logic_on_sensor(&logic, rx);
        if (fire) {
            gw_link_mark_decision();
            gw_link_trigger(logic.event);       /* first: the latency counts */
            can_app_status_hold();              /* GW_Status waits for the figures */
        }
        uint8_t next_event;
        if (!fire && gw_logic_prepare_due(&logic, &next_event)) {
            gw_link_prepare(next_event);
            gw_logic_prepare_bound(&logic);     /* after the PREPARE: off the path */
        }
        gw_logic_finish(&logic);
        if (fire) {
            uart_puts("trigger event=");
            uart_put_u32(logic.event);
            uart_puts(" min_gap_mm=");
            put_i32((int32_t)(logic.result.min_gap_m * MM_PER_M));
            uart_puts(" ttc_ms=");
            uart_put_u32(logic.status.ttc_raw);
            uart_puts(" dreq_cmps2=");
            uart_put_u32(logic.status.d_req_raw);
            uart_puts(" reason=");
            uart_put_u32(logic.reason);
            uart_puts(logic.bound_decided ? " by=bound" : " by=criterion");
            if (logic.bound_disagree) {
                uart_puts(" bound_disagree=");
                uart_put_u32(logic.bound_disagree);
            }
            uart_putc('\n');
        }
        return;
    }
    static const char *const verdicts[] = { " authentic", " bad-mac", " stale-fv", " busy" };
    uint8_t payload[TRIGGER_CHAIN_TST_COMMAND_LENGTH];
    uint8_t auth = GW_AUTH_BAD_MAC;
    if (GW_ACCEPT_UNAUTHENTICATED_COMMANDS) {
        auth = GW_AUTH_OK;
    } else if (rx_check_latest(rx, RX_CH_COMMAND, payload, sizeof payload) == (int)sizeof payload) {
        auth = gw_auth_check(payload);
    }
    if (auth == GW_AUTH_BAD_MAC) {
        can_app_count_reject(RX_CLASS_BAD_CRC);         /* GW_RejectCounters has no MAC class */
    } else if (auth == GW_AUTH_STALE || auth == GW_AUTH_BUSY) {
        can_app_count_reject(RX_CLASS_OUT_OF_RANGE);    /* nor a freshness class */
    }
    uart_puts("command code=");
    uart_put_u32(rx->command.cmd_code);
    uart_puts(" param=");
    uart_put_u32(rx->command.cmd_param);
    uart_puts(GW_ACCEPT_UNAUTHENTICATED_COMMANDS ? " unauthenticated" : verdicts[auth]);
    uart_puts(" fv=");
    uart_put_u32(gw_auth_last_fv());
    uart_puts(" mac_cycles=");
    uart_put_u32(gw_auth_last_mac_cycles());
    uart_putc('\n');
    if (GW_ACCEPT_UNAUTHENTICATED_COMMANDS) {
        command_act(rx);
    }
    /* an authentic command acts from decision_tick, once its FV is durable (gw_auth.h) */
}

/* An authentic command whose FV is durable (gw_auth_take): acted on from a
 * copy of the inputs with that command, not the latest command frame. */
static void command_take(void)
{
    static struct rx_check view;
    uint8_t payload[TRIGGER_CHAIN_TST_COMMAND_LENGTH];

    while (gw_auth_take(payload)) {
        view = *can_app_inputs();
        (void)trigger_chain_tst_command_unpack(&view.command, payload, sizeof payload);
        uart_puts("act code=");
        uart_put_u32(view.command.cmd_code);
        uart_puts(" fv_durable=");
        uart_put_u32(gw_auth_durable_fv());
        uart_putc('\n');
        command_act(&view);
    }
}

static void decision_tick(uint32_t now)
{
    struct gw_ack ack;

    gw_link_tick(now);
    gw_logic_set_link_fault(&logic, !gw_link_up());
    selftest_tick();                    /* before the EEPROM writers: its read-back finds the EEPROM idle */
    (void)gw_cal_store_poll();
    gw_auth_poll();
    command_take();
    secoc_rx_poll();
    gw_logic_tick(&logic, can_app_inputs(), now);
    if (gw_link_ack_due(&ack)
        && can_app_send_trigger_ack(&ack)) {
        gw_link_ack_sent();
        uart_puts("ack event=");
        uart_put_u32(ack.seq);
        uart_puts(" wheels=0x");
        uart_put_hex8(ack.wheels);
        uart_puts(" latency_10us=");
        uart_put_u32(ack.latency_10us);
        uart_puts(" retries=");
        uart_put_u32(ack.retries);
        uart_puts(" spi_repeats=");
        uart_put_u32(ack.spi_repeats);
        uart_putc('\n');
    }
}

int main(void)
{
    struct gw_cal cal;

    debug_pins_init();
    uart_init();
    tick_init();
    gw_link_init();
    uint8_t cal_source = gw_cal_load(&cal);
    gw_logic_init(&logic, &cal, tick_now_ms());
    gw_selftest_init(&selftest);
    bool secoc_on;
    uint8_t secoc_src = gw_cal_secoc_load(&secoc_on);
    uint8_t secoc_status = secoc_rx_init(secoc_on);
    can_app_init(tick_now_ms(), gw_logic_status(&logic), on_input);
    sei();

    uart_puts("gateway " BOARD_MCU_NAME " build " BUILD_ID "\n");
    print_cal("cal", cal_source);
    if (GW_ACCEPT_UNAUTHENTICATED_COMMANDS) {
        uart_puts("warning: TST_Command acted on without MAC check (GW_ACCEPT_UNAUTHENTICATED_COMMANDS)\n");
    }
    uint8_t auth_status = gw_auth_init();
    uart_puts("auth fv=");
    uart_put_u32(gw_auth_last_fv());
    if (auth_status & 1u) {
        uart_puts(" error: no valid key, every command refused");
    }
    if (auth_status & 2u) {
        uart_puts(" error: freshness store corrupt, every command refused");
    }
    uart_putc('\n');
    print_secoc(secoc_src, secoc_status);

    uint32_t now = tick_now_ms();
    uint32_t next_heartbeat_ms = now + HEARTBEAT_PERIOD_MS;

    for (;;) {
        uint8_t ev = idle_wait_events();

        if (ev & EVENT_CAN) {
            can_app_poll(tick_now_ms());
        }
        if (ev & EVENT_TICK) {
            now = tick_now_ms();
            if (tick_reached(now, next_heartbeat_ms)) {
                next_heartbeat_ms += HEARTBEAT_PERIOD_MS;
                /* Only the main loop writes port A: a plain RMW is safe. */
                BOARD_DEBUG_PORT ^= _BV(BOARD_HEARTBEAT_BIT);
            }
            decision_tick(now);
            /* Last, so the heartbeat and SPI timing stay as they were. */
            can_app_tick(now);
            gw_link_report_poll();
        }
    }
}
