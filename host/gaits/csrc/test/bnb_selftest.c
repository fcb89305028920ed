/* bnb_selftest.c - the branch and bound under AddressSanitizer + UBSan (make test-c):
 * random instances from K = 2 to 7 against a brute force over every circuit (the pool's
 * circuits, costs and order, ties included), the same with a region and with a side
 * constraint (random weights, both sides or one), a search at
 * K = BNB_MAX_K, a node limit, and bad arguments refused. The agreement with the
 * enumeration and the MILP through Python is tests/gaits/test_bnb.py's. */
#include "bnb.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures;
#define CHECK(cond, ...)                                                                   \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            failures++;                                                                    \
            fprintf(stderr, "bnb_selftest: %s:%d: ", __FILE__, __LINE__);                  \
            fprintf(stderr, __VA_ARGS__);                                                  \
            fputc('\n', stderr);                                                           \
        }                                                                                  \
    } while (0)

#define KB 7      /* brute force up to this K */
#define NB 20000  /* circuits on 7 states: 1,172 of two or more (fits) */
#define CAP 4

static uint64_t rs = 777;
static int rnd(int n)
{
    rs = rs * 6364136223846793005ull + 1442695040888963407ull;
    return (int)((rs >> 33) % (uint64_t)n);
}

static double T[3 * BNB_MAX_K * BNB_MAX_K];
static uint8_t region[BNB_MAX_K * BNB_MAX_K];
static int32_t forced[BNB_MAX_K];
static int32_t pool[CAP * BNB_MAX_K], plen[CAP];
static double pcost[CAP];
static double side[BNB_MAX_K * BNB_MAX_K], side_lo, side_hi;
static const double *side_p; /* side, or NULL: no side constraint */
static const double A[3] = {1, 0, 0}, B[3] = {0, 1, 1};

typedef struct {
    int32_t c[KB];
    int n;
    double v;
} Circ;
static Circ all[NB];
static int n_all;

static double cost(int k, const int32_t *c, int n)
{
    double v = 0.0;
    for (int L = 0; L < 3; L++) {
        double J = 0.0;
        for (int t = 0; t < n; t++)
            J += T[((size_t)L * k + c[t]) * k + c[(t + 1) % n]];
        v += A[L] * J - B[L] * fabs(J);
    }
    return v;
}

/* every circuit with its smallest state first: extend paths from each root by larger
 * states only, closing back to the root */
static void extend(int k, int32_t *path, int n, unsigned used)
{
    if (n >= 2 && n_all < NB) {
        Circ *x = &all[n_all++];
        memcpy(x->c, path, sizeof(int32_t) * (size_t)n);
        x->n = n;
        x->v = cost(k, path, n);
    }
    for (int s = path[0] + 1; s < k; s++)
        if (!(used & (1u << s))) {
            path[n] = s;
            extend(k, path, n + 1, used | (1u << s));
        }
}

static int before(const Circ *x, const Circ *y)
{
    if (x->v != y->v)
        return x->v > y->v;
    if (x->n != y->n)
        return x->n < y->n;
    for (int t = 0; t < x->n; t++)
        if (x->c[t] != y->c[t])
            return x->c[t] < y->c[t];
    return 0;
}

static int in_region(int k, const Circ *x, int max_len)
{
    uint8_t on[KB] = {0};
    double sum = 0.0;
    if (x->n > max_len)
        return 0;
    for (int t = 0; t < x->n; t++) {
        const int i = x->c[t], j = x->c[(t + 1) % x->n];
        if (region[i * k + j] || (forced[i] >= 0 && forced[i] != j))
            return 0;
        on[i] = 1;
        sum += side[i * k + j];
    }
    if (side_p && (sum < side_lo || sum > side_hi))
        return 0;
    for (int i = 0; i < k; i++) {
        if ((region[i * k + i] == 1 && on[i]) || (region[i * k + i] == 2 && !on[i]))
            return 0;
        if (forced[i] >= 0 && !on[i])
            return 0;
    }
    return 1;
}

static void one(int k, int with_region, int ties, int with_side)
{
    const int span = ties ? 2 : 10; /* small values: many ties */
    for (int e = 0; e < 3 * k * k; e++)
        T[e] = (e % (k * k)) % (k + 1) == 0 ? 0.0 : (double)(rnd(2 * span + 1) - span);
    memset(region, 0, sizeof region);
    for (int i = 0; i < k; i++)
        forced[i] = -1;
    int max_len = k;
    if (with_region) {
        region[rnd(k) * (k + 1)] = 1;            /* a state banned (or not: the diagonal) */
        const int r = rnd(k);
        if (!region[r * (k + 1)])
            region[r * (k + 1)] = 2;             /* one required */
        const int i = rnd(k), j = (i + 1 + rnd(k - 1)) % k;
        region[i * k + j] = 1;                   /* an arc forbidden */
        max_len = 2 + rnd(k - 1);
    }
    side_p = NULL;
    if (with_side) { /* weights 0-9 in quarters; one side or both */
        side_p = side;
        for (int e = 0; e < k * k; e++)
            side[e] = 0.25 * rnd(37);
        const int which = rnd(3);
        side_lo = which == 1 ? -INFINITY : 0.5 * rnd(2 * 3 * k);
        side_hi = which == 2 ? INFINITY : side_lo + 0.5 * rnd(2 * 4 * k) +
                                          (which == 1 ? 0.5 * rnd(2 * 2 * k) : 0.0);
        if (which == 1)
            side_hi = 0.5 * rnd(2 * 5 * k);
    }
    int32_t path[KB];
    n_all = 0;
    for (int s = 0; s < k; s++) {
        path[0] = s;
        extend(k, path, 1, 1u << s);
    }
    Circ want[CAP];
    int n_want = 0;
    for (int q = 0; q < n_all; q++) {
        if (!in_region(k, &all[q], max_len))
            continue;
        int at = n_want;
        while (at > 0 && before(&all[q], &want[at - 1]))
            at--;
        if (at >= CAP)
            continue;
        for (int t = (n_want < CAP ? n_want : CAP - 1); t > at; t--)
            want[t] = want[t - 1];
        want[at] = all[q];
        if (n_want < CAP)
            n_want++;
    }
    int32_t n = 0;
    double bound;
    int64_t stats[BNB_NSTATS];
    const int rc = bnb_search(k, 3, T, A, B, region, forced, max_len, side_p, side_lo,
                              side_hi, NULL, NULL, 0, pool, plen, pcost, CAP, &n, -INFINITY,
                              -1e-6, 1e-9, 0, -1.0, 0, &bound, stats);
    CHECK(rc == BNB_DONE, "k %d: rc %d", k, rc);
    CHECK(n == n_want, "k %d region %d side %d: %d circuits, want %d", k, with_region,
          with_side, n, n_want);
    for (int q = 0; q < n && q < n_want; q++) {
        CHECK(plen[q] == want[q].n &&
                  memcmp(pool + q * k, want[q].c, sizeof(int32_t) * (size_t)plen[q]) == 0,
              "k %d region %d ties %d: place %d differs", k, with_region, ties, q + 1);
        CHECK(fabs(pcost[q] - want[q].v) < 1e-9, "k %d: place %d cost %g, want %g", k, q + 1,
              pcost[q], want[q].v);
    }
}

static void large(void)
{
    const int k = BNB_MAX_K;
    for (int e = 0; e < 3 * k * k; e++)
        T[e] = (e % (k * k)) % (k + 1) == 0 ? 0.0 : (double)(rnd(21) - 10);
    memset(region, 0, sizeof region);
    for (int i = 0; i < k; i++)
        forced[i] = -1;
    int32_t n = 0;
    double bound;
    int64_t stats[BNB_NSTATS];
    const int rc = bnb_search(k, 3, T, A, B, region, forced, k, NULL, 0.0, 0.0, NULL, NULL, 0,
                              pool, plen, pcost, 1, &n, -INFINITY, 1 - 1e-6, 1e-9, 0, -1.0,
                              200, &bound, stats);
    CHECK(rc == BNB_LIMIT && n == 1 && stats[BNB_STAT_NODES] == 200,
          "K = %d, 200 nodes: rc %d, %d circuits, %lld nodes", k, rc, n,
          (long long)stats[BNB_STAT_NODES]);
    CHECK(n == 1 && bound >= pcost[0] && isfinite(bound), "open bound %g below %g", bound,
          pcost[0]);
    CHECK(n == 1 && fabs(cost(k, pool, plen[0]) - pcost[0]) < 1e-9, "pool cost");
}

static void bad(void)
{
    const int k = 4;
    int32_t n = 0;
    double bound;
    memset(region, 0, sizeof region);
    for (int i = 0; i < k; i++)
        forced[i] = -1;
#define CALLS(kk, ml, cap, nn, sp, lo, hi)                                                 \
    (n = (nn), bnb_search((kk), 3, T, A, B, region, forced, (ml), (sp), (lo), (hi), NULL,   \
                          NULL, 0, pool, plen, pcost, (cap), &n, -INFINITY, 0.0, 1e-9, 0,   \
                          -1.0, 0, &bound, NULL))
#define CALL(kk, ml, cap, nn) CALLS(kk, ml, cap, nn, NULL, 0.0, 0.0)
    CHECK(CALL(1, 2, 1, 0) == BNB_EBADK, "k = 1 accepted");
    CHECK(CALL(BNB_MAX_K + 1, 2, 1, 0) == BNB_EBADK, "k above the maximum accepted");
    CHECK(CALL(k, 1, 1, 0) == BNB_EBADARG, "max_len 1 accepted");
    CHECK(CALL(k, k, 0, 0) == BNB_EBADARG, "pool_cap 0 accepted");
    pool[0] = 0;
    pool[1] = 0;
    plen[0] = 2;
    CHECK(CALL(k, k, 1, 1) == BNB_EBADARG, "a circuit with a repeated state accepted");
    pool[1] = 1;
    region[0] = 1; /* state 0 banned: the circuit 0 -> 1 is outside */
    CHECK(CALL(k, k, 1, 1) == BNB_EREGION, "a starting circuit outside the region accepted");
    region[0] = 3;
    CHECK(CALL(k, k, 1, 0) == BNB_EBADARG, "a diagonal value of 3 accepted");
    region[0] = 0;
    forced[0] = 0;
    CHECK(CALL(k, k, 1, 0) == BNB_EBADARG, "a forced self-loop accepted");
    forced[0] = 1;
    forced[2] = 1;
    CHECK(CALL(k, k, 1, 0) == BNB_EBADARG, "two arcs forced into one state accepted");
    forced[0] = forced[2] = -1;
    for (int e = 0; e < k * k; e++)
        side[e] = 1.0;
    CHECK(CALLS(k, k, 1, 0, side, 3.0, 2.0) == BNB_EBADARG, "side_lo > side_hi accepted");
    CHECK(CALLS(k, k, 1, 0, side, NAN, 2.0) == BNB_EBADARG, "a NaN side bound accepted");
    side[5] = INFINITY;
    CHECK(CALLS(k, k, 1, 0, side, 0.0, 2.0) == BNB_EBADARG, "an infinite side weight accepted");
    side[5] = 1.0;
    pool[0] = 0;
    pool[1] = 1;
    plen[0] = 2;
    CHECK(CALLS(k, k, 1, 1, side, 3.0, 4.0) == BNB_EREGION,
          "a starting circuit outside the side constraint accepted");
    CHECK(CALLS(k, k, 1, 1, side, 2.0, 2.0) == BNB_DONE && n == 1,
          "a side constraint met with equality refused");
#undef CALLS
#undef CALL
}

int main(void)
{
    for (int rep = 0; rep < 60; rep++)
        for (int k = 2; k <= KB; k++)
            one(k, rep % 2, rep % 4 >= 2, rep >= 30);
    large();
    bad();
    CHECK(bnb_version() == BNB_VERSION, "version");
    if (failures) {
        fprintf(stderr, "bnb_selftest: %d failure(s)\n", failures);
        return 1;
    }
    printf("bnb_selftest: ok (%d random instances against brute force, K = %d limit, "
           "bad arguments)\n", 60 * (KB - 1), BNB_MAX_K);
    return 0;
}
