/*
 * decision_diff.c - the driver of tools/mutation/differential.py: every public
 * function of common/decision.c on the states of a binary file, the results to
 * another, so that a surviving mutant's outputs can be compared with the
 * original's over many states (docs/mutation.md "Differential check").
 *
 *   decision_diff IN OUT      IN: records of 8 float32 (v, a0, gap, v_obst,
 *                             d_obst, d_max, t_dead, t_ramp); OUT: records of
 *                             8 float32 (min_gap, t_min, inevitable, ttc, d_req,
 *                             bound m_corner, bound verdict on the state, the
 *                             bound's v_min)
 * Built with the host library's flags (firmware/Makefile HOST_CFLAGS).
 */
#include <stdio.h>
#include <stdlib.h>

#include "decision.h"

#define IN_FLOATS  8
#define OUT_FLOATS 8

int main(int argc, char **argv)
{
	if (argc != 3) {
		fprintf(stderr, "usage: decision_diff IN OUT\n");
		return 2;
	}
	FILE *in = fopen(argv[1], "rb");
	FILE *out = fopen(argv[2], "wb");
	if (!in || !out) {
		fprintf(stderr, "decision_diff: cannot open %s\n", !in ? argv[1] : argv[2]);
		return 2;
	}
	float r[IN_FLOATS];
	while (fread(r, sizeof r, 1, in) == 1) {
		decision_state_t s = { .v_mps = r[0], .a0_mps2 = r[1], .gap_m = r[2],
				       .v_obst_mps = r[3], .d_obst_mps2 = r[4] };
		decision_cal_t cal = { .d_max_mps2 = r[5], .t_dead_s = r[6], .t_ramp_s = r[7] };
		decision_result_t res;
		decision_bound_t b;
		decision_min_gap(&s, &cal, &res);
		decision_bound_prepare(&s, &cal, &b);
		float o[OUT_FLOATS] = { res.min_gap_m, res.t_min_s, (float)res.inevitable,
					decision_ttc_s(&s), decision_d_req_mps2(&s), b.m_corner_m,
					(float)decision_bound_inevitable(&b, &s), b.v_min_mps };
		if (fwrite(o, sizeof o, 1, out) != 1) {
			fprintf(stderr, "decision_diff: write failed\n");
			return 1;
		}
	}
	return fclose(out) == 0 ? 0 : 1;
}
