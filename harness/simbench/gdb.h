/*
 * gdb.h - avr-gdb on any chip of the bench (gdb.c, docs/debugging.md).
 */
#ifndef BENCH_GDB_H
#define BENCH_GDB_H

#include <stddef.h>
#include "bench.h"
#include <simavr/sim_gdb.h>

/* The access types to report to avr_gdb_handle_watchpoints(): simavr 1.6 keeps
 * a Z4 (access) watchpoint as kind 1 << 4, which neither AVR_GDB_WATCH_READ nor
 * _WRITE matches, so awatch would never stop; with that bit added it does, and
 * watch and rwatch stop as before. */
#define GDB_Z4_KIND         (1 << 4)
#define GDB_ACCESS_WRITE    ((enum avr_gdb_watch_type)(AVR_GDB_WATCH_WRITE | GDB_Z4_KIND))
#define GDB_ACCESS_READ     ((enum avr_gdb_watch_type)(AVR_GDB_WATCH_READ | GDB_Z4_KIND))

/* Start chip c's gdb server on 127.0.0.1:port (0: any free port). wait: the
 * chip is halted until avr-gdb attaches and continues it (simavr -g). Returns
 * 0, or -1 with a one-line message. */
int  gdb_attach(bench_t *b, chip_t *c, int port, int wait, char *err, size_t errlen);
/* the port chip c's server listens on, 0 without one */
int  gdb_port(const chip_t *c);
int  gdb_any(const bench_t *b);

/* The lockstep's hooks (lockstep.c), only for chips with a server. */
void gdb_hold(bench_t *b);                 /* at a quantum boundary: wait while a chip is halted */
void gdb_poll(bench_t *b, chip_t *c);      /* once a quantum: avr-gdb's requests, ^C */
void gdb_before_pass(bench_t *b, chip_t *c);  /* a breakpoint, a step done: halt */
int  gdb_single(const chip_t *c);          /* one instruction per pass (breakpoints set, a step) */
/* after a pass of the chip's loop: executed = an instruction ran in it,
 * watch_hit = a gdb watchpoint stopped the core during it */
void gdb_after_pass(chip_t *c, int executed, int watch_hit);
void gdb_chip_failed(chip_t *c);
/* wall seconds the bench has waited for avr-gdb since the last call (a run
 * reports them: the live pacer re-anchors its schedule by that much) */
double gdb_take_paused_s(void);
/* between commands: answer avr-gdb (the bench is idle, no chip runs) */
void gdb_poll_idle(bench_t *b);

#endif
