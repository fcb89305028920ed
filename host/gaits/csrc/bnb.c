/* bnb.c - see bnb.h. */
#define _POSIX_C_SOURCE 200809L
#include "bnb.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* Subgradient steps per node: at most SUBGRAD_ITERS, stopping after SUBGRAD_STALL
 * without a lower bound; the Polyak step aims TARGET_BELOW under the pruning
 * threshold. Measured (K = 32 seeds 0-3, K = 64 seed 0): 60/15 steps took fewer nodes
 * and more time, 12/4 the reverse; a target 1 or 2 below, more nodes. */
#define SUBGRAD_ITERS 24
#define SUBGRAD_STALL 6
#define TARGET_BELOW 0.5
#define CLOCK_EVERY 64 /* nodes between two looks at the clock */
#define BNB_MAX_EXCLUDE BNB_EXCLUDE_MAX
/* The relaxed rows, each  sum_ij w_r(i, j) x_ij <= rhs_r  with a multiplier mu_r >= 0:
 * the length (w = 1, rhs = max_len), the side constraint's upper and lower sides
 * (w = side and rhs = side_hi; w = -side and rhs = -side_lo). */
enum { ROW_LEN, ROW_HI, ROW_LO, NROWS };

typedef struct {
    double *u, *v; /* row and column potentials, 1-indexed (e-maxx's Hungarian) */
    int32_t *p;    /* p[j] = row assigned to column j (1-indexed), 0 none */
} Ap;

typedef struct {
    Ap ap;
    double lam[BNB_MAX_AXES], mu[NROWS], f; /* multipliers of the best bound, and it */
    int32_t *fi, *fj;                /* free arcs of the branching cycle */
    int m, q;                        /* children (arcs, or 2 for a state); started */
    int sb;                          /* the state branched on (required, banned), -1 */
} Frame;

typedef struct {
    int k, axes, max_len, flags, stop;
    int use_row[NROWS];
    double rhs[NROWS];
    const double *T, *side; /* side: k*k weights of the side constraint, or NULL */
    double side_lo, side_hi;
    double a[BNB_MAX_AXES], b[BNB_MAX_AXES];
    double floor, margin, tol;
    double mu_max[NROWS]; /* above them every arc costs more than a cycle could gain */
    uint8_t *forb; /* k*k counters: arc excluded (by the region or the branching) */
    uint8_t banned[BNB_MAX_K], required[BNB_MAX_K];
    int32_t rowf[BNB_MAX_K], colf[BNB_MAX_K]; /* forced successor / predecessor, -1 */
    int n_forced, n_required;
    double *W; /* k*k weights at wlam, wmu (the assignment maximises them) */
    double wlam[BNB_MAX_AXES], wmu[NROWS];
    int w_valid;
    /* k*k: pen is 0 on the allowed arcs and INFINITY on the others (kept by touch() as
     * the region changes), A = pen - W the assignment costs (kept by
     * set_weights() and touch()), so the shortest paths' inner loop has no test */
    double *A, *pen;
    /* the pool, best first */
    int32_t *pool, *plen;
    double *pcost;
    int pn, pcap;
    const int32_t *excl_len;
    const int32_t *excl_at[BNB_MAX_EXCLUDE];
    int n_excl;
    /* Dijkstra scratch */
    double minv[BNB_MAX_K + 1];
    int32_t way[BNB_MAX_K + 1];
    int64_t stats[BNB_NSTATS];
    struct timespec t0;
} Ctx;

int bnb_version(void) { return BNB_VERSION; }

static double elapsed(const Ctx *c)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - c->t0.tv_sec) + 1e-9 * (double)(t.tv_nsec - c->t0.tv_nsec);
}

static int allowed(const Ctx *c, int i, int j)
{
    if (i == j)
        return !c->required[i] && c->rowf[i] < 0 && c->colf[i] < 0;
    if (c->forb[i * c->k + j] || c->banned[i] || c->banned[j])
        return 0;
    if (c->rowf[i] >= 0 && c->rowf[i] != j)
        return 0;
    return c->colf[j] < 0 || c->colf[j] == i;
}

static void set_weights(Ctx *c, const double *lam, const double *mu)
{
    if (c->w_valid && memcmp(c->wmu, mu, sizeof c->wmu) == 0 &&
        memcmp(c->wlam, lam, sizeof c->wlam) == 0)
        return;
    const int k = c->k, kk = k * k;
    /* the rows' share of an arc's weight: -mu_len - (mu_hi - mu_lo) side(e) */
    const double per_arc = c->use_row[ROW_LEN] ? -mu[ROW_LEN] : 0.0;
    const double per_side = (c->use_row[ROW_HI] ? -mu[ROW_HI] : 0.0) +
                            (c->use_row[ROW_LO] ? mu[ROW_LO] : 0.0);
    _Static_assert(BNB_MAX_AXES == 4, "set_weights sums four axes");
    /* one pass for up to four axes (the missing ones add 0 * T_0, which changes nothing),
     * the sums in the order of the axes */
    double cf[BNB_MAX_AXES] = {0.0};
    const double *TL[BNB_MAX_AXES];
    for (int L = 0; L < BNB_MAX_AXES; L++) {
        cf[L] = L < c->axes ? c->a[L] + lam[L] : 0.0;
        TL[L] = c->T + (L < c->axes ? (size_t)L * (size_t)kk : 0);
    }
    const double *sd = c->side && per_side != 0.0 ? c->side : c->T; /* T: times 0 */
    const double ps = c->side && per_side != 0.0 ? per_side : 0.0;
    double *restrict W = c->W;
    const double *restrict T0 = TL[0], *restrict T1 = TL[1], *restrict T2 = TL[2],
                           *restrict T3 = TL[3], *restrict S = sd;
    for (int e = 0; e < kk; e++)
        W[e] = (per_arc + ps * S[e]) + cf[0] * T0[e] + cf[1] * T1[e] + cf[2] * T2[e] +
               cf[3] * T3[e];
    for (int i = 0; i < k; i++)
        c->W[i * k + i] = 0.0;
    for (int e = 0; e < kk; e++)
        c->A[e] = c->pen[e] - c->W[e];
    memcpy(c->wlam, lam, sizeof c->wlam);
    memcpy(c->wmu, mu, sizeof c->wmu);
    c->w_valid = 1;
}

static void touch_arc(Ctx *c, int e, int allow)
{
    c->pen[e] = allow ? 0.0 : INFINITY;
    if (c->w_valid)
        c->A[e] = c->pen[e] - c->W[e];
}

/* The region changed in row i and column j (a forced or excluded arc i -> j, or a state
 * i = j visited or left out): their arcs' pen and A again. */
static void touch(Ctx *c, int i, int j)
{
    const int k = c->k;
    for (int t = 0; t < k; t++) {
        touch_arc(c, i * k + t, allowed(c, i, t));
        touch_arc(c, t * k + j, allowed(c, t, j));
    }
}

/* One shortest augmenting path for row `row` (1-indexed) on the allowed arcs, costs
 * A = pen - W (the reduced costs A - u - v are >= 0): Dijkstra from the row, the
 * potentials moved once at the end (each column reached at distance d by D - d, D the
 * free column's distance). Returns 0 when no allowed assignment exists. */
static int augment(Ctx *c, Ap *ap, int row)
{
    const int n = c->k;
    /* the columns not yet reached, in increasing order (the first least one is taken),
     * and those reached (0: the root) with their distances */
    int32_t todo[BNB_MAX_K], done[BNB_MAX_K + 1];
    double dist[BNB_MAX_K + 1];
    int nt = n, nd = 0;
    for (int j = 1; j <= n; j++) {
        todo[j - 1] = j;
        c->minv[j] = INFINITY;
        c->way[j] = 0;
    }
    ap->p[0] = row;
    int j0 = 0;
    double d0 = 0.0;
    for (int guard = 0; guard <= n; guard++) { /* each round reaches a new column */
        done[nd] = j0;
        dist[nd++] = d0;
        const int i0 = ap->p[j0];
        const double *arow = c->A + (size_t)(i0 - 1) * (size_t)n, base = d0 - ap->u[i0];
        double best = INFINITY;
        int at = -1;
        for (int t = 0; t < nt; t++) {
            const int j = todo[t];
            const double cur = (arow[j - 1] - ap->v[j]) + base; /* INFINITY: not allowed */
            if (cur < c->minv[j]) {
                c->minv[j] = cur;
                c->way[j] = j0;
            }
            if (c->minv[j] < best) {
                best = c->minv[j];
                at = t;
            }
        }
        if (at < 0 || best == INFINITY)
            return 0;
        j0 = todo[at];
        d0 = best;
        memmove(todo + at, todo + at + 1, sizeof(int32_t) * (size_t)(nt - at - 1));
        nt--;
        if (ap->p[j0] == 0)
            break;
    }
    for (int t = 0; t < nd; t++) {
        const double up = d0 - dist[t];
        ap->u[ap->p[done[t]]] += up;
        ap->v[done[t]] -= up;
    }
    if (ap->p[j0] != 0)
        return 0;
    for (int guard = 0; guard <= n && j0; guard++) {
        const int j1 = c->way[j0];
        ap->p[j0] = ap->p[j1];
        j0 = j1;
    }
    c->stats[BNB_STAT_AUGMENTS]++;
    return 1;
}

static int solve_full(Ctx *c, Ap *ap)
{
    const int n = c->k;
    for (int j = 0; j <= n; j++) {
        ap->u[j] = 0.0;
        ap->v[j] = 0.0;
        ap->p[j] = 0;
    }
    c->stats[BNB_STAT_APS]++;
    for (int i = 1; i <= n; i++)
        if (!augment(c, ap, i))
            return 0;
    return 1;
}

/* The assignment in ap, solved at other weights, solved again at the current ones by a
 * row reduction on the old column potentials: each row's potential becomes its least
 * reduced cost, so that every arc's is >= 0; a row keeps its entry when that is still
 * tight, takes its least column when it lost its entry and that column is free, and is
 * otherwise assigned again by one shortest path. A subgradient step moves the weights a
 * little, so most rows keep their entry. Returns 0 when no assignment exists. */
static int resolve(Ctx *c, Ap *ap)
{
    const int n = c->k;
    int32_t rows[BNB_MAX_K], col[BNB_MAX_K + 1], least[BNB_MAX_K];
    int m = 0;
    c->stats[BNB_STAT_APS]++;
    for (int j = 1; j <= n; j++)
        col[ap->p[j]] = j; /* p is a full assignment: col is its inverse */
    for (int i = 1; i <= n; i++) {
        const double *arow = c->A + (size_t)(i - 1) * (size_t)n;
        double lo = INFINITY;
        int at = 0;
        for (int j = 1; j <= n; j++) {
            const double r = arow[j - 1] - ap->v[j];
            if (r < lo) {
                lo = r;
                at = j;
            }
        }
        if (lo == INFINITY)
            return 0;
        ap->u[i] = lo;
        const int j = col[i]; /* kept when it is the least, as computed (INFINITY: not allowed) */
        if (arow[j - 1] - ap->v[j] != lo) {
            ap->p[j] = 0;
            least[m] = at;
            rows[m++] = i;
        }
    }
    int left = 0;
    for (int t = 0; t < m; t++) {
        if (ap->p[least[t]] == 0)
            ap->p[least[t]] = rows[t]; /* tight (u = its reduced cost) and free */
        else
            rows[left++] = rows[t];
    }
    for (int t = 0; t < left; t++)
        if (!augment(c, ap, rows[t]))
            return 0;
    return 1;
}

static void successor(const Ctx *c, const Ap *ap, int32_t *succ)
{
    for (int j = 1; j <= c->k; j++)
        succ[ap->p[j] - 1] = j - 1;
}

static double circuit_cost(const Ctx *c, const int32_t *cyc, int len)
{
    const int k = c->k, kk = k * k;
    double cost = 0.0;
    for (int L = 0; L < c->axes; L++) {
        double s = 0.0;
        for (int t = 0; t < len; t++)
            s += c->T[L * kk + cyc[t] * k + cyc[(t + 1) % len]];
        cost += c->a[L] * s - c->b[L] * fabs(s);
    }
    return cost;
}

/* Within the side constraint (and the length cap)? */
static int side_ok(const Ctx *c, const int32_t *cyc, int len)
{
    if (len > c->max_len)
        return 0;
    if (!c->side)
        return 1;
    double s = 0.0;
    for (int t = 0; t < len; t++)
        s += c->side[cyc[t] * c->k + cyc[(t + 1) % len]];
    const double eps = 1e-12 * fmax(1.0, fabs(s));
    return s <= c->side_hi + eps && s >= c->side_lo - eps;
}

/* canonical rotation of cyc into out */
static void canonical(const int32_t *cyc, int len, int32_t *out)
{
    int m = 0;
    for (int t = 1; t < len; t++)
        if (cyc[t] < cyc[m])
            m = t;
    for (int t = 0; t < len; t++)
        out[t] = cyc[(m + t) % len];
}

/* key(x) < key(y): fewer arcs, then the canonical sequence (both canonical) */
static int key_less(const int32_t *x, int nx, const int32_t *y, int ny)
{
    if (nx != ny)
        return nx < ny;
    for (int t = 0; t < nx; t++)
        if (x[t] != y[t])
            return x[t] < y[t];
    return 0;
}

static void force(Ctx *c, int i, int j, int on)
{
    c->rowf[i] = on ? j : -1;
    c->colf[j] = on ? i : -1;
    c->n_forced += on ? 1 : -1;
    touch(c, i, j);
}

static double tie_abs(const Ctx *c, double x) { return c->tol * fmax(1.0, fabs(x)); }

static int same_circuit(const int32_t *can, int len, const int32_t *other, int olen)
{
    int32_t oc[BNB_MAX_K];
    if (len != olen)
        return 0;
    canonical(other, olen, oc);
    return memcmp(can, oc, sizeof(int32_t) * (size_t)len) == 0;
}

/* x ranks before y: a higher cost, or a tie and a smaller key */
static int ranks_before(const Ctx *c, double cx, const int32_t *x, int nx,
                        double cy, const int32_t *y, int ny)
{
    const double t = tie_abs(c, fmax(fabs(cx), fabs(cy)));
    if (cx > cy + t)
        return 1;
    if (cx < cy - t)
        return 0;
    return key_less(x, nx, y, ny);
}

static double threshold(const Ctx *c)
{
    const double base = c->pn == c->pcap ? c->pcost[c->pcap - 1] : c->floor;
    /* ties wanted (margin < 0): a circuit within the tie tolerance of base ties with it */
    return base + c->margin - (c->margin < 0.0 && isfinite(base) ? tie_abs(c, base) : 0.0);
}

static void offer(Ctx *c, const int32_t *cyc, int len)
{
    int32_t can[BNB_MAX_K];
    const int k = c->k;
    const double cost = circuit_cost(c, cyc, len);
    if (cost < c->floor - tie_abs(c, c->floor))
        return;
    canonical(cyc, len, can);
    if (c->pn == c->pcap && !ranks_before(c, cost, can, len, c->pcost[c->pn - 1],
                                          c->pool + (size_t)(c->pn - 1) * (size_t)k,
                                          c->plen[c->pn - 1]))
        return;
    for (int e = 0; e < c->n_excl; e++)
        if (same_circuit(can, len, c->excl_at[e], c->excl_len[e]))
            return;
    int at = c->pn;
    for (int q = 0; q < c->pn; q++) {
        const int32_t *row = c->pool + (size_t)q * (size_t)k;
        if (c->plen[q] == len && memcmp(row, can, sizeof(int32_t) * (size_t)len) == 0)
            return; /* already in */
        if (at == c->pn && ranks_before(c, cost, can, len, c->pcost[q], row, c->plen[q]))
            at = q;
    }
    const int n = c->pn < c->pcap ? c->pn + 1 : c->pcap;
    for (int q = n - 1; q > at; q--) {
        memcpy(c->pool + (size_t)q * (size_t)k, c->pool + (size_t)(q - 1) * (size_t)k,
               sizeof(int32_t) * (size_t)k);
        c->plen[q] = c->plen[q - 1];
        c->pcost[q] = c->pcost[q - 1];
    }
    memcpy(c->pool + (size_t)at * (size_t)k, can, sizeof(int32_t) * (size_t)len);
    c->plen[at] = len;
    c->pcost[at] = cost;
    c->pn = n;
    if (c->flags & BNB_STOP_FIRST)
        c->stop = 1;
}

/* The cover's cycles: offer the valid ones; a fully forced cycle ends the node
 * (*closed: the only circuit left is that one); the cycle with the fewest free arcs
 * goes to fi/fj. Returns their number (-1 when closed or no cycle). */
static int scan(Ctx *c, const Ap *ap, int32_t *fi, int32_t *fj, int *closed)
{
    const int k = c->k;
    int32_t succ[BNB_MAX_K], cyc[BNB_MAX_K];
    uint8_t seen[BNB_MAX_K];
    successor(c, ap, succ);
    memset(seen, 0, (size_t)k);
    int best_m = -1;
    *closed = 0;
    for (int s = 0; s < k; s++) {
        if (seen[s] || succ[s] == s) {
            seen[s] = 1;
            continue;
        }
        int len = 0, forced = 0, req = 0, v = s;
        while (!seen[v] && len < k) {
            seen[v] = 1;
            cyc[len++] = v;
            forced += c->rowf[v] >= 0;
            req += c->required[v];
            v = succ[v];
        }
        const int free_arcs = len - forced;
        if (forced == c->n_forced && req == c->n_required && side_ok(c, cyc, len))
            offer(c, cyc, len);
        if (free_arcs == 0) {
            *closed = 1;
            return -1;
        }
        if (best_m < 0 || free_arcs < best_m) {
            best_m = 0;
            for (int t = 0; t < len; t++)
                if (c->rowf[cyc[t]] < 0) {
                    fi[best_m] = cyc[t];
                    fj[best_m] = cyc[(t + 1) % len];
                    best_m++;
                }
        }
    }
    return best_m;
}

/* The bound of an assignment at the current weights; g gets its axis sums, gr the
 * slack rhs_r - (its row activity) of each relaxed row in use (0 otherwise). */
static double bound_of(const Ctx *c, const Ap *ap, double *g, double *gr)
{
    const int k = c->k, kk = k * k;
    double f = 0.0;
    for (int L = 0; L < c->axes; L++)
        g[L] = 0.0;
    int n = 0;
    double side = 0.0;
    for (int j = 1; j <= k; j++) {
        const int i = ap->p[j] - 1, e = i * k + (j - 1);
        if (i == j - 1)
            continue;
        f += c->W[e];
        n++;
        for (int L = 0; L < c->axes; L++)
            g[L] += c->T[L * kk + e];
        if (c->side)
            side += c->side[e];
    }
    const double act[NROWS] = {(double)n, side, -side}; /* each row's activity */
    for (int r = 0; r < NROWS; r++) {
        gr[r] = c->use_row[r] ? c->rhs[r] - act[r] : 0.0;
        if (c->use_row[r])
            f += c->wmu[r] * c->rhs[r];
    }
    return f;
}

static void ap_copy(const Ctx *c, Ap *dst, const Ap *src)
{
    const size_t n = (size_t)c->k + 1;
    memcpy(dst->u, src->u, n * sizeof(double));
    memcpy(dst->v, src->v, n * sizeof(double));
    memcpy(dst->p, src->p, n * sizeof(int32_t));
}

/* Bound a node whose F->ap is solved at F->lam, F->mu: subgradient steps lower it,
 * F keeps the best. Returns 1 when the node is pruned (or closed, or empty). */
static int lower(Ctx *c, Frame *F, Ap *work)
{
    double g[BNB_MAX_AXES], gr[NROWS];
    int32_t fi[BNB_MAX_K], fj[BNB_MAX_K];
    int closed;
    set_weights(c, F->lam, F->mu);
    F->f = bound_of(c, &F->ap, g, gr);
    (void)scan(c, &F->ap, fi, fj, &closed);
    if (closed || F->f < threshold(c)) {
        c->stats[BNB_STAT_PRUNED_FIRST]++;
        return 1;
    }
    double lam[BNB_MAX_AXES], mu[NROWS], f = F->f;
    memcpy(lam, F->lam, sizeof lam);
    memcpy(mu, F->mu, sizeof mu);
    int stall = 0;
    ap_copy(c, work, &F->ap); /* each step starts from the last one's assignment */
    for (int it = 0; it < SUBGRAD_ITERS && stall < SUBGRAD_STALL && !c->stop; it++) {
        double gg = 0.0;
        for (int r = 0; r < NROWS; r++)
            gg += gr[r] * gr[r];
        for (int L = 0; L < c->axes; L++)
            if (c->b[L] > 0)
                gg += g[L] * g[L];
        if (gg <= 0.0)
            break; /* a zero subgradient: these multipliers are optimal */
        /* Polyak's step towards just under the threshold (none yet: 10% down) */
        const double thr = threshold(c);
        const double target = isfinite(thr) ? thr - TARGET_BELOW : f - 1.0 - 0.1 * fabs(f);
        const double step = (f - target) / gg;
        for (int L = 0; L < c->axes; L++)
            if (c->b[L] > 0)
                lam[L] = fmin(c->b[L], fmax(-c->b[L], lam[L] - step * g[L]));
        for (int r = 0; r < NROWS; r++)
            if (c->use_row[r])
                mu[r] = fmin(c->mu_max[r], fmax(0.0, mu[r] - step * gr[r]));
        set_weights(c, lam, mu);
        if (!resolve(c, work))
            return 1; /* no assignment at all: the region is empty */
        f = bound_of(c, work, g, gr);
        (void)scan(c, work, fi, fj, &closed);
        if (f < F->f) {
            F->f = f;
            memcpy(F->lam, lam, sizeof lam);
            memcpy(F->mu, mu, sizeof mu);
            ap_copy(c, &F->ap, work);
            stall = 0;
        } else {
            stall++;
        }
        if (F->f < threshold(c))
            return 1;
    }
    return 0;
}

/* What a node not pruned branches on: a cycle of its cover (the one with the fewest
 * free arcs), or, when the cover is all self-loops, the first undecided state (visited
 * or not). Returns 0 when there is nothing left to split. */
static int prepare(Ctx *c, Frame *F)
{
    int closed;
    F->q = 0;
    F->sb = -1;
    F->m = scan(c, &F->ap, F->fi, F->fj, &closed);
    if (closed) {
        F->m = 0;
        return 0;
    }
    if (F->m < 0) {
        F->m = 0;
        for (int s = 0; s < c->k; s++)
            if (!c->banned[s] && !c->required[s] && c->rowf[s] < 0 && c->colf[s] < 0) {
                F->sb = s;
                F->m = 2;
                break;
            }
    }
    return F->m > 0;
}

/* The parent's assignment in a child: the entries the child no longer allows are
 * dropped and their rows assigned again (one shortest path each). */
static int repair(Ctx *c, Ap *ap)
{
    int32_t rows[BNB_MAX_K];
    int n = 0;
    for (int j = 1; j <= c->k; j++) {
        const int i = ap->p[j];
        if (i && !allowed(c, i - 1, j - 1)) {
            ap->p[j] = 0;
            rows[n++] = i;
        }
    }
    for (int t = 0; t < n; t++)
        if (!augment(c, ap, rows[t]))
            return 0;
    return 1;
}

static void mark_state(Ctx *c, int s, int child, int on)
{
    if (child == 0) {
        c->required[s] = (uint8_t)on;
        c->n_required += on ? 1 : -1;
    } else {
        c->banned[s] = (uint8_t)on;
    }
    touch(c, s, s);
}

static int valid_cycle(int k, const int32_t *cyc, int len)
{
    uint8_t seen[BNB_MAX_K];
    if (len < 2 || len > k)
        return 0;
    memset(seen, 0, (size_t)k);
    for (int t = 0; t < len; t++) {
        if (cyc[t] < 0 || cyc[t] >= k || seen[cyc[t]])
            return 0;
        seen[cyc[t]] = 1;
    }
    return 1;
}

static int in_region(const Ctx *c, const int32_t *cyc, int len)
{
    uint8_t on[BNB_MAX_K];
    memset(on, 0, (size_t)c->k);
    if (!side_ok(c, cyc, len))
        return 0;
    for (int t = 0; t < len; t++) {
        const int i = cyc[t], j = cyc[(t + 1) % len];
        if (!allowed(c, i, j))
            return 0;
        on[i] = 1;
    }
    for (int i = 0; i < c->k; i++)
        if ((c->required[i] || c->rowf[i] >= 0) && !on[i])
            return 0;
    return 1;
}

/* Frames for depths 0..need-1, grown by doubling (the pointers are set again). */
static int grow(Ctx *c, Frame **fr, double **dblk, int32_t **iblk, size_t *cap, size_t need)
{
    if (need <= *cap)
        return 1;
    size_t ncap = *cap ? *cap : 64;
    while (ncap < need)
        ncap *= 2;
    const size_t n1 = (size_t)c->k + 1, ni = n1 + 2 * (size_t)c->k;
    Frame *nf = realloc(*fr, ncap * sizeof(Frame));
    if (!nf)
        return 0;
    *fr = nf;
    double *nd = realloc(*dblk, ncap * 2 * n1 * sizeof(double));
    if (!nd)
        return 0;
    *dblk = nd;
    int32_t *nn = realloc(*iblk, ncap * ni * sizeof(int32_t));
    if (!nn)
        return 0;
    *iblk = nn;
    *cap = ncap;
    for (size_t d = 0; d < ncap; d++) {
        nf[d].ap.u = nd + d * 2 * n1;
        nf[d].ap.v = nd + d * 2 * n1 + n1;
        nf[d].ap.p = nn + d * ni;
        nf[d].fi = nf[d].ap.p + n1;
        nf[d].fj = nf[d].fi + c->k;
    }
    return 1;
}

/* Region and pool in, or a BNB_E* code. */
static int setup(Ctx *c, const double *a, const double *b, const uint8_t *region,
                 const int32_t *forced, const int32_t *exclude, const int32_t *exclude_len,
                 int n_exclude, int32_t *pool, int32_t *pool_len, int pool_n)
{
    const int k = c->k;
    double mu_max = 1.0;
    for (int L = 0; L < c->axes; L++) {
        if (!(b[L] >= 0.0) || !isfinite(a[L]) || !isfinite(b[L]))
            return BNB_EBADARG;
        c->a[L] = a[L];
        c->b[L] = b[L];
        double hi = 0.0;
        for (int e = 0; e < k * k; e++) {
            if (!isfinite(c->T[L * k * k + e]))
                return BNB_EBADARG;
            hi = fmax(hi, fabs(c->T[L * k * k + e]));
        }
        mu_max += 2.0 * (fabs(a[L]) + b[L]) * hi;
    }
    /* the side's multipliers: as large, per unit of the smallest nonzero side weight */
    double wmin = INFINITY;
    for (int i = 0; c->side && i < k; i++)
        for (int j = 0; j < k; j++) {
            const double w = fabs(c->side[i * k + j]);
            if (!isfinite(c->side[i * k + j]))
                return BNB_EBADARG;
            if (i != j && w > 0.0)
                wmin = fmin(wmin, w);
        }
    c->mu_max[ROW_LEN] = mu_max;
    c->mu_max[ROW_HI] = c->mu_max[ROW_LO] = isfinite(wmin) ? mu_max / wmin : 0.0;
    for (int i = 0; i < k; i++)
        c->rowf[i] = c->colf[i] = -1;
    for (int i = 0; i < k; i++) {
        const uint8_t d = region[i * k + i];
        if (d > 2)
            return BNB_EBADARG;
        c->banned[i] = d == 1;
        c->required[i] = d == 2;
        c->n_required += d == 2;
        for (int j = 0; j < k; j++)
            c->forb[i * k + j] = j != i && region[i * k + j] != 0;
    }
    for (int i = 0; i < k; i++) {
        const int32_t j = forced[i];
        if (j < 0)
            continue;
        if (j >= k || j == i || c->colf[j] >= 0)
            return BNB_EBADARG;
        force(c, i, j, 1);
    }
    for (int i = 0; i < k; i++)
        for (int j = 0; j < k; j++)
            c->pen[i * k + j] = allowed(c, i, j) ? 0.0 : INFINITY;
    if (n_exclude < 0 || n_exclude > BNB_MAX_EXCLUDE)
        return BNB_EBADARG;
    size_t off = 0;
    for (int e = 0; e < n_exclude; e++) {
        if (!valid_cycle(k, exclude + off, exclude_len[e]))
            return BNB_EBADARG;
        c->excl_at[e] = exclude + off;
        off += (size_t)exclude_len[e];
    }
    c->excl_len = exclude_len;
    c->n_excl = n_exclude;
    const int n_in = pool_n;
    c->pn = 0;
    for (int q = 0; q < n_in; q++) {
        int32_t cyc[BNB_MAX_K];
        const int len = pool_len[q];
        if (!valid_cycle(k, pool + (size_t)q * (size_t)k, len))
            return BNB_EBADARG;
        memcpy(cyc, pool + (size_t)q * (size_t)k, sizeof(int32_t) * (size_t)len);
        if (!in_region(c, cyc, len))
            return BNB_EREGION;
        offer(c, cyc, len);
    }
    c->stop = 0;
    return 0;
}

int bnb_search(int k, int axes, const double *T, const double *a, const double *b,
               const uint8_t *region, const int32_t *forced, int max_len,
               const double *side, double side_lo, double side_hi,
               const int32_t *exclude, const int32_t *exclude_len, int n_exclude,
               int32_t *pool, int32_t *pool_len, double *pool_cost, int pool_cap,
               int32_t *pool_n, double floor, double margin, double tol, int flags,
               double budget_s, int64_t max_nodes, double *bound, int64_t *stats)
{
    if (k < 2 || k > BNB_MAX_K)
        return BNB_EBADK;
    if (axes < 1 || axes > BNB_MAX_AXES || max_len < 2 || max_len > k || !(tol >= 0) ||
        pool_cap < 1 || *pool_n < 0 || *pool_n > pool_cap || isnan(floor) || isnan(margin) ||
        (side && (isnan(side_lo) || isnan(side_hi) || side_lo > side_hi)))
        return BNB_EBADARG;
    const size_t kk = (size_t)k * (size_t)k;
    Ctx *c = calloc(1, sizeof *c);
    uint8_t *forb = calloc(kk, 1);
    double *W = malloc(kk * sizeof(double)), *A = malloc(kk * sizeof(double));
    double *pen = malloc(kk * sizeof(double));
    /* the pool is built in a copy, so that a failed call leaves the caller's as it was */
    int32_t *pl = malloc((size_t)pool_cap * (size_t)k * sizeof(int32_t));
    int32_t *pll = malloc((size_t)pool_cap * sizeof(int32_t));
    double *pc = malloc((size_t)pool_cap * sizeof(double));
    Frame *fr = NULL;
    double *dblk = NULL;
    int32_t *iblk = NULL;
    size_t cap = 0;
    int rc = BNB_ENOMEM;
    if (!c || !forb || !W || !A || !pen || !pl || !pll || !pc)
        goto out;
    c->k = k;
    c->axes = axes;
    c->T = T;
    c->forb = forb;
    c->W = W;
    c->A = A;
    c->pen = pen;
    c->floor = floor;
    c->margin = margin;
    c->tol = tol;
    c->max_len = max_len;
    c->side = side;
    c->side_lo = side_lo;
    c->side_hi = side_hi;
    c->use_row[ROW_LEN] = max_len < k;
    c->rhs[ROW_LEN] = (double)max_len;
    c->use_row[ROW_HI] = side && isfinite(side_hi);
    c->rhs[ROW_HI] = side_hi;
    c->use_row[ROW_LO] = side && isfinite(side_lo);
    c->rhs[ROW_LO] = -side_lo;
    c->flags = flags;
    c->pool = pl;
    c->plen = pll;
    c->pcost = pc;
    c->pcap = pool_cap;
    clock_gettime(CLOCK_MONOTONIC, &c->t0);
    rc = setup(c, a, b, region, forced, exclude, exclude_len, n_exclude, pool, pool_len,
               *pool_n);
    if (rc < 0)
        goto out;
    rc = BNB_ENOMEM;
    if (!grow(c, &fr, &dblk, &iblk, &cap, 3))
        goto out;

    size_t depth = 0;
    double open_bound = -INFINITY;
    int limited = 0;
    Frame *R = &fr[0];
    memset(R->lam, 0, sizeof R->lam);
    memset(R->mu, 0, sizeof R->mu);
    R->m = 0;
    R->q = 0;
    R->sb = -1;
    set_weights(c, R->lam, R->mu);
    c->stats[BNB_STAT_NODES]++;
    if (solve_full(c, &R->ap) && !lower(c, R, &fr[1].ap))
        (void)prepare(c, R);
    for (;;) {
        if (c->stop)
            break;
        if (!grow(c, &fr, &dblk, &iblk, &cap, depth + 3)) /* node, child, scratch */
            goto out;
        Frame *F = &fr[depth];
        /* children from the last (f_1..f_{m-1} forced, f_m excluded) to the first (f_1
         * excluded): F->q counts those started, the next is q = m - 1 - F->q (0-based) */
        if (F->sb >= 0) { /* a state: child 0 has it visited, child 1 left out */
            if (F->q > 0)
                mark_state(c, F->sb, F->q - 1, 0);
        } else if (F->q == 0) {
            for (int t = 0; t + 1 < F->m; t++)
                force(c, F->fi[t], F->fj[t], 1);
        } else { /* child q is done: f_q allowed again, f_{q-1} no longer forced */
            const int q = F->m - F->q;
            forb[F->fi[q] * k + F->fj[q]]--;
            touch(c, F->fi[q], F->fj[q]);
            if (q > 0)
                force(c, F->fi[q - 1], F->fj[q - 1], 0);
        }
        if (F->q == F->m) {
            if (depth == 0)
                break;
            depth--;
            continue;
        }
        if ((budget_s >= 0 && c->stats[BNB_STAT_NODES] % CLOCK_EVERY == 0 &&
             elapsed(c) > budget_s) ||
            (max_nodes > 0 && c->stats[BNB_STAT_NODES] >= max_nodes)) {
            limited = 1;
            for (size_t d = 0; d <= depth; d++)
                open_bound = fmax(open_bound, fr[d].f);
            break;
        }
        if (F->sb >= 0) {
            mark_state(c, F->sb, F->q, 1);
        } else {
            const int q = F->m - 1 - F->q;
            forb[F->fi[q] * k + F->fj[q]]++;
            touch(c, F->fi[q], F->fj[q]);
        }
        F->q++;
        Frame *C = &fr[depth + 1];
        ap_copy(c, &C->ap, &F->ap);
        memcpy(C->lam, F->lam, sizeof C->lam);
        memcpy(C->mu, F->mu, sizeof C->mu);
        C->m = 0;
        C->q = 0;
        C->sb = -1;
        c->stats[BNB_STAT_NODES]++;
        set_weights(c, C->lam, C->mu);
        if (!repair(c, &C->ap) || lower(c, C, &fr[depth + 2].ap) || !prepare(c, C))
            continue;
        depth++;
        if ((int64_t)depth > c->stats[BNB_STAT_MAX_DEPTH])
            c->stats[BNB_STAT_MAX_DEPTH] = (int64_t)depth;
    }
    memcpy(pool, pl, (size_t)c->pn * (size_t)k * sizeof(int32_t));
    memcpy(pool_len, pll, (size_t)c->pn * sizeof(int32_t));
    memcpy(pool_cost, pc, (size_t)c->pn * sizeof(double));
    *pool_n = c->pn;
    *bound = limited ? open_bound : -INFINITY;
    rc = limited ? BNB_LIMIT : BNB_DONE;
    if (stats)
        memcpy(stats, c->stats, sizeof c->stats);
out:
    free(iblk);
    free(dblk);
    free(fr);
    free(pc);
    free(pll);
    free(pl);
    free(pen);
    free(A);
    free(W);
    free(forb);
    free(c);
    return rc;
}
