/* bnb.h - exact gait search by branch and bound on Lagrangian assignment bounds
 * (host/gaits/bnb.py puts the searches together).
 *
 * The problem: the best elementary circuits c of the complete digraph on k states by
 * cost(c) = a.J - b.|J| (J_L = the sum of T_L over c's arcs, b >= 0), within a region
 * (arcs forbidden or forced, states banned or required, at most max_len arcs, a side
 * constraint side_lo <= sum of side(i, j) over c's arcs <= side_hi, some circuits
 * excluded).
 *
 * Bound: -b_L |J_L| <= lam_L J_L for every |lam_L| <= b_L, and a circuit with the
 * other states left out (self-loops of weight 0) is one assignment of the k rows to
 * the k columns. So for any such lam, and mu >= 0 on the length,
 *     max over assignments of  sum_ij [ (a + lam).T_ij - mu ] x_ij  +  mu max_len
 * bounds the cost of every circuit of the region; the side constraint's two sides
 * enter the same way, each with its multiplier >= 0. Each node lowers it by
 * subgradient steps on (lam, mu); a child starts from its parent's assignment and duals, and
 * needs one shortest augmenting path (the arc it excludes was in that assignment). Each
 * step starts from the step before's assignment: the row potentials are reduced on the
 * old column potentials and only the rows whose entry is no longer tight are assigned
 * again (K = 64: a fifth of the shortest paths of a solve from scratch).
 *
 * Branching (Carpaneto and Toth's subtour partition): a cycle S of the node's cover
 * with free arcs f_1..f_m gives the children "f_q excluded, f_1..f_{q-1} forced";
 * they split every circuit of the node other than S, which is a candidate itself.
 *
 * The answer is a pool of at most pool_cap circuits, the best first by cost and, for
 * costs within tol (relative to max(1, |cost|)), by the enumeration's tie-break: fewer
 * arcs, then the canonical rotation's sequence (smallest state first), smaller first.
 * A node is pruned when its bound is below  margin + (the pool's last cost when the
 * pool is full, else floor). With integral data, margin = 1 - eps proves the pool's
 * costs (what ties with the last may be missing); margin = -eps finds the ties too:
 * a negative margin also keeps what is within tol of that cost (tol * max(1, |cost|)),
 * so every circuit that ties with it is in reach, whatever the scale of the data.
 *
 * Host code (ctypes): the DFS frames are one heap block, grown with the depth (at
 * most one level per arc); every loop is bounded.
 */
#ifndef MANDUCA_BNB_H
#define MANDUCA_BNB_H

#include <stdint.h>

#define BNB_MAX_K 128
#define BNB_MAX_AXES 4 /* x, y, theta, and --per-second's cycle time (a = -rate, b = 0) */
#define BNB_VERSION 2
#define BNB_EXCLUDE_MAX 512 /* circuits kept out of the pool, at most */

enum {
    BNB_EBADK = -1,   /* k outside [2, BNB_MAX_K] */
    BNB_EBADARG = -2, /* axes, weights, max_len, a count, or a circuit out of range */
    BNB_ENOMEM = -3,  /* the DFS frames could not be allocated */
    BNB_EREGION = -4, /* a circuit handed in as the pool is outside the region */
};

/* Outcome (return value >= 0). */
enum {
    BNB_DONE = 0,  /* the search is complete: the pool is proven (see margin) */
    BNB_LIMIT = 2, /* time or node limit: the pool is what was found, *bound open */
};

/* Counters, in this order in the stats array. */
enum { BNB_STAT_NODES, BNB_STAT_APS, BNB_STAT_AUGMENTS, BNB_STAT_PRUNED_FIRST,
       BNB_STAT_MAX_DEPTH, BNB_NSTATS };

/* flags */
enum {
    /* a yes/no question: stop when the first circuit enters the pool */
    BNB_STOP_FIRST = 1,
};

int bnb_version(void);

/* T: (axes, k, k) row-major, a and b: axes weights (b >= 0).
 * region: k*k bytes; off the diagonal 1 = arc forbidden; on the diagonal 0 free,
 *   1 = state banned, 2 = state required.
 * forced: k entries, forced[i] = j forces the arc i -> j, -1 none.
 * side: NULL (none) or k*k finite weights (the diagonal unused); side_lo <= side_hi,
 *   either may be infinite (that side is then free).
 * exclude / exclude_len / n_exclude: circuits (back to back, any rotation) that never
 *   enter the pool.
 * pool (pool_cap rows of k states) / pool_len / pool_cost / *pool_n: in, circuits of
 *   the region to start from (an incumbent); out, the answer, best first, canonical.
 * floor: a circuit costs at least floor (within tol) to enter the pool.
 * budget_s < 0 and max_nodes <= 0: no limit. *bound: with BNB_LIMIT, an upper bound on
 * the cost of every circuit of the region not in the pool. stats: BNB_NSTATS counters.
 */
int bnb_search(int k, int axes, const double *T, const double *a, const double *b,
               const uint8_t *region, const int32_t *forced, int max_len,
               const double *side, double side_lo, double side_hi,
               const int32_t *exclude, const int32_t *exclude_len, int n_exclude,
               int32_t *pool, int32_t *pool_len, double *pool_cost, int pool_cap,
               int32_t *pool_n, double floor, double margin, double tol, int flags,
               double budget_s, int64_t max_nodes, double *bound, int64_t *stats);

#endif
