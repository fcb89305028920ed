/* ils.c - iterated local search for the MILP's incumbent (see ils.h). */
#define _POSIX_C_SOURCE 200809L

#include "ils.h"

#include <math.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

#define IMPROVE_TOL 1e-9
#define ILS_MAX_STARTS 128 /* the cycle covers: 5 multipliers ^ 3 penalised axes */

typedef struct {
    int k, axes;
    const double *T;
    double a[ILS_MAX_AXES], b[ILS_MAX_AXES];
    double deadline; /* CLOCK_MONOTONIC seconds; < 0: none */
} prob_t;

/* axis L's reward of i -> j */
static inline double tr(const prob_t *p, int L, int i, int j)
{
    return p->T[((size_t)L * (size_t)p->k + (size_t)i) * (size_t)p->k + (size_t)j];
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int past_deadline(const prob_t *p)
{
    return p->deadline >= 0.0 && now_s() > p->deadline;
}

/* a.J - b.|J|, the terms in the reference's order (a then b, per axis). The hot
 * functions take the number of axes as an argument: best_move inlines best_move_axes
 * once per count, so that each copy's axis loops have a constant bound (a runtime
 * bound made the K = 16 search 2x slower). */
#define ILS_HOT static inline __attribute__((always_inline))

ILS_HOT double cost_axes(const prob_t *p, const double J[ILS_MAX_AXES], int axes)
{
    double v = 0.0;
    for (int L = 0; L < axes; L++) {
        if (p->a[L] != 0.0)
            v = v + p->a[L] * J[L];
        if (p->b[L] != 0.0)
            v = v - p->b[L] * fabs(J[L]);
    }
    return v;
}

static double cost_of(const prob_t *p, const double J[ILS_MAX_AXES])
{
    return cost_axes(p, J, p->axes);
}

static void sums(const prob_t *p, const int32_t *c, int n, double J[ILS_MAX_AXES])
{
    for (int L = 0; L < p->axes; L++) {
        double s = 0.0;
        for (int t = 0; t < n; t++)
            s += tr(p, L, c[t], c[(t + 1) % n]);
        J[L] = s;
    }
}

static double circuit_cost(const prob_t *p, const int32_t *c, int n)
{
    double J[ILS_MAX_AXES];
    sums(p, c, n, J);
    return cost_of(p, J);
}

/* ------------------------------------------------------------------ moves */
enum kind { MV_NONE, MV_INSERT, MV_REMOVE, MV_REPLACE, MV_OR, MV_TWOOPT };

typedef struct {
    double gain;
    enum kind kind;
    int x, y, s, rev; /* the candidate's indices (and Or-opt's run length, direction) */
} move_t;

ILS_HOT void consider(const prob_t *p, int axes, const double J[ILS_MAX_AXES], double base,
                      const double dj[ILS_MAX_AXES], move_t *m, enum kind kind, int x, int y,
                      int s, int rev)
{
    double Jn[ILS_MAX_AXES];
    for (int L = 0; L < axes; L++)
        Jn[L] = J[L] + dj[L];
    double g = cost_axes(p, Jn, axes) - base;
    if (g > m->gain) { /* strict: the first of equal gains stays */
        m->gain = g;
        m->kind = kind;
        m->x = x;
        m->y = y;
        m->s = s;
        m->rev = rev;
    }
}

/* The best move of c, scanned in the reference's order: insert (p, q), remove p,
 * replace (p, q), Or-opt s = 1 forward, 2 forward, 2 reversed, 3 forward,
 * 3 reversed (p, qq), 2-opt (i, j). */
ILS_HOT move_t best_move_axes(const prob_t *p, const int32_t *c, int n,
                              const double J[ILS_MAX_AXES], int axes)
{
    int k = p->k;
    move_t m = {IMPROVE_TOL, MV_NONE, 0, 0, 0, 0};
    double base = cost_axes(p, J, axes);
    double dj[ILS_MAX_AXES];
    uint8_t on[ILS_MAX_K] = {0};
    int32_t out[ILS_MAX_K];
    int nout = 0;
    for (int t = 0; t < n; t++)
        on[c[t]] = 1;
    for (int s = 0; s < k; s++)
        if (!on[s])
            out[nout++] = s;

    for (int q0 = 0; q0 < n; q0++) { /* insert out[q] after c[p] */
        int ci = c[q0], nx = c[(q0 + 1) % n];
        for (int q = 0; q < nout; q++) {
            for (int L = 0; L < axes; L++)
                dj[L] = tr(p, L, ci, out[q]) + tr(p, L, out[q], nx) - tr(p, L, ci, nx);
            consider(p, axes, J, base, dj, &m, MV_INSERT, q0, q, 0, 0);
        }
    }
    if (n > 2) {
        for (int q0 = 0; q0 < n; q0++) { /* remove c[p] */
            int pv = c[(q0 + n - 1) % n], ci = c[q0], nx = c[(q0 + 1) % n];
            for (int L = 0; L < axes; L++)
                dj[L] = tr(p, L, pv, nx) - tr(p, L, pv, ci) - tr(p, L, ci, nx);
            consider(p, axes, J, base, dj, &m, MV_REMOVE, q0, 0, 0, 0);
        }
    }
    for (int q0 = 0; q0 < n; q0++) { /* replace c[p] by out[q] */
        int pv = c[(q0 + n - 1) % n], ci = c[q0], nx = c[(q0 + 1) % n];
        for (int q = 0; q < nout; q++) {
            for (int L = 0; L < axes; L++)
                dj[L] = (tr(p, L, pv, out[q]) + tr(p, L, out[q], nx)) -
                        (tr(p, L, pv, ci) + tr(p, L, ci, nx));
            consider(p, axes, J, base, dj, &m, MV_REPLACE, q0, q, 0, 0);
        }
    }
    /* Or-opt: the run c[p .. p+s-1] moved between rest positions qq, qq + 1 of the
     * rest c[p+s .. p+n-1] (every place but the gap it left) */
    for (int s = 1; s <= 3 && n >= s + 2; s++) {
        for (int rev = 0; rev <= (s > 1); rev++) {
            for (int q0 = 0; q0 < n; q0++) {
                int pv = c[(q0 + n - 1) % n], first = c[q0], last = c[(q0 + s - 1) % n];
                int nx = c[(q0 + s) % n];
                double close[ILS_MAX_AXES], inner[ILS_MAX_AXES];
                for (int L = 0; L < axes; L++) {
                    close[L] = tr(p, L, pv, nx) - tr(p, L, pv, first) - tr(p, L, last, nx);
                    double fw = 0.0, bw = 0.0;
                    for (int t = 0; t < s - 1; t++) {
                        int u = c[(q0 + t) % n], w = c[(q0 + t + 1) % n];
                        fw += tr(p, L, u, w);
                        bw += tr(p, L, w, u);
                    }
                    inner[L] = bw - fw;
                }
                for (int qq = 0; qq < n - s - 1; qq++) {
                    int u = c[(q0 + s + qq) % n], w = c[(q0 + s + qq + 1) % n];
                    for (int L = 0; L < axes; L++) {
                        double keep = close[L] - tr(p, L, u, w);
                        dj[L] = rev ? keep + tr(p, L, u, last) + tr(p, L, first, w) + inner[L]
                                    : keep + tr(p, L, u, first) + tr(p, L, last, w);
                    }
                    consider(p, axes, J, base, dj, &m, MV_OR, q0, qq, s, rev);
                }
            }
        }
    }
    if (n >= 3) { /* 2-opt on d = c c: reverse d[i .. j], i = 1 .. n, j = i+1 .. i+n-2 */
        double F[ILS_MAX_AXES][2 * ILS_MAX_K], B[ILS_MAX_AXES][2 * ILS_MAX_K];
        for (int L = 0; L < axes; L++) {
            F[L][0] = B[L][0] = 0.0;
            for (int t = 0; t < 2 * n - 1; t++) {
                int u = c[t % n], w = c[(t + 1) % n];
                F[L][t + 1] = F[L][t] + tr(p, L, u, w);
                B[L][t + 1] = B[L][t] + tr(p, L, w, u);
            }
        }
        for (int i = 1; i <= n; i++) {
            int di1 = c[(i - 1) % n], di = c[i % n];
            for (int jc = 0; jc < n - 2; jc++) {
                int j = i + 1 + jc;
                int dj0 = c[j % n], dj1 = c[(j + 1) % n];
                for (int L = 0; L < axes; L++) {
                    double old = tr(p, L, di1, di) + (F[L][j] - F[L][i]) + tr(p, L, dj0, dj1);
                    double nw = tr(p, L, di1, dj0) + (B[L][j] - B[L][i]) + tr(p, L, di, dj1);
                    dj[L] = nw - old;
                }
                consider(p, axes, J, base, dj, &m, MV_TWOOPT, i, jc, 0, 0);
            }
        }
    }
    return m;
}

static move_t best_move(const prob_t *p, const int32_t *c, int n, const double J[ILS_MAX_AXES])
{
    switch (p->axes) { /* one inlined copy per count (1-4, checked by the callers) */
    case 1:
        return best_move_axes(p, c, n, J, 1);
    case 2:
        return best_move_axes(p, c, n, J, 2);
    case 3:
        return best_move_axes(p, c, n, J, 3);
    default:
        return best_move_axes(p, c, n, J, ILS_MAX_AXES);
    }
}

/* c after move m, into nc; returns its length */
static int apply_move(const int32_t *c, int n, int k, const move_t *m, int32_t *nc)
{
    int len = 0;
    switch (m->kind) {
    case MV_INSERT:
    case MV_REPLACE: {
        uint8_t on[ILS_MAX_K] = {0};
        int32_t o = -1;
        for (int t = 0; t < n; t++)
            on[c[t]] = 1;
        for (int s = 0, q = 0; s < k; s++)
            if (!on[s] && q++ == m->y) {
                o = s;
                break;
            }
        for (int t = 0; t < n; t++) {
            nc[len++] = (m->kind == MV_REPLACE && t == m->x) ? o : c[t];
            if (m->kind == MV_INSERT && t == m->x)
                nc[len++] = o;
        }
        break;
    }
    case MV_REMOVE:
        for (int t = 0; t < n; t++)
            if (t != m->x)
                nc[len++] = c[t];
        break;
    case MV_OR: { /* rest[0 .. qq], the run, rest[qq+1 ..] */
        int p0 = m->x, s = m->s, cut = m->y + 1;
        for (int t = 0; t < cut; t++)
            nc[len++] = c[(p0 + s + t) % n];
        for (int t = 0; t < s; t++)
            nc[len++] = c[(p0 + (m->rev ? s - 1 - t : t)) % n];
        for (int t = cut; t < n - s; t++)
            nc[len++] = c[(p0 + s + t) % n];
        break;
    }
    case MV_TWOOPT: { /* seq = d[i-1 ..]: seq[0], seq[1 .. r] reversed, the rest */
        int i = m->x, r = m->y + 2; /* j - i + 1 states reversed, j = i + 1 + jc */
        nc[len++] = c[(i - 1) % n];
        for (int t = r; t >= 1; t--)
            nc[len++] = c[(i - 1 + t) % n];
        for (int t = r + 1; t < n; t++)
            nc[len++] = c[(i - 1 + t) % n];
        break;
    }
    case MV_NONE:
    default:
        memcpy(nc, c, (size_t)n * sizeof *c);
        len = n;
        break;
    }
    return len;
}

static int local_search(const prob_t *p, int32_t *c, int n, int max_moves, int64_t *moves)
{
    double J[ILS_MAX_AXES];
    int32_t nc[ILS_MAX_K + 1];
    for (int it = 0; it < max_moves; it++) {
        if (past_deadline(p))
            break;
        sums(p, c, n, J);
        move_t m = best_move(p, c, n, J);
        if (m.kind == MV_NONE)
            break;
        n = apply_move(c, n, p->k, &m, nc);
        memcpy(c, nc, (size_t)n * sizeof *c);
        if (moves)
            (*moves)++;
    }
    return n;
}

/* ------------------------------------------------------------------ random */
static uint64_t rng_next(uint64_t *s) /* splitmix64 */
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static int rng_below(uint64_t *s, int n) /* uniform in [0, n), n >= 1 */
{
    return (int)((double)(rng_next(s) >> 11) * (1.0 / 9007199254740992.0) * (double)n);
}

/* m distinct values of [lo, lo + cnt) into v (partial Fisher-Yates), m <= cnt */
static void sample(uint64_t *s, int lo, int cnt, int m, int *v)
{
    int idx[ILS_MAX_K];
    for (int t = 0; t < cnt; t++)
        idx[t] = lo + t;
    for (int t = 0; t < m; t++) {
        int r = t + rng_below(s, cnt - t);
        int tmp = idx[t];
        idx[t] = idx[r];
        idx[r] = tmp;
        v[t] = idx[t];
    }
}

static void sort_small(int *v, int m)
{
    for (int i = 1; i < m; i++)
        for (int j = i; j > 0 && v[j - 1] > v[j]; j--) {
            int t = v[j];
            v[j] = v[j - 1];
            v[j - 1] = t;
        }
}

static void permutation(uint64_t *s, int k, int32_t *c)
{
    for (int t = 0; t < k; t++)
        c[t] = t;
    for (int t = k - 1; t > 0; t--) {
        int r = rng_below(s, t + 1);
        int32_t tmp = c[t];
        c[t] = c[r];
        c[r] = tmp;
    }
}

/* the reference's kicks: a double bridge (n >= 8), a few states dropped (n >= 4), or a
 * run reversed (n >= 3), the kind drawn first; into nc, returns the length */
static int kick(uint64_t *s, const int32_t *c, int n, int32_t *nc)
{
    int kind = rng_below(s, 3), v[3], len = 0;
    if (kind == 0 && n >= 8) {
        sample(s, 1, n - 1, 3, v);
        sort_small(v, 3);
        for (int t = 0; t < v[0]; t++)
            nc[len++] = c[t];
        for (int t = v[2]; t < n; t++)
            nc[len++] = c[t];
        for (int t = v[1]; t < v[2]; t++)
            nc[len++] = c[t];
        for (int t = v[0]; t < v[1]; t++)
            nc[len++] = c[t];
        return len;
    }
    if (kind == 1 && n >= 4) {
        int drop = 1 + rng_below(s, 3);
        if (drop > n - 2)
            drop = n - 2;
        sample(s, 0, n, drop, v);
        for (int t = 0; t < n; t++) {
            int gone = 0;
            for (int q = 0; q < drop; q++)
                gone |= v[q] == t;
            if (!gone)
                nc[len++] = c[t];
        }
        return len;
    }
    memcpy(nc, c, (size_t)n * sizeof *c);
    if (n >= 3) {
        sample(s, 0, n, 2, v);
        sort_small(v, 2);
        for (int i = v[0], j = v[1]; i < j; i++, j--) {
            int32_t tmp = nc[i];
            nc[i] = nc[j];
            nc[j] = tmp;
        }
    }
    return n;
}

/* ------------------------------------------------------------------ the pool */
typedef struct {
    int32_t *rows;
    int32_t *len;
    int cap, size, k;
    double best;
    int64_t full;
} pool_t;

static double tol_of(double v)
{
    return IMPROVE_TOL * (fabs(v) > 1.0 ? fabs(v) : 1.0);
}

/* c's cost; c joins the pool when it is of the best cost seen (which it may set) */
static double seen(const prob_t *p, pool_t *pl, const int32_t *c, int n)
{
    double v = circuit_cost(p, c, n);
    double tol = isfinite(pl->best) ? tol_of(pl->best) : 0.0;
    if (v > pl->best + tol) {
        pl->best = v;
        pl->size = 0;
    }
    if (!(v >= pl->best - tol))
        return v;
    int r0 = 0;
    for (int t = 1; t < n; t++)
        if (c[t] < c[r0])
            r0 = t;
    int32_t can[ILS_MAX_K];
    for (int t = 0; t < n; t++)
        can[t] = c[(r0 + t) % n];
    for (int q = 0; q < pl->size; q++)
        if (pl->len[q] == n &&
            !memcmp(&pl->rows[(size_t)q * (size_t)pl->k], can, (size_t)n * sizeof *can))
            return v;
    if (pl->size == pl->cap) {
        pl->full++;
        return v;
    }
    memcpy(&pl->rows[(size_t)pl->size * (size_t)pl->k], can, (size_t)n * sizeof *can);
    pl->len[pl->size++] = n;
    return v;
}

/* ------------------------------------------------------------------ API */
int ils_version(void)
{
    return ILS_VERSION;
}

static int valid_circuit(int k, const int32_t *c, int n)
{
    uint8_t on[ILS_MAX_K] = {0};
    if (n < 2 || n > k)
        return 0;
    for (int t = 0; t < n; t++) {
        if (c[t] < 0 || c[t] >= k || on[c[t]])
            return 0;
        on[c[t]] = 1;
    }
    return 1;
}

static void init_prob(prob_t *p, int k, int axes, const double *T, const double *a,
                      const double *b, double deadline)
{
    p->k = k;
    p->axes = axes;
    p->T = T;
    for (int L = 0; L < axes; L++) {
        p->a[L] = a[L];
        p->b[L] = b[L];
    }
    p->deadline = deadline;
}

int ils_local_search(int k, int axes, const double *T, const double *a, const double *b,
                     int32_t *c, int n, int max_moves, double budget_s)
{
    if (k < 2 || k > ILS_MAX_K)
        return ILS_EBADK;
    if (axes < 1 || axes > ILS_MAX_AXES || max_moves < 0)
        return ILS_EBADARG;
    if (!valid_circuit(k, c, n))
        return ILS_EBADSTART;
    prob_t p;
    init_prob(&p, k, axes, T, a, b, budget_s < 0.0 ? -1.0 : now_s() + budget_s);
    return local_search(&p, c, n, max_moves, NULL);
}

int ils_run(int k, int axes, const double *T, const double *a, const double *b,
            const int32_t *starts, const int32_t *start_len, int n_starts,
            int restarts, int rounds, int max_moves, uint64_t seed, double budget_s,
            int32_t *pool, int32_t *pool_len, int pool_cap, double *best_cost,
            int64_t *stats)
{
    if (k < 2 || k > ILS_MAX_K)
        return ILS_EBADK;
    if (axes < 1 || axes > ILS_MAX_AXES || n_starts < 0 || n_starts > ILS_MAX_STARTS ||
        restarts < 0 || rounds < 0 || max_moves < 0 || pool_cap < 1)
        return ILS_EBADARG;
    static const int32_t none[1] = {0};
    if (!starts)
        starts = none;
    int32_t cand[ILS_MAX_STARTS][ILS_MAX_K];
    int clen[ILS_MAX_STARTS];
    double ccost[ILS_MAX_STARTS];
    int order[ILS_MAX_STARTS];
    size_t off = 0;
    for (int i = 0; i < n_starts; i++) {
        if (!valid_circuit(k, starts + off, start_len[i]))
            return ILS_EBADSTART;
        clen[i] = start_len[i];
        memcpy(cand[i], starts + off, (size_t)clen[i] * sizeof **cand);
        off += (size_t)clen[i];
    }
    prob_t p;
    init_prob(&p, k, axes, T, a, b, budget_s < 0.0 ? -1.0 : now_s() + budget_s);
    pool_t pl = {pool, pool_len, pool_cap, 0, k, -INFINITY, 0};
    int64_t st[ILS_NSTATS] = {0};
    uint64_t rng = seed;

    /* the starts' searches, the best patched one first (under a deadline, only the
     * first ones are searched); the candidates stay in the caller's order */
    for (int i = 0; i < n_starts; i++) {
        ccost[i] = circuit_cost(&p, cand[i], clen[i]);
        order[i] = i;
    }
    for (int i = 1; i < n_starts; i++) /* stable, best cost first */
        for (int j = i; j > 0 && ccost[order[j - 1]] < ccost[order[j]]; j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    int ncand = n_starts;
    for (int i = 0; i < n_starts; i++) {
        int q = order[i];
        clen[q] = local_search(&p, cand[q], clen[q], max_moves, &st[ILS_STAT_MOVES]);
        st[ILS_STAT_SEARCHES]++;
    }
    if (ncand == 0) { /* every cycle cover was all self-loops */
        permutation(&rng, k, cand[0]);
        clen[0] = local_search(&p, cand[0], k, max_moves, &st[ILS_STAT_MOVES]);
        st[ILS_STAT_SEARCHES]++;
        ncand = 1;
    }
    for (int i = 0; i < ncand; i++) {
        ccost[i] = seen(&p, &pl, cand[i], clen[i]);
        order[i] = i;
    }
    for (int i = 1; i < ncand; i++)
        for (int j = i; j > 0 && ccost[order[j - 1]] < ccost[order[j]]; j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }

    int32_t c[ILS_MAX_K], nc[ILS_MAX_K];
    int from_cands = ncand < restarts - 1 ? ncand : restarts - 1;
    for (int start = 0; start < restarts; start++) {
        if (past_deadline(&p))
            break;
        int n;
        if (start < from_cands) {
            n = clen[order[start]];
            memcpy(c, cand[order[start]], (size_t)n * sizeof *c);
        } else {
            permutation(&rng, k, c);
            n = local_search(&p, c, k, max_moves, &st[ILS_STAT_MOVES]);
            st[ILS_STAT_SEARCHES]++;
        }
        double cur = seen(&p, &pl, c, n);
        for (int r = 0; r < rounds; r++) {
            if (past_deadline(&p))
                break;
            int m = kick(&rng, c, n, nc);
            m = local_search(&p, nc, m, max_moves, &st[ILS_STAT_MOVES]);
            st[ILS_STAT_KICKS]++;
            st[ILS_STAT_SEARCHES]++;
            double v = seen(&p, &pl, nc, m);
            if (v >= cur - tol_of(cur)) { /* equal costs too: drift along a plateau */
                memcpy(c, nc, (size_t)m * sizeof *c);
                n = m;
                cur = v;
            }
        }
    }
    st[ILS_STAT_POOL_FULL] = pl.full;
    if (stats)
        memcpy(stats, st, sizeof st);
    *best_cost = pl.best;
    return pl.size;
}
