"""The planner's second heuristic: progress toward the goal along a direction, with
potentials on the behaviour state and the heading relative to that direction.

``planner.rate_facets`` bounds the cost of covering a distance D by D/vmax, vmax the
fastest chord per cost of any move. Chords have no direction, so vmax can come from a
move that no path can repeat: on the paper's I-shape, a switch 11 -> 01 adds 8 mm to a
17 mm cycle (25 mm in 4 transitions) and ends where the backward switch adds 8 mm to a
backward cycle; alternating them makes no progress, but both count at 6.3 mm per
transition, where the gait sustains 5.7. And a robot that moves along its own x axis
must face the goal first, which the chords do not see either.

The bound. Fix a world direction u_j at the angle j·bin (a multiple of the lattice's
heading bin). For a lattice node (cell centre c, heading bin b, state s) let
P_j = (g - c)·u_j (what is left of the goal's position g along u_j) and r = b - j (mod
nbins), its heading relative to u_j. A move m from heading bin b moves the exact end
along u_j by p_m(r) = (R(r·bin)·(dx_m, dy_m))·u_0 (u_0 the x axis: the lattice is
invariant under turns by whole bins), turns the heading to bin r + sh_m, sh_m =
rint(dθ_m/bin) (both roundings when dθ_m/bin is within 1e-7 of a half: the lattice's
own rounding of a wrapped angle may go either way) and ends in state s'_m. Then the end
snaps to its cell's centre, moving P_j by σ, |σ| <= d (the snap's distance), and the
move is charged c_m + SNAP_CHARGE·max_f(α_f·d + β_f·a) >= c_m + SNAP_CHARGE/(2·vmax)·d
(the facets f include (1/vmax, 0) and (0, 1/wmax)).

Take α in [0, SNAP_CHARGE/(2·vmax)] and potentials φ(s, r) >= 0 with, for every state
s, relative heading r and move m from s (each rounding of the heading),

    α·p_m(r) + φ(s'_m, r + sh_m) - φ(s, r) <= c_m.                          (1)

and h_j(node) = α·(P_j - tol_mm) - φ(s, r). It is consistent: for a move from node u to
node v, h_j(u) - h_j(v) = α·(p_m(r) + σ) + φ(s', r') - φ(s, r) <= c_m + α·d, which is
at most the move's cost with its snap charge. A move that reaches the goal ends within
tol_mm of g, so P_j(end) <= tol_mm, P_j(u) - tol_mm <= p_m(r) and
h_j(u) <= c_m - φ(s', r') <= c_m. So every h_j is consistent, and so is the maximum over
j (and with the planner's facet bound): A* with it returns a cheapest path of the
lattice. Without obstacles the bound is nearly exact along the bearing j: (1) is the
dual of the relaxed problem "make progress P_j", whose optimum is α·P_j plus a
heading- and state-dependent offset.

(α, φ) is the optimum of one LP (scipy's linprog, HiGHS): maximise α·P_REF - mean φ
subject to (1), then scaled down to be exactly feasible so that the solver's rounding
cannot make the bound exceed a path's cost. It depends on the library, the cycles and
the heading bin only, and is kept in the library's cache for the replans.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

P_REF = 1000.0  # mm: the LP's objective weighs the rate at this range against φ
HALF_TOL = 1e-7


class Progress:
    """(α, φ) of the module docstring and the heuristic max_j h_j they give."""

    def __init__(self, ends: list[np.ndarray], costs: list[np.ndarray],
                 next_state: list[np.ndarray], nbins: int, alpha_max: float):
        self.nbins, self.k = nbins, len(ends)
        self.bin = 360.0 / nbins
        rows_src, rows_dst, coef, rhs = [], [], [], []
        for s, (e, c, nxt) in enumerate(zip(ends, costs, next_state, strict=True)):
            q = e[:, 2] / self.bin
            lo, hi = np.rint(q - HALF_TOL).astype(np.int64), np.rint(q + HALF_TOL)
            hi = hi.astype(np.int64)
            for r in range(nbins):
                th = math.radians(r * self.bin)
                p = math.cos(th) * e[:, 0] - math.sin(th) * e[:, 1]
                for sh, use in ((lo, slice(None)), (hi[hi != lo], hi != lo)):
                    n = len(sh)
                    rows_src.append(np.full(n, s * nbins + r))
                    rows_dst.append(nxt[use] * nbins + (r + sh) % nbins)
                    coef.append(p[use])
                    rhs.append(c[use])
        src, dst = np.concatenate(rows_src), np.concatenate(rows_dst)
        p, b_ub = np.concatenate(coef), np.concatenate(rhs)
        m, nphi = len(src), self.k * nbins
        ones = np.ones(m)
        a_ub = coo_matrix((np.concatenate([p, ones, -ones]),
                           (np.tile(np.arange(m), 3), np.concatenate([np.zeros(m, int),
                                                                      1 + dst, 1 + src]))),
                          shape=(m, 1 + nphi)).tocsr()
        obj = np.r_[-P_REF, np.full(nphi, 1.0 / nphi)]
        res = linprog(obj, A_ub=a_ub, b_ub=b_ub,
                      bounds=[(0.0, alpha_max)] + [(0.0, None)] * nphi, method="highs")
        if res.status != 0:
            x = np.zeros(1 + nphi)
        else:
            x = np.maximum(res.x, 0.0)
            x[0] = min(x[0], alpha_max)
            lhs = a_ub @ x
            over = lhs > b_ub
            if over.any():  # scale (α, φ) down onto the polyhedron
                x *= float(np.min(b_ub[over] / lhs[over]))
            x *= 1.0 - 1e-12
        self.alpha = float(x[0])
        self.phi = x[1:].reshape(self.k, nbins)

    def h(self, cells: np.ndarray, bins: np.ndarray, states: np.ndarray, goal: np.ndarray,
          tol_mm: float) -> np.ndarray:
        """max over j of h_j at lattice nodes (cell centres, heading bins, states)."""
        if self.alpha <= 0.0 or not len(cells):
            return np.zeros(len(cells))
        ang = np.radians(np.arange(self.nbins) * self.bin)
        dx, dy = goal[0] - cells[:, 0], goal[1] - cells[:, 1]
        pj = dx[:, None] * np.cos(ang)[None, :] + dy[:, None] * np.sin(ang)[None, :]
        r = (np.asarray(bins)[:, None] - np.arange(self.nbins)[None, :]) % self.nbins
        phi = self.phi[np.asarray(states)[:, None], r]
        return (self.alpha * (pj - tol_mm) - phi).max(axis=1)
