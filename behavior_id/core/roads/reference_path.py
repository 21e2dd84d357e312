"""A road's reference line and its curvilinear (Frenet) coordinates ``(s, d)``.

The reference is a polyline ``P_0 .. P_K`` in a right-handed world frame (ISO 8855: ``y`` to
the left of ``x``). ``s`` [m] is the arc length along it and ``d`` [m] the signed offset to its
left. Each vertex carries a **miter normal**

    N_i = (n_{i-1} + n_i) / (1 + n_{i-1} . n_i),       N_0 = n_0,  N_K = n_{K-1},

with ``n_i`` the unit left normal of segment ``i``: a point ``P_i + d N_i`` lies at the
perpendicular distance ``d`` from both segments that meet at ``P_i``. Inside segment ``i``
(direction ``t_i``, length ``L_i``, ``u`` [m] from ``P_i``) the normal is interpolated linearly,

    q(s, d) = P_i + u t_i + d (N_i + (u / L_i) (N_{i+1} - N_i)),      s = s_i + u,

so that a line parallel to the reference (a miter-joined offset polyline) has constant ``d``,
and the map is continuous across vertices, kinks included. The inverse solves that equation
for ``(u, d)``. Crossing it with ``m = N_i + (u / L_i) dN`` (``r = q - P_i``, ``a x b`` the 2-D
cross product ``a_x b_y - a_y b_x``) leaves the quadratic

    A u^2 + B u + C = 0,    A = -(t_i x dN) / L_i,   B = (r x dN) / L_i - t_i x N_i,   C = r x N_i,

solved in the cancellation-free form ``u = -2 C / (B + sign(B) sqrt(B^2 - 4 A C))``, which is
``u = r . t_i`` exactly on a straight run (``dN = 0``). Then ``d = (r - u t_i) . m / (m . m)``.
A point is assigned to the segment, among those adjacent to its nearest vertices, whose
solution has ``0 <= u <= L_i`` and the smallest ``|d|``. Before the start and after the end the
first and last segments extend straight on, with the normal of their end vertex.

Inside a segment next to a kink the interpolated normal is not perpendicular to it, so ``s``
of a point off the reference is not its foot point's arc length there; ``d`` is exact along
every parallel, and both are continuous.

The projection is valid within the distance from the reference at which interpolated normals
of neighbouring segments cross (on the inside of a bend, about its radius), which is far
wider than a road.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from behavior_id.core.argument_checks import finite, float_array, show

#: Nearest vertices whose adjacent segments are tried for each point.
CANDIDATE_VERTICES = 4
#: Slack on a segment's ends [m] when a point is assigned to it (the ends are shared).
END_SLACK = 1e-9


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2-D cross product ``a_x b_y - a_y b_x`` over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class ReferencePath:
    """A polyline reference line with the curvilinear coordinates of the module docstring.

    Args:
        points: Vertices ``(K + 1, 2)`` [m] in driving order, K >= 1; consecutive repeats are
            dropped.

    Raises:
        ValueError: On a wrong shape, a non-finite vertex, fewer than two distinct vertices,
            or a turn of 120 degrees or more between two segments.
    """

    def __init__(self, points: np.ndarray) -> None:
        points = finite("points", float_array("points", points, [(-1, 2)]))
        keep = np.concatenate([[True], np.any(np.diff(points, axis=0) != 0, axis=1)])
        points = np.ascontiguousarray(points[keep])
        if len(points) < 2:
            raise ValueError(f"points must hold at least two distinct vertices; got "
                             f"{show(points)}")
        delta = np.diff(points, axis=0)
        length = np.hypot(delta[:, 0], delta[:, 1])
        tangent = delta / length[:, None]
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])  # unit left normals n_i
        cos_turn = np.sum(normal[:-1] * normal[1:], axis=1)
        if np.any(cos_turn <= -0.5):
            bad = int(np.flatnonzero(cos_turn <= -0.5)[0]) + 1
            raise ValueError(f"points turn by 120 degrees or more at vertex {bad} "
                             f"({show(points[bad])}); a road's reference cannot")
        miter = np.empty_like(points)
        miter[0], miter[-1] = normal[0], normal[-1]
        miter[1:-1] = (normal[:-1] + normal[1:]) / (1.0 + cos_turn)[:, None]
        self.points = points
        self.length = length  # L_i
        self.tangent = tangent  # t_i
        self.miter = miter  # N_i
        self.s = np.concatenate([[0.0], np.cumsum(length)])  # s_i at the vertices
        self._tree = cKDTree(points)
        for name in ("points", "length", "tangent", "miter", "s"):
            getattr(self, name).flags.writeable = False

    @property
    def total_length(self) -> float:
        """Arc length of the reference [m]."""
        return float(self.s[-1])

    @property
    def n_segments(self) -> int:
        """Number of segments K."""
        return len(self.length)

    def _solve(self, q: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u, d)`` of points ``q`` (n, 2) in segments ``seg`` (n,), by the quadratic."""
        a_pt, t, L = self.points[seg], self.tangent[seg], self.length[seg]
        n_i, dn = self.miter[seg], self.miter[seg + 1] - self.miter[seg]
        r = q - a_pt
        A = -_cross(t, dn) / L
        B = _cross(r, dn) / L - _cross(t, n_i)
        C = _cross(r, n_i)
        root = np.sqrt(np.maximum(B * B - 4.0 * A * C, 0.0))
        denominator = B + np.where(B >= 0, root, -root)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(denominator != 0, -2.0 * C / denominator, np.nan)
        m = n_i + (u / L)[:, None] * dn
        d = np.sum((r - u[:, None] * t) * m, axis=1) / np.sum(m * m, axis=1)
        return u, d

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Curvilinear coordinates of world points.

        Args:
            xy: World positions ``(n, 2)`` [m]; NaN rows give NaN.

        Returns:
            ``s`` ``(n,)`` [m] along the reference (negative before its start, beyond
            :attr:`total_length` after its end) and ``d`` ``(n,)`` [m] to its left.
        """
        xy = float_array("xy", xy, [(-1, 2)])
        if self.n_segments == 1:  # one straight segment, extended both ways: two dot products
            r = xy - self.points[0]
            (tx, ty), (nx, ny) = self.tangent[0], self.miter[0]
            return r[:, 0] * tx + r[:, 1] * ty, r[:, 0] * nx + r[:, 1] * ny
        n = len(xy)
        s_out, d_out = np.full(n, np.nan), np.full(n, np.nan)
        ok = np.isfinite(xy).all(axis=1)
        if not ok.any():
            return s_out, d_out
        q = xy[ok]
        k = min(CANDIDATE_VERTICES, len(self.points))
        _, nearest = self._tree.query(q, k=k)
        nearest = np.asarray(nearest).reshape(len(q), k)
        last = self.n_segments - 1
        # the segments before and after each candidate vertex
        candidates = np.concatenate([np.clip(nearest - 1, 0, last),
                                     np.clip(nearest, 0, last)], axis=1)
        best_u = np.full(len(q), np.nan)
        best_d = np.full(len(q), np.inf)
        best_seg = np.zeros(len(q), dtype=np.int64)
        for j in range(candidates.shape[1]):
            seg = candidates[:, j]
            u, d = self._solve(q, seg)
            # extrapolate straight on before the first and after the last segment
            inside = (((u >= -END_SLACK) | (seg == 0))
                      & ((u <= self.length[seg] + END_SLACK) | (seg == last)))
            better = inside & np.isfinite(d) & (np.abs(d) < np.abs(best_d))
            best_u[better], best_d[better], best_seg[better] = u[better], d[better], seg[better]
        # before the start and after the end: straight on, with the end vertex's normal
        before = (best_seg == 0) & (best_u < 0)
        after = (best_seg == last) & (best_u > self.length[last])
        for outside, vertex, seg in ((before, 0, 0), (after, last + 1, last)):
            if outside.any():
                r = q[outside] - self.points[vertex]
                best_u[outside] = r @ self.tangent[seg] + (self.s[vertex] - self.s[seg])
                best_d[outside] = r @ self.miter[vertex]
        missing = ~np.isfinite(best_u)
        if missing.any():  # no segment takes it (beyond the validity range): nearest vertex
            vertex = nearest[missing, 0]
            seg = np.clip(vertex, 0, last)
            best_seg[missing] = seg
            best_u[missing] = np.where(vertex > last, self.length[seg], 0.0)
            r = q[missing] - self.points[vertex]
            normal = self.miter[vertex]
            best_d[missing] = np.sum(r * normal, axis=1) / np.sum(normal * normal, axis=1)
        s_out[ok] = self.s[best_seg] + best_u
        d_out[ok] = best_d
        return s_out, d_out

    def point(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """World positions ``(n, 2)`` of curvilinear coordinates ``s``, ``d`` ``(n,)`` [m].

        The inverse of :meth:`project`; before the start and after the end the first and last
        segments extend straight on.
        """
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        d = np.asarray(d, dtype=np.float64).reshape(-1)
        seg = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.n_segments - 1)
        u = s - self.s[seg]
        lam = np.clip(u / self.length[seg], 0.0, 1.0)  # the end normals beyond the ends
        m = self.miter[seg] + lam[:, None] * (self.miter[seg + 1] - self.miter[seg])
        return self.points[seg] + u[:, None] * self.tangent[seg] + d[:, None] * m

    def heading(self, s: np.ndarray) -> np.ndarray:
        """Heading [rad] of the reference's segment at ``s`` (counter-clockwise from x)."""
        s = np.asarray(s, dtype=np.float64)
        seg = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.n_segments - 1)
        return np.arctan2(self.tangent[seg, 1], self.tangent[seg, 0])
