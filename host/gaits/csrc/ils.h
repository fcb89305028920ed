/* ils.h - the MILP incumbent's iterated local search in C (host/gaits/heuristic.py).
 *
 * The same neighbourhood, scored the same way, as the numpy reference `_Search`:
 * insert, remove, replace, Or-opt of runs of 1-3 states (either direction) and
 * asymmetric 2-opt, best improvement with the first of equal gains in the
 * reference's order, each move scored exactly on cost(J) = a.J - b.|J|.
 * Built as build/host/libmanduca_ils.so and called through ctypes
 * (host/gaits/native.py). No heap: every buffer is on the stack, bounded by
 * ILS_MAX_K, and every loop is bounded.
 *
 * T is (axes, k, k) row-major: T[L*k*k + i*k + j] is axis L's reward of i -> j; a
 * and b have `axes` weights (b >= 0). --per-second searches cost - lam.D with the
 * cycle times D as a fourth axis (a = -lam, b = 0).
 * Circuits are arrays of distinct state indices, at least two.
 */
#ifndef MANDUCA_ILS_H
#define MANDUCA_ILS_H

#include <stdint.h>

#define ILS_MAX_K 128
#define ILS_MAX_AXES 4 /* x, y, theta, and the cycle time of --per-second */
#define ILS_VERSION 2

enum {
    ILS_EBADK = -1,     /* k outside [2, ILS_MAX_K] */
    ILS_EBADSTART = -2, /* a start is not a circuit of distinct states in [0, k) */
    ILS_EBADARG = -3,   /* a count, capacity or number of axes out of range */
};

/* Counters of one ils_run, in this order in the stats array (moves made, local
 * searches, kicks, circuits of the best cost left out of a full pool). */
enum { ILS_STAT_MOVES, ILS_STAT_SEARCHES, ILS_STAT_KICKS, ILS_STAT_POOL_FULL, ILS_NSTATS };

int ils_version(void);

/* Best-improvement local search from c[0..n) in place (c has room for k states), at
 * most max_moves moves, none after budget_s seconds (< 0: no limit). Returns the
 * circuit's new length, or a negative ILS_E* code. */
int ils_local_search(int k, int axes, const double *T, const double *a, const double *b,
                     int32_t *c, int n, int max_moves, double budget_s);

/* The search of heuristic.best_circuit after its cycle covers:
 *  - each start (starts: n_starts circuits back to back, start_len their lengths,
 *    in the caller's order) is local-searched, the one of the best patched cost
 *    first; with no start, one random permutation of the k states;
 *  - then `restarts` iterated searches: from the best searched starts (at most
 *    restarts - 1 of them), the rest from random permutations; each `rounds`
 *    kicks (double bridge, a few states dropped, or a run reversed), each kick
 *    local-searched and taken when it costs no less;
 *  - every circuit of the best cost seen goes in the pool, canonical rotation
 *    (smallest state first), distinct, at most pool_cap (pool: pool_cap rows of
 *    k states, pool_len their lengths; the ones past pool_cap are counted in
 *    stats, not kept).
 * budget_s < 0: no time limit; else no move, kick or start after that many seconds
 * (the first start's search stops too). Returns the pool size (>= 1) and the best
 * cost in *best_cost, or a negative ILS_E* code. stats: ILS_NSTATS counters. */
int ils_run(int k, int axes, const double *T, const double *a, const double *b,
            const int32_t *starts, const int32_t *start_len, int n_starts,
            int restarts, int rounds, int max_moves, uint64_t seed, double budget_s,
            int32_t *pool, int32_t *pool_len, int pool_cap, double *best_cost,
            int64_t *stats);

#endif
