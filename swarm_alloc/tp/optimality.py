"""Reduced vectors and the batched test "is plan X optimal for direction c?" (DESIGN §2–4).

Only the reduced matrix matters: c̃_ij = c_11 − c_i1 − c_1j + c_ij for i, j ≥ 2 (eq. 9), a vector of
d = (m − 1)(n − 1) entries, row-major over the cells (i, j), i, j ≥ 1 (0-based).  A *direction* is a c̃ given as a
vector of length d; the matrix with zero first row and column and c̃ in the rest is its representative.

Optimality of a plan X (maximization) is certified by potentials u, v with u_i + v_j = c_ij on the support of X and
u_i + v_j ≥ c_ij elsewhere.  :class:`PlanCertificate` precomputes, once per plan, the *linear* map from a direction
to the reduced costs r_ij = c_ij − ũ_i − ṽ_j of potentials rooted in each connected component of the support.
For a spanning-tree support that settles it (X optimal iff r ≤ 0); a degenerate support (a forest of p components)
leaves one free shift per component, and X is optimal iff the difference constraints s_P − s_Q ≥ r_ij have a
solution, i.e. the component graph with arc weights −r_ij has no negative cycle (a batched Floyd–Warshall over the
p ≤ m + n components).  Everything is vectorized over many directions and many plans at once.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.reduced_lpp import reduced_matrix

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]
Bools = NDArray[np.bool_]

#: slack, in units of a unit-length direction, below which a reduced cost counts as zero (rounding)
NUMERIC_SLACK = 1e-9


def reduced_dimension(m: int, n: int) -> int:
    """d = (m − 1)(n − 1), the number of free cells of the reduced LPP."""
    return (m - 1) * (n - 1)


def reduced_vector(value: ArrayLike) -> Floats:
    """c̃ of eq. (9) as a vector of length (m − 1)(n − 1): c̃_ij = c_11 − c_i1 − c_1j + c_ij, i, j ≥ 2."""
    c = np.asarray(value, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 2 or c.shape[1] < 2:
        raise InvalidProblemError(f"value: expected an (m, n) matrix with m, n ≥ 2, got shape {c.shape}")
    return np.ascontiguousarray(reduced_matrix(c).ravel())


def reduced_batch(values: ArrayLike) -> Floats:
    """Reduced vectors of a stack of matrices (K, m, n) → (K, d)."""
    c = np.asarray(values, dtype=np.float64)
    k = c.shape[0]
    return (c[:, 1:, 1:] - c[:, 1:, :1] - c[:, :1, 1:] + c[:, :1, :1]).reshape(k, -1)


def unit(vector: ArrayLike) -> Floats:
    """The vector scaled to unit length (a zero vector raises InvalidProblemError)."""
    v = np.asarray(vector, dtype=np.float64)
    norm = float(np.linalg.norm(v))
    if not np.isfinite(norm) or norm == 0.0:
        raise InvalidProblemError("direction: expected a nonzero finite vector")
    return v / norm


def matrix_from_reduced(direction: ArrayLike, m: int, n: int, base: ArrayLike | None = None) -> Floats:
    """A representative (m, n) matrix of the direction c̃.

    Without ``base`` the first row and column are zero and the rest is c̃.  With ``base`` (an (m, n) matrix, e.g.
    the prior) the first row and column are the base's and c̃ is scaled to the length of the base's reduced vector,
    so the representative is in the base's units.  Every representative has the same optimal plans.
    """
    c_red = np.asarray(direction, dtype=np.float64).reshape(m - 1, n - 1)
    out = np.zeros((m, n))
    if base is None:
        out[1:, 1:] = c_red
        return out
    b = np.asarray(base, dtype=np.float64)
    scale = float(np.linalg.norm(reduced_vector(b)))
    norm = float(np.linalg.norm(c_red))
    if scale > 0.0 and norm > 0.0:
        c_red = c_red * (scale / norm)
    out[0, :] = b[0, :]
    out[:, 0] = b[:, 0]
    # c_ij = c̃_ij − c_11 + c_i1 + c_1j (eq. 9 solved for c_ij)
    out[1:, 1:] = c_red - b[0, 0] + b[1:, :1] + b[:1, 1:]
    return out


def angle_between(u: ArrayLike, v: ArrayLike) -> float:
    """Angle in degrees between two reduced vectors (or two matrices, compared by their reduced vectors)."""
    a = np.asarray(u, dtype=np.float64)
    b = np.asarray(v, dtype=np.float64)
    if a.ndim == 2:
        a = reduced_vector(a)
    if b.ndim == 2:
        b = reduced_vector(b)
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def plan_normals(plan: ArrayLike) -> Floats:
    """The outward unit normals (k, d) of the reduced LPP's constraints active at ``plan`` (DESIGN §3).

    One normal per zero cell of the full plan: x_11 = 0 → all entries −1/√d (constraint 10); x_i1 = 0 → row i − 1
    all +1/√(n − 1) (11); x_1j = 0 → column j − 1 all +1/√(m − 1) (12); x_ij = 0 (i, j ≥ 2) → −1 at (i − 1, j − 1).
    Rows are in row-major order of the zero cells.
    """
    x = np.asarray(plan)
    m, n = x.shape
    normals: list[Floats] = []
    for i in range(m):
        for j in range(n):
            if x[i, j] != 0:
                continue
            v = np.zeros((m - 1, n - 1))
            if i == 0 and j == 0:
                v[:, :] = -1.0 / np.sqrt((m - 1) * (n - 1))
            elif j == 0:
                v[i - 1, :] = 1.0 / np.sqrt(n - 1)
            elif i == 0:
                v[:, j - 1] = 1.0 / np.sqrt(m - 1)
            else:
                v[i - 1, j - 1] = -1.0
            normals.append(v.ravel())
    if not normals:
        return np.zeros((0, (m - 1) * (n - 1)))
    return np.array(normals)


@dataclass(frozen=True, eq=False)
class PlanCertificate:
    """The optimality certificate of one plan as a linear map of the direction.

    Attributes:
        shape: (m, n).
        reduced_costs: float64 (m·n, d); row i·n + j maps a direction c̃ (d,) to r_ij = c_ij − ũ_i − ṽ_j, for the
            representative with zero first row and column and potentials rooted at 0 in every component.
        group: int64 (m·n,); for a cell that constrains the shifts, P·p + Q (row i in component P, column j in
            component Q; the constraint is s_P − s_Q ≥ r_ij); −1 for a tree cell of the support (r = 0 there).
        equality: bool (m·n,); support cells that close a cycle (X is not a vertex): they also need r_ij ≥ 0.
        components: p, the number of connected components of the support graph.
    """

    shape: tuple[int, int]
    reduced_costs: Floats
    group: Ints
    equality: Bools
    components: int

    @classmethod
    def of(cls, plan: ArrayLike) -> PlanCertificate:
        """Build the certificate of an (m, n) plan (nonnegative flows; only its support matters)."""
        x = np.asarray(plan)
        if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] < 2:
            raise InvalidProblemError(f"plan: expected an (m, n) array with m, n ≥ 2, got shape {x.shape}")
        if (x < 0).any():
            raise InvalidProblemError("plan: expected nonnegative flows")
        m, n = x.shape
        mn = m * n
        support = x > 0
        # potentials as linear maps of the full matrix c (m·n,): u_i = U[i] @ c, v_j = V[j] @ c
        u_map = np.zeros((m, mn))
        v_map = np.zeros((n, mn))
        comp = np.full(m + n, -1, dtype=np.int64)
        tree = np.zeros((m, n), dtype=bool)
        p = 0
        rows_of = [np.flatnonzero(support[i]) for i in range(m)]
        cols_of = [np.flatnonzero(support[:, j]) for j in range(n)]
        for start in range(m + n):
            if comp[start] >= 0:
                continue
            comp[start] = p
            queue = deque([start])
            while queue:
                node = queue.popleft()
                if node < m:
                    i = node
                    for j in rows_of[i]:
                        if comp[m + j] < 0:
                            comp[m + j] = p
                            tree[i, j] = True
                            # v_j = c_ij − u_i
                            v_map[j] = -u_map[i]
                            v_map[j, i * n + j] += 1.0
                            queue.append(m + int(j))
                else:
                    j = node - m
                    for i in cols_of[j]:
                        if comp[i] < 0:
                            comp[i] = p
                            tree[i, j] = True
                            # u_i = c_ij − v_j
                            u_map[i] = -v_map[j]
                            u_map[i, i * n + j] += 1.0
                            queue.append(int(i))
            p += 1
        # r_ij = c_ij − u_i − v_j
        full = -(u_map[:, None, :] + v_map[None, :, :]).reshape(mn, mn)
        full[np.arange(mn), np.arange(mn)] += 1.0
        free = (np.arange(1, m)[:, None] * n + np.arange(1, n)[None, :]).ravel()
        reduced_costs = np.ascontiguousarray(full[:, free])
        group = (comp[:m, None] * p + comp[None, m:]).ravel().astype(np.int64)
        group[tree.ravel()] = -1
        equality = (support & ~tree).ravel()
        return cls((m, n), reduced_costs, group, equality, p)


class CertificateStack:
    """Many plans' certificates, stacked for one batched test against many directions.

    >>> import numpy as np
    >>> x = np.array([[2, 0, 0], [0, 1, 1]])
    >>> stack = CertificateStack([x])
    >>> stack.optimal(np.array([[1.0, 1.0], [-1.0, -1.0]])).tolist()
    [[True, False]]
    """

    def __init__(self, plans: Sequence[ArrayLike | PlanCertificate]) -> None:
        certificates = [c if isinstance(c, PlanCertificate) else PlanCertificate.of(c) for c in plans]
        if not certificates:
            raise InvalidProblemError("plans: expected at least one plan")
        shapes = {c.shape for c in certificates}
        if len(shapes) != 1:
            raise InvalidProblemError(f"plans: expected plans of one shape, got {sorted(shapes)}")
        self.shape: tuple[int, int] = certificates[0].shape
        self.size = len(certificates)
        self.components: Ints = np.array([c.components for c in certificates], dtype=np.int64)
        rows: list[Floats] = []
        signs: list[Floats] = []
        seg_plan: list[Ints] = []
        seg_group: list[Ints] = []
        seg_len: list[Ints] = []
        for s, cert in enumerate(certificates):
            # constraint rows grouped by shift-graph arc; a cycle-closing support cell also needs r ≥ 0 (sign −1)
            cells = np.flatnonzero(cert.group >= 0)
            extra = np.flatnonzero(cert.equality & (cert.group >= 0))
            groups = np.concatenate([cert.group[cells], cert.group[extra]])
            order = np.argsort(groups, kind="stable")
            all_cells = np.concatenate([cells, extra])[order]
            rows.append(cert.reduced_costs[all_cells])
            signs.append(np.concatenate([np.ones(cells.size), -np.ones(extra.size)])[order])
            unique, counts = np.unique(groups[order], return_counts=True)
            seg_plan.append(np.full(unique.size, s, dtype=np.int64))
            seg_group.append(unique.astype(np.int64))
            seg_len.append(counts.astype(np.int64))
        self._rows: Floats = np.ascontiguousarray(np.concatenate(rows))
        self._signs: Floats = np.concatenate(signs)
        lengths = np.concatenate(seg_len)
        self._starts: Ints = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        self._seg_plan: Ints = np.concatenate(seg_plan)
        self._seg_group: Ints = np.concatenate(seg_group)

    def optimal(self, directions: ArrayLike, tolerance: float = 0.0) -> Bools:
        """(S, K) bool: plan s is optimal (within ``tolerance``) for direction k; ``directions`` (K, d) or (d,).

        With ``tolerance`` τ > 0 the test asks for potentials with u_i + v_j ≥ c_ij − τ (an indifference band:
        the plan then loses at most τ per unit of work against the optimum).
        """
        d = np.asarray(directions, dtype=np.float64)
        if d.ndim == 1:
            d = d[None, :]
        k = d.shape[0]
        chunk = max(1, 2_000_000 // max(1, self._rows.shape[0]))
        if k > chunk:
            return np.concatenate([self.optimal(d[s : s + chunk], tolerance) for s in range(0, k, chunk)], axis=1)
        slack = tolerance + NUMERIC_SLACK * np.abs(d).max(axis=1)
        # arc weight of each constraint row: τ − r (a shortest-path arc P → Q of the shift graph)
        weights = slack[None, :] - (self._rows @ d.T) * self._signs[:, None]
        seg_min = np.minimum.reduceat(weights, self._starts, axis=0)
        out = np.ones((self.size, k), dtype=bool)
        for p in np.unique(self.components):
            plans = np.flatnonzero(self.components == p)
            local = np.full(self.size, -1, dtype=np.int64)
            local[plans] = np.arange(plans.size)
            segs = np.flatnonzero(self.components[self._seg_plan] == p)
            graph = np.full((plans.size, p, p, k), np.inf)
            g = self._seg_group[segs]
            graph[local[self._seg_plan[segs]], g // p, g % p] = seg_min[segs]
            # Floyd–Warshall: a negative cycle (some D_PP < 0) means no shifts satisfy the constraints
            for via in range(p if p > 1 else 0):
                graph = np.minimum(graph, graph[:, :, via : via + 1, :] + graph[:, via : via + 1, :, :])
            diag = graph[:, np.arange(p), np.arange(p), :]
            out[plans] = (diag >= 0.0).all(axis=1)
        return out


def is_optimal(plan: ArrayLike, value: ArrayLike, tolerance: float = 0.0) -> bool:
    """Whether ``plan`` maximizes Σ value·x among plans with its row and column sums (within ``tolerance``)."""
    c = np.asarray(value, dtype=np.float64)
    scale = float(np.linalg.norm(reduced_vector(c)))
    if scale == 0.0:
        return True
    return bool(CertificateStack([plan]).optimal(reduced_vector(c) / scale, tolerance / scale)[0, 0])
