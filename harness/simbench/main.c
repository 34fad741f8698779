/*
 * main.c - simbench: the six-chip bench of the trigger chain.
 *
 *   simbench [--socket PATH] [--quantum-cyc N] [--pty] [--log FILE]
 *            --gateway ELF --transmitter ELF --rim ELF
 *            [--rim-fl ELF] [--rim-fr ELF] [--rim-rl ELF] [--rim-rr ELF]
 *
 * Without --socket the control protocol runs on stdin/stdout (one client, the
 * harness that started the process); with it, on a Unix socket for any number
 * of clients (make flash-sim). Start-up errors are printed as one line
 * "FATAL msg=..." (stdio mode: on the protocol channel; always: on stderr)
 * and the exit status is 2.
 */
#define _GNU_SOURCE
#include <getopt.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "bench.h"
#include "protocol.h"

#define DEFAULT_QUANTUM_CYC 256     /* 16 us: one IEEE 802.15.4 symbol */

static bench_t the_bench;
static int proto_out = -1;

static void fatal(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));
static void fatal(const char *fmt, ...)
{
	char msg[2048], esc[4200];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	json_escape(esc, sizeof esc, msg, strlen(msg));
	fprintf(stderr, "FATAL msg=%s\n", esc);
	if (proto_out >= 0) {
		dprintf(proto_out, "FATAL msg=%s\n", esc);
	}
	exit(2);
}

/* The register that holds timer n's clock select bits CSn2:0 (bits 2:0), as a
 * data-space address (avr-libc's iom128rfa1.h / iocan128.h + 0x20 for I/O):
 * TCCRnB on the ATmega128RFA1 (each timer chapter's register description);
 * on the AT90CAN128 TCCR0A and TCCR2A hold the clock (its Timer/Counter0 and
 * Timer/Counter2 register descriptions), TCCR1B/TCCR3B as usual. 0: none. */
static unsigned timer_cs_addr(const chip_t *c, char timer)
{
	int can = !strcmp(c->mcu, "at90can128");
	switch (timer) {
	case '0': return can ? 0x44u : 0x45u;
	case '1': return 0x81u;
	case '2': return can ? 0xB0u : 0xB1u;
	case '3': return 0x91u;
	case '4': return can ? 0u : 0xA1u;
	case '5': return can ? 0u : 0x121u;
	default: return 0u;
	}
}

#define TIMER_CS_MASK 0x07u

/* simavr resolves a timer's waveform mode only when its clock starts
 * (avr_timer.c: a TCCRn write that leaves the clock stopped returns before
 * the mode is decoded), so writing OCRn while the clock is stopped - the
 * set-up order of the datasheets and of firmware/common/tick.c: mode, compare
 * value, clock - is reported as "avr_timer_write_ocr-n mode 0 UNSUPPORTED"
 * although the mode is set and the compare value is kept. That one warning,
 * with the clock of that timer really stopped, goes to the log with this
 * reason; with the clock running (a reserved mode) it stays a warn event. */
static int simavr_false_timer_warning(avr_t *avr, const chip_t *c, const char *msg)
{
	const char *tag = "TIMER: avr_timer_write_ocr-";
	const char *p = strstr(msg, tag);
	if (!p || !strstr(msg, " mode 0 UNSUPPORTED"))
		return 0;
	unsigned addr = timer_cs_addr(c, p[strlen(tag)]);
	return addr && addr <= avr->ramend && (avr->data[addr] & TIMER_CS_MASK) == 0;
}

/* simavr's log: errors stop the chip (an invalid opcode, a write to a bad
 * address), warnings become "warn" events, the rest goes to the log */
static void bench_logger(avr_t *avr, const int level, const char *format, va_list ap)
{
	char msg[1024];
	vsnprintf(msg, sizeof msg, format, ap);
	size_t n = strlen(msg);
	while (n && (msg[n - 1] == '\n' || msg[n - 1] == '\r'))
		msg[--n] = 0;
	/* drop simavr's terminal colour escapes */
	char clean[1024];
	size_t o = 0;
	for (size_t i = 0; i < n && o + 1 < sizeof clean; i++) {
		if (msg[i] == 0x1b) {
			while (i < n && msg[i] != 'm')
				i++;
			continue;
		}
		clean[o++] = msg[i];
	}
	clean[o] = 0;
	chip_t *c = avr ? chip_of(avr) : NULL;
	if (c && c->bench == &the_bench && level <= LOG_ERROR) {
		chip_fail(c, CHIP_CRASHED, "%s", clean);
	} else if (c && c->bench == &the_bench && level == LOG_WARNING
			&& simavr_false_timer_warning(avr, c, clean)) {
		if (the_bench.log)
			fprintf(the_bench.log, "simavr[%d]: %s (%s: the timer's clock is stopped, simavr "
					"decodes the mode only when it starts; not a fault)\n", level, clean, c->name);
	} else if (c && c->bench == &the_bench && level == LOG_WARNING) {
		char esc[2100];
		json_escape(esc, sizeof esc, clean, o);
		event_emit(c->bench, avr->cycle, c->index, "warn", "what=simavr msg=%s", esc);
	} else if (the_bench.log) {
		fprintf(the_bench.log, "simavr[%d]: %s\n", level, clean);
	}
}

static void usage(void)
{
	fprintf(stderr,
			"usage: simbench [--socket PATH] [--quantum-cyc N] [--pty] [--log FILE]\n"
			"                --gateway ELF --transmitter ELF --rim ELF\n"
			"                [--rim-fl ELF] [--rim-fr ELF] [--rim-rl ELF] [--rim-rr ELF]\n");
}

int main(int argc, char **argv)
{
	const char *elf[BENCH_MAX_CHIPS] = { 0 };
	const char *socket_path = NULL, *log_path = NULL;
	unsigned long long quantum = DEFAULT_QUANTUM_CYC;
	int with_pty = 0;
	enum { O_SOCKET = 1, O_QUANTUM, O_PTY, O_LOG, O_GW, O_TX, O_RIM, O_FL, O_FR, O_RL, O_RR,
		O_DEAD_HOOK };
	static const struct option opts[] = {
		{ "socket", required_argument, 0, O_SOCKET },
		{ "quantum-cyc", required_argument, 0, O_QUANTUM },
		{ "pty", no_argument, 0, O_PTY },
		{ "log", required_argument, 0, O_LOG },
		{ "gateway", required_argument, 0, O_GW },
		{ "transmitter", required_argument, 0, O_TX },
		{ "rim", required_argument, 0, O_RIM },
		{ "rim-fl", required_argument, 0, O_FL },
		{ "rim-fr", required_argument, 0, O_FR },
		{ "rim-rl", required_argument, 0, O_RL },
		{ "rim-rr", required_argument, 0, O_RR },
		/* for the test that proves the start-up check catches a dead hook */
		{ "test-dead-trx-hook", no_argument, 0, O_DEAD_HOOK },
		{ 0, 0, 0, 0 },
	};
	int o;
	while ((o = getopt_long(argc, argv, "", opts, NULL)) != -1) {
		switch (o) {
		case O_SOCKET: socket_path = optarg; break;
		case O_QUANTUM: {
			char *end;
			quantum = strtoull(optarg, &end, 0);
			if (*end || quantum < 1 || quantum > 1000000) {
				fprintf(stderr, "FATAL msg=\"--quantum-cyc must be 1..1000000 cycles\"\n");
				return 2;
			}
		} break;
		case O_PTY: with_pty = 1; break;
		case O_LOG: log_path = optarg; break;
		case O_GW: elf[0] = optarg; break;
		case O_TX: elf[1] = optarg; break;
		case O_RIM: for (int i = 2; i < 6; i++) if (!elf[i]) elf[i] = optarg; break;
		case O_FL: elf[2] = optarg; break;
		case O_FR: elf[3] = optarg; break;
		case O_RL: elf[4] = optarg; break;
		case O_RR: elf[5] = optarg; break;
		case O_DEAD_HOOK: memhook_disabled_for_test = 1; break;
		default: usage(); return 2;
		}
	}
	if (optind != argc) {
		usage();
		return 2;
	}

	/* stdout belongs to the protocol in stdio mode; simavr prints on it too
	 * ("Starting atmega128rfa1 ..."), so the protocol gets a private copy and
	 * stdout goes to stderr */
	if (!socket_path) {
		proto_out = dup(STDOUT_FILENO);
		dup2(STDERR_FILENO, STDOUT_FILENO);
	} else {
		dup2(STDERR_FILENO, STDOUT_FILENO);
	}
	bench_t *b = &the_bench;
	b->log = stderr;
	if (log_path && !(b->log = fopen(log_path, "a")))
		fatal("cannot open the log file %s", log_path);
	b->stop_on_error = 1;
	avr_global_logger_set(bench_logger);
	lockstep_init(b, quantum);

	char why[1024];
	if (memhook_selftest(b, why, sizeof why))
		fatal("%s", why);
	char err[2048];
	if (board_create(b, elf, with_pty, err, sizeof err))
		fatal("%s", err);
	events_flush_before(b, 0);

	int rc = socket_path ? protocol_serve_socket(b, socket_path)
			: protocol_serve_stdio(b, STDIN_FILENO, proto_out);
	return rc ? 1 : 0;
}
