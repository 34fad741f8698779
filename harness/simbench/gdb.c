/*
 * gdb.c - avr-gdb on any chip of the bench, the whole bench paused while it
 * is halted (docs/debugging.md).
 *
 * Each chip asked for (--gdb CHIP=PORT, the "gdb" command) gets simavr's own gdb
 * server (sim_gdb.c: the GDB remote serial protocol, "GDB User Manual", appendix
 * E): breakpoints (Z0/Z1), single steps, registers, memory, and watchpoints
 * (Z2-Z4) that the data-space hook (memhook.c) and the I/O wrappers below
 * report. simavr's server binds every interface; it is given a free port of its
 * own and its listening descriptor is then replaced by one bound to 127.0.0.1
 * at the port asked for, so that the port-in-use error is ours, in one line.
 *
 * simavr polls its server from its own run loop, which sleeps in wall time and
 * lets a core jump past any boundary; the lockstep (lockstep.c) keeps its loop,
 * asks the server once a quantum (requests, ^C, a connection) and before an
 * instruction where a breakpoint is or after a step; while breakpoints are set
 * it runs that chip one instruction per pass (a pass stops at the same
 * instruction boundary as a burst would, so the trace is the same; a watchpoint
 * ends a burst after its instruction). While a chip is halted - a
 * breakpoint, a watchpoint, a step done, ^C, a fresh connection - the bench
 * waits right there: the chips before it in the order stand at the quantum's
 * end, the others at its start, no plant or client runs (virtual time is the one
 * time), and every chip's server is answered. The lockstep also waits at a
 * quantum boundary while any chip is halted. Continuing gives the trace a run
 * without gdb gives.
 *
 * A sleeping core keeps sleeping: simavr's server knows cpu_Running and
 * cpu_Stopped, so the core's state before a halt is kept here and given back
 * when avr-gdb continues (or leaves).
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_gdb.h>
#include "gdb.h"
#include "watchdog.h"

#define GDB_LISTEN_BACKLOG   1
#define GDB_PAUSE_POLL_MS    100
#define GDB_RUN_POLL_CYC     (BENCH_F_CPU_HZ / 1000)   /* 1 ms of virtual time */
#define R_SPL_ADDR           0x5D
#define R_SPH_ADDR           0x5E
#define R_SREG_ADDR          0x5F
#define IO_FIRST_ADDR        0x20

/* simavr 1.6's avr_gdb_t (sim_gdb.c; 0x318 bytes, as its avr_gdb_init
 * allocates): checked at attach (avr, and the listening descriptor found by its
 * address); the lockstep reads the descriptors and the breakpoint list, so that
 * it asks the server only where a breakpoint is, not before every instruction
 * (a select() each: the chip ran 20 times slower). */
#define SIMAVR_GDB_WATCH_LIMIT 32
struct simavr_gdb_points {
	uint32_t len;
	struct { uint32_t addr, size, kind; } points[SIMAVR_GDB_WATCH_LIMIT];   /* by addr */
};
struct simavr_gdb_head {
	avr_t *avr;
	int listen;
	int s;           /* the connection, -1 without */
	struct simavr_gdb_points breakpoints, watchpoints;
};
#define SIMAVR_GDB_SIZE 0x318
_Static_assert(sizeof(struct simavr_gdb_head) == SIMAVR_GDB_SIZE, "simavr 1.6's avr_gdb_t");

struct io_orig {
	avr_io_read_t r;
	void *rp;
	avr_io_write_t w;
	void *wp;
};

static struct gdb_chip {
	chip_t *c;
	int port;
	int resume;           /* cpu_Running or cpu_Sleeping: the state a halt interrupted */
	int stepping;         /* a step asked for: halt after the next instruction */
	int told_failed;      /* the failed chip's notice was sent for this connection */
	int waiting_noted;    /* the "waits for avr-gdb" line was logged */
	uint64_t next_poll_cyc;
	struct io_orig orig[MAX_IOs];
} gs[BENCH_MAX_CHIPS];

static int n_attached;
static double paused_s;

static double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

double gdb_take_paused_s(void)
{
	double p = paused_s;
	paused_s = 0;
	return p;
}

int gdb_any(const bench_t *b)
{
	(void)b;
	return n_attached > 0;
}

int gdb_port(const chip_t *c)
{
	return c->avr && c->avr->gdb ? gs[c->index].port : 0;
}

static struct simavr_gdb_head *head_of(chip_t *c)
{
	return (struct simavr_gdb_head *)c->avr->gdb;
}

static int halted(int st)
{
	return st == cpu_Stopped || st == cpu_StepDone;
}

/* one call of simavr's server, keeping the core's own state across a halt */
static void service(chip_t *c, int timeout_us)
{
	avr_t *avr = c->avr;
	struct gdb_chip *g = &gs[c->index];
	int before = avr->state;
	avr_gdb_processor(avr, timeout_us);
	int now = avr->state;
	if ((before == cpu_Running || before == cpu_Sleeping) && halted(now))
		g->resume = before;                     /* breakpoint, ^C, a connection */
	else if ((before == cpu_Running || before == cpu_Sleeping) && now == cpu_Running)
		avr->state = before;                    /* avr-gdb left while it ran */
	else if (before == cpu_Stopped && now == cpu_Running)
		avr->state = g->resume;                 /* continue, or avr-gdb left */
	if (avr->state == cpu_Step) {
		g->stepping = 1;
		avr->state = g->resume;
	}
	struct simavr_gdb_head *h = head_of(c);
	if (h->s < 0)
		g->told_failed = 0;
	if (c->status != CHIP_OK && h->s >= 0 && !halted(avr->state) && avr->state != cpu_Crashed
			&& avr->state != cpu_Done) {
		/* avr-gdb continued a chip that has failed: it runs no more; say why
		 * on avr-gdb's console ('O' packet, appendix E.3) and halt it again */
		char text[400], pkt[900];
		snprintf(text, sizeof text, "bench: %s has %s: %s; it does not run on (inspect it, or "
				"start a new bench)\n", c->name, c->status == CHIP_HALTED ? "halted" : "crashed",
				c->status_reason);
		int n = snprintf(pkt, sizeof pkt, "$O");
		unsigned sum = 'O';
		for (const char *p = text; *p && n + 6 < (int)sizeof pkt; p++) {
			n += snprintf(pkt + n, sizeof pkt - n, "%02x", (unsigned char)*p);
			sum += (unsigned char)pkt[n - 2] + (unsigned char)pkt[n - 1];
		}
		n += snprintf(pkt + n, sizeof pkt - n, "#%02x", sum & 0xFF);
		if (write(h->s, pkt, (size_t)n) < 0) {
			/* the connection is gone: simavr's server notices on its next call */
		}
		avr->state = cpu_StepDone;              /* the next call sends the stop reply */
		avr_gdb_processor(avr, 0);
	}
}

static void log_waiting(bench_t *b, chip_t *c)
{
	struct gdb_chip *g = &gs[c->index];
	if (g->waiting_noted || head_of(c)->s >= 0)
		return;
	g->waiting_noted = 1;
	if (b->log) {
		enum bench_activity was = watchdog_activity(ACT_LOG_WRITE);
		fprintf(b->log, "bench: %s is halted at t_cyc %llu and waits for avr-gdb: avr-gdb -ex "
				"'target remote :%d' %s\n", c->name, (unsigned long long)c->avr->cycle, g->port,
				c->elf);
		fflush(b->log);
		watchdog_activity(was);
	}
}

static int any_halted(bench_t *b)
{
	for (int i = 0; i < b->nchips; i++) {
		chip_t *c = &b->chip[i];
		if (c->avr->gdb && c->status == CHIP_OK && halted(c->avr->state))
			return 1;
	}
	return 0;
}

/* answer every chip's server, waiting up to timeout_ms for one to speak */
static void serve_all(bench_t *b, int timeout_ms)
{
	struct pollfd p[BENCH_MAX_CHIPS];
	int n = 0;
	for (int i = 0; i < b->nchips; i++) {
		chip_t *c = &b->chip[i];
		if (!c->avr->gdb)
			continue;
		struct simavr_gdb_head *h = head_of(c);
		p[n++] = (struct pollfd){ .fd = h->s >= 0 ? h->s : h->listen, .events = POLLIN };
	}
	if (timeout_ms > 0 && n)
		poll(p, (nfds_t)n, timeout_ms);
	for (int i = 0; i < b->nchips; i++)
		if (b->chip[i].avr->gdb)
			service(&b->chip[i], 0);
}

/* wait, answering avr-gdb, until no chip (that can still run) is halted */
static void pause_while_halted(bench_t *b)
{
	enum bench_activity was = watchdog_activity(ACT_GDB_PAUSE);
	double w0 = wall_now();
	while (any_halted(b)) {
		for (int i = 0; i < b->nchips; i++)
			if (b->chip[i].avr->gdb && halted(b->chip[i].avr->state))
				log_waiting(b, &b->chip[i]);
		serve_all(b, GDB_PAUSE_POLL_MS);
	}
	paused_s += wall_now() - w0;
	watchdog_activity(was);
}

void gdb_hold(bench_t *b)
{
	if (any_halted(b))
		pause_while_halted(b);
}

static int breakpoint_at(const struct simavr_gdb_head *h, uint32_t pc)
{
	for (uint32_t i = 0; i < h->breakpoints.len && i < SIMAVR_GDB_WATCH_LIMIT; i++) {
		if (h->breakpoints.points[i].addr == pc)
			return 1;
		if (h->breakpoints.points[i].addr > pc)
			return 0;
	}
	return 0;
}

int gdb_single(const chip_t *c)
{
	const struct simavr_gdb_head *h = (const struct simavr_gdb_head *)c->avr->gdb;
	return h->breakpoints.len > 0 || gs[c->index].stepping;
}

void gdb_poll(bench_t *b, chip_t *c)
{
	/* a running chip hears from avr-gdb only ^C: once a virtual millisecond is
	 * soon enough, and a select() every quantum cost the bench 9x its speed */
	struct gdb_chip *g = &gs[c->index];
	if (c->avr->cycle < g->next_poll_cyc && !halted(c->avr->state))
		return;
	g->next_poll_cyc = c->avr->cycle + GDB_RUN_POLL_CYC;
	service(c, 0);
	if (halted(c->avr->state))
		pause_while_halted(b);
}

void gdb_before_pass(bench_t *b, chip_t *c)
{
	avr_t *avr = c->avr;
	/* the server's own test, where it would stop: a step done, a breakpoint */
	if (avr->state == cpu_StepDone
			|| (avr->state == cpu_Running && breakpoint_at(head_of(c), avr->pc)))
		service(c, 0);
	if (halted(avr->state))
		pause_while_halted(b);
}

void gdb_after_pass(chip_t *c, int executed, int watch_hit)
{
	avr_t *avr = c->avr;
	struct gdb_chip *g = &gs[c->index];
	if (c->status != CHIP_OK)
		return;
	if (watch_hit) {
		/* simavr has sent the stop reply; halt where the pass ended */
		g->resume = avr->state;
		avr->state = cpu_Stopped;
		g->stepping = 0;
	} else if (g->stepping && executed) {
		g->resume = avr->state;
		avr->state = cpu_StepDone;              /* the next call sends the stop reply */
		g->stepping = 0;
	}
}

void gdb_chip_failed(chip_t *c)
{
	if (!c->avr->gdb || head_of(c)->s < 0)
		return;
	/* show avr-gdb where it failed: a stop reply at its pc */
	if (c->avr->state == cpu_Running || c->avr->state == cpu_Sleeping)
		gs[c->index].resume = c->avr->state;
	c->avr->state = cpu_StepDone;
	avr_gdb_processor(c->avr, 0);
}

void gdb_poll_idle(bench_t *b)
{
	if (n_attached)
		serve_all(b, 0);
}

/* --- watchpoints on the I/O registers: simavr reports them for RAM only --- */

static uint8_t io_read_watched(avr_t *avr, avr_io_addr_t addr, void *param)
{
	struct gdb_chip *g = param;
	if (avr->gdb)
		avr_gdb_handle_watchpoints(avr, addr, GDB_ACCESS_READ);
	struct io_orig *o = &g->orig[AVR_DATA_TO_IO(addr)];
	return o->r ? o->r(avr, addr, o->rp) : avr->data[addr];
}

static void io_write_watched(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	struct gdb_chip *g = param;
	if (avr->gdb)
		avr_gdb_handle_watchpoints(avr, addr, GDB_ACCESS_WRITE);
	struct io_orig *o = &g->orig[AVR_DATA_TO_IO(addr)];
	o->w(avr, addr, v, o->wp);
}

/* Every register with a model behind it (the CAN controller's MOb window at
 * 0xD8-0xFA, the timers, the ports, ...) gets a wrapper that reports the access
 * to the gdb server before the model sees it; reads of the others too (they
 * return the register's byte, as simavr does). Writes to registers without a
 * callback are left to simavr (it may raise the register's IRQs there). */
static void wrap_io(chip_t *c)
{
	avr_t *avr = c->avr;
	struct gdb_chip *g = &gs[c->index];
	for (int i = 0; i < MAX_IOs; i++) {
		uint16_t addr = (uint16_t)(i + IO_FIRST_ADDR);
		if (addr == R_SREG_ADDR || addr == R_SPL_ADDR || addr == R_SPH_ADDR || addr > avr->ramend)
			continue;
		g->orig[i] = (struct io_orig){ avr->io[i].r.c, avr->io[i].r.param, avr->io[i].w.c,
				avr->io[i].w.param };
		avr->io[i].r.c = io_read_watched;
		avr->io[i].r.param = g;
		if (avr->io[i].w.c) {
			avr->io[i].w.c = io_write_watched;
			avr->io[i].w.param = g;
		}
	}
}

/* --- attaching --- */

static int inet_listen_fds(int *fds, int cap)
{
	int n = 0;
	for (int fd = 0; fd < 1024 && n < cap; fd++) {
		struct sockaddr_in sa;
		socklen_t l = sizeof sa;
		int acc = 0;
		socklen_t al = sizeof acc;
		if (getsockname(fd, (struct sockaddr *)&sa, &l) == 0 && sa.sin_family == AF_INET
				&& getsockopt(fd, SOL_SOCKET, SO_ACCEPTCONN, &acc, &al) == 0 && acc)
			fds[n++] = fd;
	}
	return n;
}

int gdb_attach(bench_t *b, chip_t *c, int port, int wait, char *err, size_t errlen)
{
	avr_t *avr = c->avr;
	if (c->status != CHIP_OK) {
		snprintf(err, errlen, "%s has %s at t_cyc %llu (%s): avr-gdb cannot attach to a chip "
				"that no longer runs", c->name, c->status == CHIP_HALTED ? "halted" : "crashed",
				(unsigned long long)avr->cycle, c->status_reason);
		return -1;
	}
	if (avr->gdb) {
		snprintf(err, errlen, "%s already has a gdb server, on port %d", c->name,
				gs[c->index].port);
		return -1;
	}
	if (port < 0 || port > 65535) {
		snprintf(err, errlen, "gdb port %d for %s: a TCP port is 0 (any free one) .. 65535",
				port, c->name);
		return -1;
	}
	int ls = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	int one = 1;
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port),
			.sin_addr = { htonl(INADDR_LOOPBACK) } };
	if (ls < 0 || setsockopt(ls, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one)
			|| bind(ls, (struct sockaddr *)&sa, sizeof sa) || listen(ls, GDB_LISTEN_BACKLOG)) {
		int e = errno;
		if (ls >= 0)
			close(ls);
		if (e == EADDRINUSE)
			snprintf(err, errlen, "gdb port %d for %s is in use on 127.0.0.1 (another avr-gdb "
					"server or program listens there): give another, or 0 for any free one",
					port, c->name);
		else
			snprintf(err, errlen, "gdb server for %s on 127.0.0.1:%d: %s", c->name, port,
					strerror(e));
		return -1;
	}
	socklen_t sl = sizeof sa;
	getsockname(ls, (struct sockaddr *)&sa, &sl);
	int before[64], nb = inet_listen_fds(before, 64);

	avr->gdb_port = 0;           /* simavr's own socket: any free port, replaced below */
	int rc = avr_gdb_init(avr);
	int after[64], na = inet_listen_fds(after, 64), simavr_fd = -1;
	for (int i = 0; i < na; i++) {
		int old = 0;
		for (int j = 0; j < nb; j++)
			old |= after[i] == before[j];
		if (!old && after[i] != ls)
			simavr_fd = after[i];
	}
	struct simavr_gdb_head *h = rc == 0 ? (struct simavr_gdb_head *)avr->gdb : NULL;
	if (!h || h->avr != avr || h->listen != simavr_fd || simavr_fd < 0) {
		close(ls);
		snprintf(err, errlen, "%s: simavr's gdb server did not start as this bench knows it "
				"(simavr 1.6's sim_gdb.c)", c->name);
		return -1;
	}
	dup2(ls, simavr_fd);         /* simavr's descriptor now listens on 127.0.0.1:port */
	close(ls);
	/* the lockstep keeps its own loop (lockstep.c) and calls the server itself */
	avr->run = avr_callback_run_raw;
	avr->sleep = avr_callback_sleep_raw;

	struct gdb_chip *g = &gs[c->index];
	memset(g, 0, sizeof *g);
	g->c = c;
	g->port = ntohs(sa.sin_port);
	g->resume = avr->state == cpu_Sleeping ? cpu_Sleeping : cpu_Running;
	wrap_io(c);
	n_attached++;
	if (wait)
		avr->state = cpu_Stopped;
	(void)b;
	return 0;
}
