/*
 * watchdog.h - the bench's progress watchdog (watchdog.c): a command that makes
 * no virtual-time progress for a window of wall time is reported, with where
 * the bench stands, instead of leaving its client waiting for ever.
 */
#ifndef WATCHDOG_H
#define WATCHDOG_H

#include <stdint.h>

#define WATCHDOG_DEFAULT_WINDOW_S 10.0

/* What the main thread is doing (the reason a stall report gives). */
enum bench_activity {
	ACT_IDLE = 0,      /* between commands: nothing to watch */
	ACT_COMMAND,       /* executing a command (the chips, the bus, the air) */
	ACT_LOG_WRITE,     /* writing a line to the bench's log (stderr or --log) */
	ACT_CLIENT_WRITE,  /* waiting for the command's own client to read its reply */
	ACT_GDB_PAUSE,     /* a chip is halted in avr-gdb: the bench waits, on purpose */
};

struct bench;

/* window_s <= 0: no watchdog; log_name: what the log is, for the report */
int  watchdog_start(struct bench *b, double window_s, const char *log_name);
/* A command begins: its text (for the report) and where to report a stall
 * (the client's output descriptor, and a flag that is set while the last
 * byte written to it did not end a line). */
void watchdog_command_begin(const char *cmd, int out_fd, const volatile int *out_mid_line);
void watchdog_command_end(void);
/* sets the activity, returns the previous one (to restore it) */
enum bench_activity watchdog_activity(enum bench_activity a);
/* virtual time reached (called at every quantum boundary) */
void watchdog_progress(uint64_t t_cyc);
/* virtual seconds per wall second over the last window with a command running;
 * negative until measured */
double watchdog_rate(void);

#endif
