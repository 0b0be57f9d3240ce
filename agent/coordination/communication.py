"""Communication topologies and local mean fields (pure numpy/scipy, no I/O).

A topology says whose phase each vehicle hears. All-to-all (the paper) is the special case
:data:`ALL_TO_ALL`, evaluated in O(N) through the mean-field form of eq. r. Any other topology is
a sparse neighbour structure (CSR adjacency ``A``, ``A[i, j] = 1`` when ``i`` hears ``j``; each
vehicle always hears itself), evaluated by one sparse mat-vec, i.e. in time linear in the edges.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from agent.arrays import FloatArray, IntArray

if TYPE_CHECKING:  # scipy is imported where a sparse topology is built (not for all-to-all)
    import scipy.sparse as sp


@dataclass(frozen=True)
class AllToAll:
    """Every vehicle hears every vehicle."""


ALL_TO_ALL = AllToAll()


@dataclass(frozen=True)
class SparseTopology:
    """Neighbour structure as a CSR adjacency matrix (rows hear columns, self loops included)."""

    adjacency: sp.csr_matrix

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.adjacency.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of directed links, self loops included."""
        return int(self.adjacency.nnz)


Topology = AllToAll | SparseTopology


def _with_self_loops(rows: IntArray, cols: IntArray, n: int) -> SparseTopology:
    import scipy.sparse as sp

    r = np.concatenate([rows, np.arange(n)])
    c = np.concatenate([cols, np.arange(n)])
    a = sp.csr_matrix((np.ones(r.size), (r, c)), shape=(n, n))
    a.data[:] = 1.0  # duplicates summed by the constructor are links, not weights
    return SparseTopology(a)


def from_edges(rows: ArrayLike, cols: ArrayLike, n: int) -> SparseTopology:
    """Topology from directed links ``rows[k]`` hears ``cols[k]`` (self loops are added)."""
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    if r.shape != c.shape:
        raise ValueError(f"rows and cols differ in shape: {r.shape} vs {c.shape}")
    if r.size and (r.min() < 0 or c.min() < 0 or r.max() >= n or c.max() >= n):
        raise ValueError(f"vehicle index out of range [0, {n}) in topology edges")
    return _with_self_loops(r, c, n)


def radius(xy_m: ArrayLike, radius_m: float) -> SparseTopology:
    """Vehicles hear every vehicle within ``radius_m`` [m] (symmetric, Euclidean)."""
    from scipy.spatial import cKDTree

    if not radius_m > 0:
        raise ValueError(f"radius_m must be > 0, got {radius_m!r}")
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    n = pts.shape[0]
    pairs = cKDTree(pts).query_pairs(radius_m, output_type="ndarray").astype(np.int64)
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    return _with_self_loops(rows, cols, n)


def k_nearest(xy_m: ArrayLike, k: int) -> SparseTopology:
    """Each vehicle hears its ``k`` nearest other vehicles (directed)."""
    from scipy.spatial import cKDTree

    if k < 1:
        raise ValueError(f"k must be >= 1, got {k!r}")
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    n = pts.shape[0]
    kk = min(k + 1, n)
    if n <= 1:
        return _with_self_loops(np.zeros(0, np.int64), np.zeros(0, np.int64), n)
    _, idx = cKDTree(pts).query(pts, k=kk)
    idx = np.asarray(idx, dtype=np.int64).reshape(n, kk)
    rows = np.repeat(np.arange(n), kk)
    return _with_self_loops(rows, idx.ravel(), n)


def from_groups(member_groups: list[ArrayLike], n: int) -> SparseTopology:
    """Vehicles hear every vehicle that shares one of their groups.

    ``member_groups[i]`` lists the group labels (ints) vehicle ``i`` belongs to, e.g. its corridor
    and its next intersections (the corridor topology).
    """
    rows_l: list[int] = []
    labels: list[int] = []
    for i, g in enumerate(member_groups):
        for lab in np.atleast_1d(np.asarray(g, dtype=np.int64)):
            rows_l.append(i)
            labels.append(int(lab))
    if not rows_l:
        return _with_self_loops(np.zeros(0, np.int64), np.zeros(0, np.int64), n)
    import scipy.sparse as sp

    rows = np.asarray(rows_l, dtype=np.int64)
    lab = np.asarray(labels, dtype=np.int64)
    _, inv = np.unique(lab, return_inverse=True)
    m = sp.csr_matrix((np.ones(rows.size), (rows, inv)), shape=(n, int(inv.max()) + 1))
    a = (m @ m.T).tocsr()
    a.data[:] = 1.0
    a = a.tolil()
    a.setdiag(1.0)
    return SparseTopology(a.tocsr())


def local_order_parameter(
    theta_rad: ArrayLike, topology: Topology
) -> tuple[FloatArray, FloatArray]:
    """Per-vehicle coherence ``r_i`` in [0, 1] and mean phase ``Psi_i`` in (-pi, pi].

    Each vehicle's order parameter (eq. r) is taken over the vehicles it hears. For all-to-all the
    result is the network order parameter broadcast to every vehicle (O(N)); for a sparse topology
    it is one sparse mat-vec (O(edges)).
    """
    theta = np.asarray(theta_rad, dtype=np.float64)
    n = theta.size
    if n == 0:
        return np.zeros(0), np.zeros(0)
    z = np.exp(1j * theta)
    if isinstance(topology, AllToAll):
        zm = z.mean()
        r = np.full(n, min(1.0, abs(zm)))
        psi = np.full(n, float(np.angle(zm)))
        return r, psi
    if topology.n != n:
        raise ValueError(f"topology has {topology.n} vehicles, phases have {n}")
    a = topology.adjacency
    deg = np.asarray(a.sum(axis=1)).ravel()
    zi = (a @ z) / deg
    return np.minimum(1.0, np.abs(zi)), np.angle(zi)


def mean_field(
    theta_rad: ArrayLike, topology: Topology
) -> tuple[float, float] | tuple[FloatArray, FloatArray]:
    """The mean field ``(r, Psi)`` the vehicles couple to: one shared scalar pair for all-to-all,
    per-vehicle arrays (:func:`local_order_parameter`) for a sparse topology.

    The scalar form lets the coordination step skip per-vehicle wraps of a field all share.
    """
    if isinstance(topology, AllToAll):
        theta = np.asarray(theta_rad, dtype=np.float64)
        if theta.size == 0:
            return 0.0, 0.0
        zm = np.exp(1j * theta).mean()
        return min(1.0, float(abs(zm))), float(np.angle(zm))
    return local_order_parameter(theta_rad, topology)


def phase_sums(
    theta_rad: ArrayLike, group: ArrayLike, n_groups: int
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Per-group sums ``(sum cos theta, sum sin theta, count)`` of the phases [rad].

    ``group[j]`` in ``[0, n_groups)`` is the group of phase ``j`` (roadside aggregation: the
    intersection the vehicle approaches). Summed in the order of ``theta_rad``.
    """
    theta = np.asarray(theta_rad, dtype=np.float64).ravel()
    g = np.asarray(group, dtype=np.int64).ravel()
    if theta.shape != g.shape:
        raise ValueError(f"theta_rad and group differ in shape: {theta.shape} vs {g.shape}")
    if n_groups < 1 or (g.size and (g.min() < 0 or g.max() >= n_groups)):
        raise ValueError(f"group index out of range [0, {n_groups})")
    c = np.zeros(n_groups)
    s = np.zeros(n_groups)
    np.add.at(c, g, np.cos(theta))
    np.add.at(s, g, np.sin(theta))
    return c, s, np.bincount(g, minlength=n_groups).astype(np.int64)


def mean_field_from_sums(
    sum_cos: ArrayLike, sum_sin: ArrayLike, count: ArrayLike
) -> tuple[float, float]:
    """Network order parameter (eq. r) from per-group sums: ``r`` in [0, 1], ``Psi`` in
    (-pi, pi]; ``(0, 0)`` with no phases.

    ``r exp(i Psi) = sum_g (C_g + i S_g) / sum_g n_g``: the same quantity as
    :func:`local_order_parameter` with :data:`ALL_TO_ALL` over the union of the groups (up to
    the rounding of the summation order).
    """
    n = int(np.sum(np.asarray(count, dtype=np.int64)))
    if n <= 0:
        return 0.0, 0.0
    zm = complex(float(np.sum(sum_cos)), float(np.sum(sum_sin))) / n
    return min(1.0, abs(zm)), float(np.angle(zm))
