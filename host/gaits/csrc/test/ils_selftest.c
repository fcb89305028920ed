/* ils_selftest.c - the C search under AddressSanitizer + UBSan (make test-c): random
 * instances from K = 2 to ILS_MAX_K, on 3 axes and on 4 (--per-second), every pool circuit valid and distinct and of the
 * reported cost, local search never worse than its start, bad arguments refused. The
 * agreement with the numpy reference is tests/gaits/test_native.py's. */
#include "ils.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures;
#define CHECK(cond, ...)                                                                   \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            failures++;                                                                    \
            fprintf(stderr, "ils_selftest: %s:%d: ", __FILE__, __LINE__);                  \
            fprintf(stderr, __VA_ARGS__);                                                  \
            fputc('\n', stderr);                                                           \
        }                                                                                  \
    } while (0)

static uint64_t rs = 12345;
static int rnd(int n)
{
    rs = rs * 6364136223846793005ull + 1442695040888963407ull;
    return (int)((rs >> 33) % (uint64_t)n);
}

static double cost(int k, int axes, const double *T, const double *a, const double *b,
                   const int32_t *c, int n)
{
    double v = 0.0;
    for (int L = 0; L < axes; L++) {
        double J = 0.0;
        for (int t = 0; t < n; t++)
            J += T[((size_t)L * k + c[t]) * k + c[(t + 1) % n]];
        v += a[L] * J - b[L] * fabs(J);
    }
    return v;
}

static int valid(int k, const int32_t *c, int n)
{
    char on[ILS_MAX_K] = {0};
    if (n < 2 || n > k)
        return 0;
    for (int t = 0; t < n; t++) {
        if (c[t] < 0 || c[t] >= k || on[c[t]])
            return 0;
        on[c[t]] = 1;
    }
    return 1;
}

static double T[ILS_MAX_AXES * ILS_MAX_K * ILS_MAX_K];
static int32_t pool[64 * ILS_MAX_K], plen[64], starts[4 * ILS_MAX_K], slen[4];

/* translate+x on 3 axes, or (axes = 4) --per-second's cost - lam.D with D > 0 */
static void one(int k, int integral, int axes)
{
    const double a[4] = {1, 0, 0, -0.5}, b[4] = {0, 1, 1, 0};
    for (int i = 0; i < axes * k * k; i++)
        T[i] = integral ? (double)(rnd(21) - 10) : (rnd(20001) - 10000) / 1000.0;
    for (int i = 3 * k * k; i < axes * k * k; i++)
        T[i] = 1.0 + rnd(50) / 10.0; /* cycle times */
    int off = 0, ns = 1 + rnd(4);
    for (int s = 0; s < ns; s++) { /* random circuits as starts */
        int32_t perm[ILS_MAX_K];
        for (int t = 0; t < k; t++)
            perm[t] = t;
        for (int t = k - 1; t > 0; t--) {
            int r = rnd(t + 1), x = perm[t];
            perm[t] = perm[r];
            perm[r] = x;
        }
        slen[s] = 2 + rnd(k - 1);
        memcpy(starts + off, perm, (size_t)slen[s] * sizeof *perm);
        off += slen[s];
    }
    int32_t c[ILS_MAX_K + 1];
    memcpy(c, starts, (size_t)slen[0] * sizeof *c);
    double before = cost(k, axes, T, a, b, c, slen[0]);
    int n = ils_local_search(k, axes, T, a, b, c, slen[0], 8 * k, -1.0);
    CHECK(n >= 2 && valid(k, c, n), "K=%d: local search gave no circuit (%d)", k, n);
    if (n >= 2)
        CHECK(cost(k, axes, T, a, b, c, n) >= before - 1e-9, "K=%d: local search made it worse", k);
    double best;
    int64_t st[ILS_NSTATS];
    int rounds = k > 64 ? 2 : k > 20 ? 6 : 20;
    int got = ils_run(k, axes, T, a, b, starts, slen, ns, 3, rounds, 8 * k, (uint64_t)k, -1.0, pool,
                      plen, 64, &best, st);
    CHECK(got >= 1 && got <= 64, "K=%d: pool size %d", k, got);
    CHECK(st[ILS_STAT_KICKS] == 3 * rounds, "K=%d: %lld kicks", k, (long long)st[ILS_STAT_KICKS]);
    for (int q = 0; q < got; q++) {
        const int32_t *r = pool + (size_t)q * k;
        CHECK(valid(k, r, plen[q]), "K=%d: pool row %d is no circuit", k, q);
        CHECK(fabs(cost(k, axes, T, a, b, r, plen[q]) - best) <= 1e-9 * fmax(1.0, fabs(best)),
              "K=%d: pool row %d costs other than %g", k, q, best);
        for (int t = 1; t < plen[q]; t++)
            CHECK(r[t] > r[0], "K=%d: pool row %d not canonical", k, q);
        for (int p = 0; p < q; p++)
            CHECK(plen[p] != plen[q] || memcmp(pool + (size_t)p * k, r, (size_t)plen[q] * 4),
                  "K=%d: pool rows %d and %d are the same", k, p, q);
    }
}

int main(void)
{
    for (int k = 2; k <= 20; k++)
        for (int rep = 0; rep < 6; rep++)
            one(k, rep % 2, 3 + (rep / 2) % 2);
    const int big[] = {31, 32, 64, 100, ILS_MAX_K};
    for (size_t i = 0; i < sizeof big / sizeof *big; i++)
        one(big[i], (int)i % 2, 3 + (int)i % 2);

    const double a[4] = {1, 0, 0, 0}, b[4] = {0, 1, 1, 0};
    int32_t bad[3] = {0, 0, 1};
    double best;
    CHECK(ils_local_search(1, 3, T, a, b, bad, 2, 1, -1) == ILS_EBADK, "k = 1 accepted");
    CHECK(ils_local_search(ILS_MAX_K + 1, 3, T, a, b, bad, 2, 1, -1) == ILS_EBADK,
          "k too big");
    CHECK(ils_local_search(4, 3, T, a, b, bad, 3, 1, -1) == ILS_EBADSTART, "a repeated state");
    CHECK(ils_local_search(4, 3, T, a, b, bad + 2, 1, 1, -1) == ILS_EBADSTART, "one state");
    CHECK(ils_local_search(4, 3, T, a, b, bad + 1, 2, -1, -1) == ILS_EBADARG,
          "negative moves");
    CHECK(ils_local_search(4, 5, T, a, b, bad + 1, 2, 1, -1) == ILS_EBADARG, "five axes");
    CHECK(ils_local_search(4, 0, T, a, b, bad + 1, 2, 1, -1) == ILS_EBADARG, "no axis");
    int32_t sl = 3;
    CHECK(ils_run(4, 3, T, a, b, bad, &sl, 1, 1, 1, 1, 0, -1, pool, plen, 4, &best, NULL) ==
              ILS_EBADSTART, "a bad start accepted");
    CHECK(ils_run(4, 3, T, a, b, NULL, NULL, 0, 1, 1, 1, 0, -1, pool, plen, 0, &best, NULL) ==
              ILS_EBADARG, "an empty pool accepted");
    CHECK(ils_run(4, 3, T, a, b, NULL, NULL, 0, 1, 2, 8, 0, -1, pool, plen, 4, &best, NULL) >= 1,
          "no start: a random permutation");
    if (failures) {
        fprintf(stderr, "ils_selftest: %d failure(s)\n", failures);
        return 1;
    }
    printf("ils_selftest: ok\n");
    return 0;
}
