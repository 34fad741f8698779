/*
 * watchdog.c - progress watchdog: virtual time per wall time, measured by a
 * thread of its own, while a command runs.
 *
 * The bench's one thread executes a command at a time. If it stops making
 * progress - blocked writing a log that nobody reads (the simbench hang of
 * issue 13 point 8: a 64 KiB stderr pipe its client never drained), a model
 * looping without advancing a chip's clock - its client would wait for the
 * reply for ever. This thread watches the virtual time the lockstep publishes
 * at every quantum boundary (watchdog_progress) and the commands completed; when
 * neither moves for a whole window of wall time while a command is running, it
 * writes the command's reply itself:
 *
 *   ERR stalled=1 t_cyc=N activity=<what the bench was doing> msg="..."
 *
 * naming the command, the virtual time, the rate before the stall and where the
 * bench stands (the chip being stepped and its pc, or the log it is blocked on),
 * says the same on stderr where that is not the blocked descriptor, and ends the
 * process (exit status 3): a thread that does not return cannot be resumed.
 *
 * Waiting on purpose is not a stall: a chip halted in avr-gdb (ACT_GDB_PAUSE),
 * and the command's own client not reading its reply (ACT_CLIENT_WRITE: the
 * client is not hung by the bench, the bench waits for it).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "bench.h"
#include "watchdog.h"

#define WATCHDOG_TICK_MAX_S   0.25     /* how often the thread looks */
#define STALL_EXIT_STATUS     3
#define REPORT_WRITE_WAIT_MS  1000     /* at most, for the client to take the report */

static struct {
	bench_t *b;
	double window_s;
	const char *log_name;
	/* written by the main thread, read by the watchdog */
	volatile int busy;
	volatile int out_fd;
	const volatile int *out_mid_line;
	char cmd[160];
	volatile uint64_t seq;          /* commands begun */
	volatile int activity;
	uint64_t progress;              /* __atomic: virtual time reached */
	/* written by the watchdog, read by stats */
	double rate;                    /* __atomic via a union below */
} wd = { .rate = -1.0 };

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

void watchdog_progress(uint64_t t_cyc)
{
	__atomic_store_n(&wd.progress, t_cyc, __ATOMIC_RELAXED);
}

enum bench_activity watchdog_activity(enum bench_activity a)
{
	return (enum bench_activity)__atomic_exchange_n(&wd.activity, (int)a, __ATOMIC_RELAXED);
}

void watchdog_command_begin(const char *cmd, int out_fd, const volatile int *out_mid_line)
{
	snprintf(wd.cmd, sizeof wd.cmd, "%s", cmd);
	wd.out_fd = out_fd;
	wd.out_mid_line = out_mid_line;
	__atomic_add_fetch(&wd.seq, 1, __ATOMIC_RELAXED);
	__atomic_store_n(&wd.activity, ACT_COMMAND, __ATOMIC_RELAXED);
	__atomic_store_n(&wd.busy, 1, __ATOMIC_RELEASE);
}

void watchdog_command_end(void)
{
	__atomic_store_n(&wd.busy, 0, __ATOMIC_RELEASE);
	__atomic_store_n(&wd.activity, ACT_IDLE, __ATOMIC_RELAXED);
}

double watchdog_rate(void)
{
	double r;
	__atomic_load(&wd.rate, &r, __ATOMIC_RELAXED);
	return r;
}

static const char *activity_name(int a)
{
	switch (a) {
	case ACT_COMMAND: return "command";
	case ACT_LOG_WRITE: return "log_write";
	case ACT_CLIENT_WRITE: return "client_write";
	case ACT_GDB_PAUSE: return "gdb_pause";
	default: return "idle";
	}
}

static void write_all(int fd, const char *s, size_t n)
{
	double give_up = now_s() + REPORT_WRITE_WAIT_MS / 1000.0;
	while (n) {
		ssize_t w = write(fd, s, n);
		if (w > 0) {
			s += w;
			n -= (size_t)w;
		} else if (w < 0 && (errno == EAGAIN || errno == EINTR) && now_s() < give_up) {
			struct pollfd p = { .fd = fd, .events = POLLOUT };
			poll(&p, 1, 50);
		} else {
			return;
		}
	}
}

static void report_stall(double stalled_s, double rate_before, int activity)
{
	bench_t *b = wd.b;
	uint64_t t = __atomic_load_n(&wd.progress, __ATOMIC_RELAXED);
	char where[512];
	if (activity == ACT_LOG_WRITE) {
		snprintf(where, sizeof where, "blocked writing its log (%s): whatever reads it has "
				"stopped reading", wd.log_name);
	} else if (b->running_chip >= 0 && b->running_chip < b->nchips) {
		chip_t *c = &b->chip[b->running_chip];
		snprintf(where, sizeof where, "inside %s at pc=0x%05x, its cycle %llu, the quantum "
				"ending at %llu: a model that does not advance virtual time", c->name,
				(unsigned)c->avr->pc, (unsigned long long)c->avr->cycle,
				(unsigned long long)b->q_end);
	} else {
		snprintf(where, sizeof where, "in the command itself, between quanta");
	}
	char rate[64];
	if (rate_before >= 0)
		snprintf(rate, sizeof rate, "%.3g virtual s per wall s before", rate_before);
	else
		snprintf(rate, sizeof rate, "no rate measured before");
	char msg[1200], esc[2600], line[2800];
	snprintf(msg, sizeof msg, "the bench made no progress for %.1f wall s during '%s' at "
			"t_cyc %llu (0 virtual s per wall s, %s): %s", stalled_s, wd.cmd,
			(unsigned long long)t, rate, where);
	json_escape(esc, sizeof esc, msg, strlen(msg));
	int mid = wd.out_mid_line ? *wd.out_mid_line : 0;
	int n = snprintf(line, sizeof line, "%sERR stalled=1 t_cyc=%llu activity=%s msg=%s\n",
			mid ? "\n" : "", (unsigned long long)t, activity_name(activity), esc);
	write_all(wd.out_fd, line, (size_t)n);
	if (activity != ACT_LOG_WRITE) {
		n = snprintf(line, sizeof line, "bench: FATAL stalled: %s\n", msg);
		write_all(STDERR_FILENO, line, (size_t)n);
	}
	_exit(STALL_EXIT_STATUS);
}

static void *watchdog_thread(void *arg)
{
	(void)arg;
	double tick = wd.window_s / 4 < WATCHDOG_TICK_MAX_S ? wd.window_s / 4 : WATCHDOG_TICK_MAX_S;
	struct timespec ts = { (time_t)tick, (long)((tick - (time_t)tick) * 1e9) };
	double last_change = now_s(), win_start = last_change, rate_before = -1.0;
	uint64_t last_p = 0, last_seq = 0, win_p = 0;
	for (;;) {
		nanosleep(&ts, NULL);
		double now = now_s();
		uint64_t p = __atomic_load_n(&wd.progress, __ATOMIC_RELAXED);
		uint64_t seq = __atomic_load_n(&wd.seq, __ATOMIC_RELAXED);
		int busy = __atomic_load_n(&wd.busy, __ATOMIC_ACQUIRE);
		int act = __atomic_load_n(&wd.activity, __ATOMIC_RELAXED);
		if (!busy || act == ACT_GDB_PAUSE || act == ACT_CLIENT_WRITE || p != last_p
				|| seq != last_seq) {
			if (busy && p != last_p && now - win_start >= wd.window_s) {
				/* the rate over a window in which the bench moved */
				double r = (double)(p - win_p) / BENCH_F_CPU_HZ / (now - win_start);
				__atomic_store(&wd.rate, &r, __ATOMIC_RELAXED);
				rate_before = r;
				win_start = now;
				win_p = p;
			}
			if (!busy || act == ACT_GDB_PAUSE) {
				win_start = now;
				win_p = p;
			}
			last_change = now;
			last_p = p;
			last_seq = seq;
			continue;
		}
		if (now - last_change >= wd.window_s) {
			if (rate_before < 0 && now > win_start && p > win_p)
				rate_before = (double)(p - win_p) / BENCH_F_CPU_HZ / (now - win_start);
			report_stall(now - last_change, rate_before, act);
		}
	}
	return NULL;
}

int watchdog_start(bench_t *b, double window_s, const char *log_name)
{
	wd.b = b;
	wd.window_s = window_s;
	wd.log_name = log_name;
	if (window_s <= 0)
		return 0;
	pthread_t th;
	sigset_t all, old;
	/* the thread takes no signals: SIGTERM/SIGINT stay the main loop's */
	sigfillset(&all);
	pthread_sigmask(SIG_SETMASK, &all, &old);
	int rc = pthread_create(&th, NULL, watchdog_thread, NULL);
	pthread_sigmask(SIG_SETMASK, &old, NULL);
	if (rc)
		return -1;
	pthread_detach(th);
	return 0;
}
