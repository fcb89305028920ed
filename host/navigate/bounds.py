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

and h_j(node) = α·(P_j - tol_mm) - φ(s, r) (the potentials telescope along a path:
its cost is at least α·Σ p_m + φ(end) - φ(s, r), and φ(end) >= 0). It is consistent:
for a move from node u to node v, h_j(u) - h_j(v) = α·(p_m(r) + σ) + φ(s', r') - φ(s, r)
<= c_m + α·d, which is at most the move's cost with its snap charge. A move that
reaches the goal ends within tol_mm of g, so P_j(end) <= tol_mm, P_j(u) - tol_mm <= p_m(r) and
h_j(u) <= c_m - φ(s', r') <= c_m. So every h_j is consistent, and so is the maximum over
j (and with the planner's facet bound): A* with it returns a cheapest path of the
lattice. Without obstacles the bound is nearly exact along the bearing j: (1) is the
dual of the relaxed problem "make progress P_j", whose optimum is α·P_j plus a
heading- and state-dependent offset.

The goal's heading. The potentials cannot know where the heading must end, so the
bound is sharpened per goal: with α fixed, give each move of the (state, relative
heading) graph the weight w_m(r) = c_m - α·p_m(r) and let D_j(s, r) be the least total
weight of a move sequence from (s, r) whose last move ends (exactly, before any snap)
within tol_deg of the goal's heading, taken relative to u_j; then
h_j(node) = α·(P_j - tol_mm) + D_j(s, r). Any lattice path from the node to the goal
costs Σ c_m + charges = Σ w_m + α·Σ p_m + charges >= D_j + α·(P_j - tol_mm), since
Σ (p_m + σ_m) = P_j - P_j(end) >= P_j - tol_mm and each charge is at least α·|σ_m|. It is
consistent the same way: D_j(u) <= w_m + D_j(v) (a shortest distance), so
h_j(u) - h_j(v) <= w_m + α·(p_m + σ) <= c_m + α·d, and a last move gives
h_j(u) <= α·p_m + w_m = c_m. No sequence at all (D_j infinite) means no move sequence
turns the robot to the goal's heading from there: the node cannot reach the goal. The
weights are >= φ(s') - φ(s) by (1), so the graph has no negative cycle and value
iteration settles within as many rounds as it has nodes (``Progress.table``; if it did
not, the bound falls back to -φ). Taking max over j of either form is consistent.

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
        t_src, t_head, t_p, t_c = [], [], [], []
        for s, (e, c, nxt) in enumerate(zip(ends, costs, next_state, strict=True)):
            q = e[:, 2] / self.bin
            lo, hi = np.rint(q - HALF_TOL).astype(np.int64), np.rint(q + HALF_TOL)
            hi = hi.astype(np.int64)
            for r in range(nbins):
                th = math.radians(r * self.bin)
                p = math.cos(th) * e[:, 0] - math.sin(th) * e[:, 1]
                t_src.append(np.full(len(p), s * nbins + r))
                t_head.append(r * self.bin + e[:, 2])
                t_p.append(p)
                t_c.append(c)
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
        # the heading graph's edges, weighted c_m - α·p_m(r): one per (source, target),
        # the lightest; sorted by source
        w = b_ub - self.alpha * p
        order = np.lexsort((w, dst, src))
        src, dst, w = src[order], dst[order], w[order]
        first = np.r_[True, (src[1:] != src[:-1]) | (dst[1:] != dst[:-1])]
        self._edges = src[first], dst[first], w[first]
        self._terminal = (np.concatenate(t_src), np.concatenate(t_head),
                          np.concatenate(t_c) - self.alpha * np.concatenate(t_p))
        self._tables: dict[tuple[float, float], np.ndarray | None] = {}

    def table(self, goal_heading: float, tol_deg: float) -> np.ndarray | None:
        """D[j, s·nbins + r]: the least Σ (c_m - α·p_m) over move sequences from state s at
        heading r (relative to u_j) whose last move ends within tol_deg of the goal's
        heading; None when value iteration did not settle (then only φ is used)."""
        key = (round(goal_heading % 360.0, 9), tol_deg)
        if key in self._tables:
            return self._tables[key]
        rows = self.k * self.nbins
        t_src, t_head, t_w = self._terminal
        d = np.full((self.nbins, rows), np.inf)
        for j in range(self.nbins):
            off = (t_head + j * self.bin - goal_heading + 180.0) % 360.0 - 180.0
            hit = np.abs(off) <= tol_deg + 1e-9
            np.minimum.at(d[j], t_src[hit], t_w[hit])
        src, dst, w = self._edges
        starts = np.flatnonzero(np.r_[True, src[1:] != src[:-1]])
        rows_of = src[starts]
        settled = False
        for _ in range(rows + 2):  # the reduced weights are >= 0 under φ: <= rows rounds
            best = np.minimum.reduceat(d[:, dst] + w[None, :], starts, axis=1)
            new = np.minimum(d[:, rows_of], best)
            if not (new < d[:, rows_of] - 1e-12).any():
                settled = True
                break
            d[:, rows_of] = new
        self._tables[key] = d if settled else None
        return self._tables[key]

    def h(self, cells: np.ndarray, bins: np.ndarray, states: np.ndarray, goal: np.ndarray,
          tol: tuple[float, float]) -> np.ndarray:
        """max over j of h_j at lattice nodes (cell centres, heading bins, states)."""
        if self.alpha <= 0.0 or not len(cells):
            return np.zeros(len(cells))
        ang = np.radians(np.arange(self.nbins) * self.bin)
        dx, dy = goal[0] - cells[:, 0], goal[1] - cells[:, 1]
        pj = dx[:, None] * np.cos(ang)[None, :] + dy[:, None] * np.sin(ang)[None, :]
        r = (np.asarray(bins)[:, None] - np.arange(self.nbins)[None, :]) % self.nbins
        d = self.table(float(goal[2]), tol[1])
        if d is None:
            off = -self.phi[np.asarray(states)[:, None], r]
        else:
            off = d[np.arange(self.nbins)[None, :], np.asarray(states)[:, None] * self.nbins + r]
        with np.errstate(invalid="ignore"):
            return np.nan_to_num((self.alpha * (pj - tol[0]) + off).max(axis=1), nan=np.inf)
