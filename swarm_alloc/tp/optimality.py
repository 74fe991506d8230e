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

import itertools
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.sparse import csgraph

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.reduced_lpp import reduced_matrix

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]
Bools = NDArray[np.bool_]

#: slack, in units of a unit-length direction, below which a reduced cost counts as zero (rounding)
NUMERIC_SLACK = 1e-9
#: elements per temporary array of the batched test (directions are taken in chunks to stay below it)
CHUNK_ELEMENTS = 1_000_000
#: constraint rows per plan that screen the directions of a later chunk before a plan is tested in full
SCREEN_ROWS = 12
#: directions of the first chunk, whose every row is computed to pick the screening rows
PROBE_DIRECTIONS = 16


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

    The cells of a zero row or column (no supply, or no capacity: an idle drone, an empty class) are left out:
    there every cell is zero whatever the values, their constraints hold with both signs (the feasible set is flat
    along them) and their normals span directions the plan says nothing about — summed, they would pull the
    seed's estimate and the cone fit's reference towards negative values in that row or column.
    """
    x = np.asarray(plan)
    m, n = x.shape
    live_row = (x != 0).any(axis=1)
    live_col = (x != 0).any(axis=0)
    normals: list[Floats] = []
    for i in range(m):
        for j in range(n):
            if x[i, j] != 0 or not live_row[i] or not live_col[j]:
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
    """The optimality certificate of one plan: the spanning forest of its support, rooted in each component.

    Nodes are rows 0..m − 1 and columns m..m + n − 1.  Potentials rooted at 0 in every component follow the forest
    (u_i = c_ij − v_j for a row below column j, v_j = c_ij − u_i for a column below row i), so the reduced cost
    r_ij = c_ij − ũ_i − ṽ_j of every cell is a linear map of the direction (:attr:`reduced_costs`).

    Attributes:
        shape: (m, n).
        group: int64 (m·n,); for a cell that constrains the shifts, P·p + Q (row i in component P, column j in
            component Q; the constraint is s_P − s_Q ≥ r_ij); −1 for a tree cell of the support (r = 0 there).
        equality: bool (m·n,); support cells that close a cycle (X is not a vertex): they also need r_ij ≥ 0.
        components: p, the number of connected components of the support graph.
        component: int64 (m + n,), each node's component.
        parent: int64 (m + n,), the node each node's potential is taken from (−1: its component's root).
        parent_cell: int64 (m + n,), the cell i·n + j linking a node to its parent (−1 for a root).
        depth: int64 (m + n,), each node's depth in the forest (0 for a root).
    """

    shape: tuple[int, int]
    group: Ints
    equality: Bools
    components: int
    component: Ints
    parent: Ints
    parent_cell: Ints
    depth: Ints

    @classmethod
    def of(cls, plan: ArrayLike) -> PlanCertificate:
        """Build the certificate of an (m, n) plan (nonnegative flows; only its support matters)."""
        x = np.asarray(plan)
        _check_flows(x, x.shape)
        m, n = x.shape
        support = x > 0
        rows_of: list[list[int]] = [[] for _ in range(m)]
        cols_of: list[list[int]] = [[] for _ in range(n)]
        for i, j in zip(*np.nonzero(support), strict=True):
            rows_of[int(i)].append(int(j))
            cols_of[int(j)].append(int(i))
        comp = [-1] * (m + n)
        parent = [-1] * (m + n)
        parent_cell = [-1] * (m + n)
        depth = [0] * (m + n)
        tree = np.zeros(m * n, dtype=bool)
        p = 0
        # breadth first from every unvisited node in order: rows in column order, columns in row order
        for start in range(m + n):
            if comp[start] >= 0:
                continue
            comp[start] = p
            if not (rows_of[start] if start < m else cols_of[start - m]):
                p += 1  # a zero row or column: a component of its own (a swarm's idle drones)
                continue
            queue = deque([start])
            while queue:
                node = queue.popleft()
                if node < m:
                    for j in rows_of[node]:
                        if comp[m + j] < 0:
                            comp[m + j], parent[m + j], depth[m + j] = p, node, depth[node] + 1
                            parent_cell[m + j] = node * n + j
                            queue.append(m + j)
                else:
                    for i in cols_of[node - m]:
                        if comp[i] < 0:
                            comp[i], parent[i], depth[i] = p, node, depth[node] + 1
                            parent_cell[i] = i * n + node - m
                            queue.append(i)
            p += 1
        component = np.array(comp, dtype=np.int64)
        cell_parent = np.array(parent_cell, dtype=np.int64)
        tree[cell_parent[cell_parent >= 0]] = True
        group = (component[:m, None] * p + component[None, m:]).ravel()
        group[tree] = -1
        equality = support.ravel() & ~tree
        return cls(
            (m, n),
            group,
            equality,
            p,
            component,
            np.array(parent, dtype=np.int64),
            cell_parent,
            np.array(depth, dtype=np.int64),
        )

    @classmethod
    def many(cls, plans: Sequence[ArrayLike]) -> list[PlanCertificate]:
        """The certificates of many (m, n) plans of one shape, built together (:func:`_forests`): the same as
        :meth:`of` one by one, field for field, at a fraction of the time for a few dozen plans or more."""
        arrays = [np.asarray(x) for x in plans]
        if not arrays:
            return []
        shapes = {x.shape for x in arrays}
        if len(shapes) != 1:
            raise InvalidProblemError(f"plans: expected plans of one shape, got {sorted(shapes)}")
        x = np.stack(arrays)
        _check_flows(x, x.shape[1:])
        s_count, m, n = x.shape
        support = x > 0
        component, parent, parent_cell, depth, components = _forests(support)
        tree = np.zeros((s_count, m * n), dtype=bool)
        s_tree, node = np.nonzero(parent_cell >= 0)
        tree[s_tree, parent_cell[s_tree, node]] = True
        group = (component[:, :m, None] * components[:, None, None] + component[:, None, m:]).reshape(s_count, -1)
        group[tree] = -1
        equality = support.reshape(s_count, -1) & ~tree
        return [
            cls((m, n), group[k], equality[k], int(components[k]), component[k], parent[k], parent_cell[k], depth[k])
            for k in range(s_count)
        ]

    @cached_property
    def reduced_costs(self) -> Floats:
        """float64 (m·n, d); row i·n + j maps a direction c̃ (d,) to r_ij = c_ij − ũ_i − ṽ_j, for the
        representative with zero first row and column."""
        m, n = self.shape
        mn = m * n
        # potentials as linear maps of the full matrix c (m·n,): pot[node] = e_cell − pot[parent] down the forest
        pot = np.zeros((m + n, mn))
        for node in np.argsort(self.depth, kind="stable"):
            if self.parent[node] >= 0:
                pot[node] = -pot[self.parent[node]]
                pot[node, self.parent_cell[node]] += 1.0
        # r_ij = c_ij − u_i − v_j
        full = -(pot[:m, None, :] + pot[None, m:, :]).reshape(mn, mn)
        full[np.arange(mn), np.arange(mn)] += 1.0
        free = (np.arange(1, m)[:, None] * n + np.arange(1, n)[None, :]).ravel()
        return np.ascontiguousarray(full[:, free])


def _check_flows(x: NDArray[Any], plan_shape: tuple[int, ...]) -> None:
    """One plan's or a stack's flows ``x``, each plan of ``plan_shape``: (m, n) with m, n ≥ 2, nonnegative."""
    if len(plan_shape) != 2 or plan_shape[0] < 2 or plan_shape[1] < 2:
        raise InvalidProblemError(f"plan: expected an (m, n) array with m, n ≥ 2, got shape {plan_shape}")
    if (x < 0).any():
        raise InvalidProblemError("plan: expected nonnegative flows")


def _forests(support: Bools) -> tuple[Ints, Ints, Ints, Ints, Ints]:
    """The forests :meth:`PlanCertificate.of` builds, for S supports (S, m, n) at once, node for node the same.

    Returns (component, parent, parent_cell, depth), each int64 (S, m + n), and the components per plan p (S,).
    The components are numbered in the order of their smallest node (rows first), as ``of``'s loop over the start
    nodes numbers them; the search is level by level: a node's parent is its neighbour one level up that ``of``'s
    queue holds first, and the queue order of a level is (the parent's queue order, the node's index).
    """
    s_count, m, n = support.shape
    nodes = m + n
    plan, row, col = np.nonzero(support)
    graph = sparse.csr_matrix(
        (np.ones(plan.size, dtype=np.int8), (plan * nodes + row, plan * nodes + m + col)),
        shape=(s_count * nodes, s_count * nodes),
    )
    _count, labels = csgraph.connected_components(graph, directed=False)
    # a component's root is its smallest node: the first of its label in node order
    _, roots = np.unique(labels, return_index=True)
    roots.sort()
    first_root = np.searchsorted(roots, np.arange(s_count) * nodes)
    root_number = np.arange(roots.size) - first_root[roots // nodes]
    label_number = np.empty(labels.max(initial=-1) + 1, dtype=np.int64)
    label_number[labels[roots]] = root_number
    component = label_number[labels].reshape(s_count, nodes)
    components = np.bincount(roots // nodes, minlength=s_count).astype(np.int64)
    depth = np.full((s_count, nodes), -1, dtype=np.int64)
    depth.flat[roots] = 0
    parent = np.full((s_count, nodes), -1, dtype=np.int64)
    parent_cell = np.full((s_count, nodes), -1, dtype=np.int64)
    rank = np.zeros((s_count, nodes), dtype=np.int64)  # queue order within a level (compared within a plan)
    big = np.iinfo(np.int64).max
    level = 0
    while True:
        # every component with support is rooted at a row: rows at even levels, columns at odd ones
        if level % 2 == 0:
            edges = support & (depth[:, :m, None] == level) & (depth[:, None, m:] < 0)
            keys = np.where(edges, rank[:, :m, None], big)
            via = keys.argmin(axis=1)  # (S, n): the row each column is reached from
            s_new, j_new = np.nonzero(edges.any(axis=1))
            from_node = via[s_new, j_new]
            new = m + j_new
            cells = from_node * n + j_new
        else:
            edges = support & (depth[:, m:][:, None, :] == level) & (depth[:, :m, None] < 0)
            keys = np.where(edges, rank[:, None, m:], big)
            via = keys.argmin(axis=2)  # (S, m): the column each row is reached from
            s_new, new = np.nonzero(edges.any(axis=2))
            col_from = via[s_new, new]
            from_node = m + col_from
            cells = new * n + col_from
        if s_new.size == 0:
            break
        depth[s_new, new] = level + 1
        parent[s_new, new] = from_node
        parent_cell[s_new, new] = cells
        order = np.lexsort((new, rank[s_new, from_node], s_new))
        rank[s_new[order], new[order]] = np.arange(order.size)
        level += 1
    return component, parent, parent_cell, depth, components


class CertificateStack:
    """Many plans' certificates, stacked for one batched test against many directions.

    The test computes, per direction, the potentials of every plan down its forest and the reduced costs of the
    cells that constrain it, all plans at once.  A node without support (a zero row or column) is a component of
    its own whose arcs all point one way (a pure source or sink of the shift graph): it lies on no cycle, so its
    cells are left out — the answer is the same, and a swarm's idle drones cost nothing.

    >>> import numpy as np
    >>> x = np.array([[2, 0, 0], [0, 1, 1]])
    >>> stack = CertificateStack([x])
    >>> stack.optimal(np.array([[1.0, 1.0], [-1.0, -1.0]])).tolist()
    [[True, False]]
    """

    def __init__(self, plans: Sequence[ArrayLike | PlanCertificate]) -> None:
        given = [c for c in plans if not isinstance(c, PlanCertificate)]
        built = iter(PlanCertificate.many(given) if len(given) > 1 else [PlanCertificate.of(c) for c in given])
        certificates = [c if isinstance(c, PlanCertificate) else next(built) for c in plans]
        if not certificates:
            raise InvalidProblemError("plans: expected at least one plan")
        shapes = {c.shape for c in certificates}
        if len(shapes) != 1:
            raise InvalidProblemError(f"plans: expected plans of one shape, got {sorted(shapes)}")
        self.shape: tuple[int, int] = certificates[0].shape
        self.size = len(certificates)
        m, n = self.shape
        nodes = m + n
        self.dimension = reduced_dimension(m, n)
        # a cell's index in the direction, or d (a zero appended) for the first row and column
        free = np.full((m, n), self.dimension, dtype=np.int64)
        free[1:, 1:] = np.arange(self.dimension).reshape(m - 1, n - 1)
        free_of_cell = free.ravel()
        comp = np.stack([c.component for c in certificates])  # (S, m + n)
        sizes = np.stack([np.bincount(c.component, minlength=nodes) for c in certificates])  # (S, m + n)
        live_comp = sizes >= 2
        # renumber the components with support 0..p'−1 per plan
        new_id = np.cumsum(live_comp, axis=1) - 1
        self.live_components: Ints = live_comp.sum(axis=1).astype(np.int64)
        node_comp = np.take_along_axis(new_id, comp, axis=1)  # (S, m + n)
        node_live = np.take_along_axis(live_comp, comp, axis=1)
        # potentials: per depth level, (node, parent) as flat indices s·(m + n) + node, and the linking cell
        parent = np.stack([c.parent for c in certificates])
        depth = np.stack([c.depth for c in certificates])
        cell = np.stack([c.parent_cell for c in certificates])
        below = (parent >= 0) & node_live
        # the potentials' rows: the roots first (potential 0), then the nodes level by level, so that each level's
        # potentials are one block of rows written in place (position[s·(m + n) + node] is a node's row)
        position = np.zeros(self.size * nodes, dtype=np.int64)
        filled = int(self.size * nodes - below.sum())
        position[np.flatnonzero(~below.ravel())] = np.arange(filled)
        self._levels: list[tuple[int, int, Ints, Ints]] = []
        for level in range(1, int(depth.max(initial=0)) + 1):
            s, node = np.nonzero(below & (depth == level))
            flat = s * nodes + node
            position[flat] = np.arange(filled, filled + flat.size)
            self._levels.append(
                (filled, filled + flat.size, position[s * nodes + parent[s, node]], free_of_cell[cell[s, node]])
            )
            filled += flat.size
        self._roots = int(self.size * nodes - below.sum())
        # the constraint rows: cells between live nodes (not tree cells), and the cycle-closing cells again (r ≥ 0)
        groups = np.stack([c.group for c in certificates])  # (S, m·n)
        equality = np.stack([c.equality for c in certificates])
        live_cell = (node_live[:, :m, None] & node_live[:, None, m:]).reshape(self.size, m * n)
        p_live = self.live_components[:, None]
        regroup = (node_comp[:, :m, None] * p_live[:, :, None] + node_comp[:, None, m:]).reshape(self.size, m * n)
        s1, c1 = np.nonzero(live_cell & (groups >= 0))
        s2, c2 = np.nonzero(live_cell & equality & (groups >= 0))
        plan_of = np.concatenate([s1, s2])
        cells = np.concatenate([c1, c2])
        signs = np.concatenate([np.ones(s1.size), -np.ones(s2.size)])
        key = regroup[plan_of, cells]
        order = np.lexsort((key, plan_of))  # stable: by plan, then by arc
        plan_of, cells, signs, key = plan_of[order], cells[order], signs[order], key[order]
        self._row_free: Ints = free_of_cell[cells]
        self._row_u: Ints = position[plan_of * nodes + cells // n]
        self._row_v: Ints = position[plan_of * nodes + m + cells % n]
        self._signs: Floats = signs
        first = np.ones(plan_of.size, dtype=bool)
        first[1:] = (plan_of[1:] != plan_of[:-1]) | (key[1:] != key[:-1])
        self._starts: Ints = np.flatnonzero(first).astype(np.int64)
        self._seg_plan: Ints = plan_of[self._starts]
        self._seg_group: Ints = key[self._starts]
        # a row of an arc from a component to itself decides alone: slack − sign · r < 0 there is a negative cycle
        p_row = self.live_components[plan_of]
        self._self_arc: Bools = key // np.maximum(p_row, 1) == key % np.maximum(p_row, 1)
        self._plan_rows: Ints = np.searchsorted(plan_of, np.arange(self.size + 1)).astype(np.int64)
        self._plan_segs: Ints = np.searchsorted(self._seg_plan, np.arange(self.size + 1)).astype(np.int64)
        self._row_plan: Ints = plan_of
        self.rows = int(plan_of.size)

    def optimal(self, directions: ArrayLike, tolerance: float = 0.0) -> Bools:
        """(S, K) bool: plan s is optimal (within ``tolerance``) for direction k; ``directions`` (K, d) or (d,).

        With ``tolerance`` τ > 0 the test asks for potentials with u_i + v_j ≥ c_ij − τ (an indifference band:
        the plan then loses at most τ per unit of work against the optimum).
        """
        out: Bools = self.optimal_levels(directions, [tolerance])[0]
        return out

    def optimal_levels(self, directions: ArrayLike, tolerances: ArrayLike) -> Bools:
        """(L, S, K) bool: :meth:`optimal` at each of L tolerances, the reduced costs computed once.

        Directions are taken in chunks.  The first chunk computes every constraint row; it also picks, per plan,
        the :data:`SCREEN_ROWS` rows of its self-arcs most often violated there.  Each later chunk computes those
        rows first and then every row only of the (plan, direction) pairs that survive them: exact (a violated
        self-arc row is a negative cycle at every tolerance up to the largest), and cheap when most plans are
        optimal for few directions.  Every weight is computed by the same operations whichever pairs are, so the
        answer does not depend on the chunks.
        """
        d = np.asarray(directions, dtype=np.float64)
        if d.ndim == 1:
            d = d[None, :]
        taus = np.atleast_1d(np.asarray(tolerances, dtype=np.float64))
        k = d.shape[0]
        out = np.ones((taus.size, self.size, k), dtype=bool)
        if self.rows == 0 or k == 0 or taus.size == 0:
            return out
        top = float(taus.max())
        chunk = max(1, CHUNK_ELEMENTS // max(self.rows, self.size * sum(self.shape)))
        # the first chunk (every row computed) is kept short: it only has to show which rows screen best
        bounds = [0, *range(min(chunk, PROBE_DIRECTIONS), k, chunk), k]
        screen: Ints | None = None
        has_rows = self._plan_rows[1:] > self._plan_rows[:-1]
        for s, stop in itertools.pairwise(bounds):
            part = d[s:stop]
            values, pot, slack = self._potentials(part)
            if screen is None:
                weights = self._weights(values, pot, slack, None)
                seg_min = np.minimum.reduceat(weights, self._starts, axis=0)
                for level, tau in enumerate(taus):
                    out[level, :, s:stop] = self._decide(seg_min + tau, None)
                screen = self._screen_rows(weights, top)
                continue
            out[:, has_rows, s:stop] = False  # plans without constraint rows stay optimal everywhere
            plans, ks = np.nonzero(self._survivors(values, pot, slack, screen, top) & has_rows[:, None])
            if plans.size == 0:
                continue
            lengths = self._plan_rows[plans + 1] - self._plan_rows[plans]
            rows = _ranges(self._plan_rows, plans)
            column = np.repeat(ks, lengths)
            weights = self._pair_weights(values, pot, slack, rows, column)
            # each pair's segments start where its plan's do, shifted to where the pair's rows begin
            segs = _ranges(self._plan_segs, plans)
            offsets = np.cumsum(lengths) - lengths - self._plan_rows[plans]
            seg_min = np.minimum.reduceat(
                weights, self._starts[segs] + np.repeat(offsets, np.diff(self._plan_segs)[plans])
            )[:, None]
            owner = np.repeat(np.arange(plans.size), np.diff(self._plan_segs)[plans])
            for level, tau in enumerate(taus):
                got = _no_negative_cycle(seg_min + tau, owner, self._seg_group[segs], self.live_components[plans])
                out[level, plans, s + ks] = got[:, 0]
        return out

    def _potentials(self, d: Floats) -> tuple[Floats, Floats, Floats]:
        """(values (d + 1, K): the directions with a zero appended for the first row and column; pot (S·(m + n), K):
        every plan's potentials, in the rows of ``_levels``; slack (K,))."""
        k = d.shape[0]
        m, n = self.shape
        values = np.zeros((self.dimension + 1, k))
        values[: self.dimension] = d.T
        pot = np.empty((self.size * (m + n), k))
        pot[: self._roots] = 0.0
        for start, stop, parent, free in self._levels:
            # u_i = c_ij − v_j (a row below column j), v_j = c_ij − u_i (a column below row i)
            block = pot[start:stop]
            np.take(values, free, axis=0, out=block)
            block -= np.take(pot, parent, axis=0)
        return values, pot, NUMERIC_SLACK * np.abs(d).max(axis=1)

    def _weights(self, values: Floats, pot: Floats, slack: Floats, rows: Ints | None) -> Floats:
        """(rows, K): the arc weight slack − sign · r of the constraint rows ``rows`` (None: all)."""
        free, u, v = self._row_free, self._row_u, self._row_v
        signs = self._signs
        if rows is not None:
            free, u, v, signs = free[rows], u[rows], v[rows], signs[rows]
        # r_ij = c_ij − u_i − v_j
        r = np.take(values, free, axis=0)
        other = np.take(pot, u, axis=0)
        r -= other
        np.take(pot, v, axis=0, out=other)
        r -= other
        r *= signs[:, None]  # × ±1: exact
        # arc weight of each constraint row: slack − sign · r (a shortest-path arc P → Q of the shift graph)
        np.subtract(slack[None, :], r, out=r)
        return r

    def _pair_weights(self, values: Floats, pot: Floats, slack: Floats, rows: Ints, column: Ints) -> Floats:
        """(R,): the arc weight of constraint row ``rows[q]`` for direction ``column[q]`` — the operations of
        :meth:`_weights`, element for element."""
        k = values.shape[1]
        index = self._row_free[rows] * k
        index += column
        r = values.ravel().take(index)
        np.multiply(self._row_u[rows], k, out=index)
        index += column
        r -= pot.ravel().take(index)
        np.multiply(self._row_v[rows], k, out=index)
        index += column
        r -= pot.ravel().take(index)
        r *= self._signs[rows]  # × ±1: exact, as the sign flip of the other rows
        out: Floats = slack.take(column)
        out -= r
        return out

    def _screen_rows(self, weights: Floats, top: float) -> Ints:
        """Per plan, the :data:`SCREEN_ROWS` self-arc rows most often violated (at tolerance ``top``) by the
        directions of ``weights`` (all rows, K), the most violated first; sorted by plan."""
        count = (weights + top < 0.0).sum(axis=1)
        depth = weights.min(axis=1)
        eligible = np.flatnonzero(self._self_arc)
        plans = self._row_plan[eligible]
        order = eligible[np.lexsort((depth[eligible], -count[eligible], plans))]
        plans = self._row_plan[order]
        first = np.searchsorted(plans, plans)  # each row's position's first index of its plan
        rank = np.arange(order.size) - first
        return order[rank < SCREEN_ROWS]

    def _survivors(self, values: Floats, pot: Floats, slack: Floats, screen: Ints, top: float) -> Bools:
        """(S, K): the (plan, direction) pairs that no screening row rules out."""
        alive = np.ones((self.size, values.shape[1]), dtype=bool)
        if screen.size == 0:
            return alive
        weights = self._weights(values, pot, slack, screen)
        plans = self._row_plan[screen]
        starts = np.flatnonzero(np.concatenate([[True], plans[1:] != plans[:-1]]))
        alive[plans[starts]] = np.minimum.reduceat(weights, starts, axis=0) + top >= 0.0
        return alive

    def _decide(self, seg_min: Floats, subset: tuple[Ints, Ints] | None) -> Bools:
        """(plans, K): no negative cycle in each plan's shift graph of arc weights ``seg_min`` (segments, K) —
        every plan's, or those of ``subset`` = (plans, their segments)."""
        plans_in, segs_in = (np.arange(self.size), np.arange(self._seg_plan.size)) if subset is None else subset
        local = np.full(self.size, -1, dtype=np.int64)
        local[plans_in] = np.arange(plans_in.size)
        return _no_negative_cycle(
            seg_min, local[self._seg_plan[segs_in]], self._seg_group[segs_in], self.live_components[plans_in]
        )


def _no_negative_cycle(seg_min: Floats, seg_owner: Ints, seg_group: Ints, components: Ints) -> Bools:
    """(O, K): no negative cycle in each owner's shift graph — owner o has ``components[o]`` nodes, and segment g
    (of ``seg_owner[g]``) the arc weights ``seg_min[g]`` (K,) from node ``seg_group[g] // p`` to ``% p``."""
    k = seg_min.shape[1]
    p_of_seg = components[seg_owner]
    out = np.ones((components.size, k), dtype=bool)
    single = np.flatnonzero(p_of_seg == 1)
    # one component: a single arc, from it to itself
    out[seg_owner[single]] = seg_min[single] >= 0.0
    for p in np.flatnonzero(np.bincount(components, minlength=2)[2:]) + 2:
        owners = np.flatnonzero(components == p)
        index = np.full(components.size, -1, dtype=np.int64)
        index[owners] = np.arange(owners.size)
        segs = np.flatnonzero(p_of_seg == p)
        # (from, to, owner, direction): the long axes innermost
        graph = np.full((p, p, owners.size, k), np.inf)
        g = seg_group[segs]
        graph[g // p, g % p, index[seg_owner[segs]]] = seg_min[segs]
        # Floyd–Warshall: a negative cycle (some D_PP < 0) means no shifts satisfy the constraints
        for via in range(p):
            graph = np.minimum(graph, graph[:, via : via + 1] + graph[via : via + 1, :])
        diag = graph[np.arange(p), np.arange(p)]
        out[owners] = (diag >= 0.0).all(axis=0)
    return out


def _ranges(bounds: Ints, which: Ints) -> Ints:
    """The concatenated index ranges bounds[w] .. bounds[w + 1] − 1 for w in ``which``."""
    lengths = bounds[which + 1] - bounds[which]
    total = int(lengths.sum())
    offsets = np.repeat(bounds[which] - (np.cumsum(lengths) - lengths), lengths)
    out: Ints = np.arange(total, dtype=np.int64) + offsets
    return out


def is_optimal(plan: ArrayLike, value: ArrayLike, tolerance: float = 0.0) -> bool:
    """Whether ``plan`` maximizes Σ value·x among plans with its row and column sums (within ``tolerance``)."""
    c = np.asarray(value, dtype=np.float64)
    scale = float(np.linalg.norm(reduced_vector(c)))
    if scale == 0.0:
        return True
    return bool(CertificateStack([plan]).optimal(reduced_vector(c) / scale, tolerance / scale)[0, 0])
