"""Fast evaluation of the panel field: near panels exactly, far groups of panels by multipole expansion
(docs/algorithms.md §6.10).

The `panels` model's field at a point is a sum over P constant-strength source panels,

    c(z) = Σ_j κ_j log((z - a_j)/(z - b_j)),      κ_j = σ_j e^{-iθ_j},

which costs a complex division, a logarithm and an arctangent per panel: about 30 ns, so 55 µs a point on a
scene of 1 800 panels.  Far from a group of panels the sum is smooth, and its Laurent series about the
group's centre c converges fast (|a - c|, |b - c| <= ρ < |w|, w = z - c):

    log((w - α)/(w - β)) = Σ_{k>=1} (β^k - α^k) / (k w^k)      (α = a - c, β = b - c)

so a group costs p complex multiply-adds instead of a transcendental function per panel.  The panels are
sorted into a binary tree (:class:`PanelTree`: boxes split at the median across their longer side, down to
``LEAF_SIZE`` panels); a point takes a node's expansion when ``ρ <= THETA |w|`` and otherwise opens it, down
to the leaves, whose panels it sums exactly (Barnes and Hut 1986, with the multipoles of Greengard and
Rokhlin 1987).

**Accuracy.**  With ``S = Σ_j |κ_j| l_j`` over the node's panels, ``|(β^k - α^k)/k| <= l ρ^{k-1}``, so the
series' tail after p terms is at most ``(S/|w|) r^p / (1 - r)`` with ``r = ρ/|w|``; each evaluation takes the
smallest p that makes this at most ``TOLERANCE (S/|w|)``: ``S/|w|`` is what the node's panels would give if
their fields did not cancel, so the error is 1e-12 of the far field's size, far below the model's own
error (a few per mille of the flow speed near walls, docs/algorithms.md §6.9).

**Same bits for one point or many.**  Each point is evaluated by the same compiled loop, with its own
coefficient set (``which``): the traversal, the expansions and the sums depend on nothing but the point
and its set, so a robot of a batch gets the bits it gets alone (numba compiles without fast-math, so no
multiply-add is fused, and a point's loop is the same whether it runs on one thread or several:
:func:`kernel_threads`).

numba is imported with this module, which the panel model imports on first use (start-up time).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numpy.typing import NDArray

#: Panels per leaf of the tree.
LEAF_SIZE = 32
#: A node's expansion is used at points farther than its radius over THETA.
THETA = 0.5
#: The truncation error of an expansion, relative to the size of its node's field (module docstring).
TOLERANCE = 1e-12
#: Points (or coefficient sets) per call from which the work is split over the cores: below, handing it to
#: threads costs more than it saves.
PARALLEL_POINTS = 1024
PARALLEL_SETS = 8


def _order(rate: float) -> int:
    """The smallest p with ``rate^p / (1 - rate) <= TOLERANCE`` (at least 1)."""
    return max(1, math.ceil(math.log(TOLERANCE * (1.0 - rate)) / math.log(rate)))


#: The expansion's highest order, reached at points just outside the opening distance.
ORDER = _order(THETA)
#: ``_ORDERS[i]`` is the order for ratios r up to ``(i + 1) THETA / len``: a lookup instead of two logs.
_BINS = 256
_ORDERS = np.array([_order((i + 1) * THETA / _BINS) for i in range(_BINS)], dtype=np.int64)


_POOL: tuple[ThreadPoolExecutor, int] | None = None  # the threads and their number


def kernel_threads() -> int:
    """Threads the kernels may use: ``APF_KERNEL_THREADS`` if set (a batch's worker processes set 1, since
    the workers already share the cores), else the usable cores.

    The kernels release the GIL and a pool of plain threads runs them on contiguous parts of the points: a
    point's result does not depend on the part it falls in.  (numba's own ``parallel=True`` was measured 8
    times slower than one thread on a loaded machine: its OpenMP layer spins while waiting.)"""
    value = os.environ.get("APF_KERNEL_THREADS")
    if value is not None:
        return max(1, int(value))
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _split(count: int, minimum: int) -> list[tuple[int, int]]:
    """``[(lo, hi), ...]``: ``range(count)`` in one part, or in one contiguous part per thread."""
    threads = kernel_threads() if count >= minimum else 1
    if threads <= 1:
        return [(0, count)]
    edges = np.linspace(0, count, threads + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _run(parts: list[tuple[int, int]], task) -> None:
    """``task(lo, hi)`` for every part: on the pool's threads when there are several."""
    global _POOL
    if len(parts) == 1:
        task(*parts[0])
        return
    if _POOL is None or _POOL[1] < len(parts):
        _POOL = (ThreadPoolExecutor(max_workers=len(parts), thread_name_prefix="apf-panel-tree"), len(parts))
    for future in [_POOL[0].submit(task, lo, hi) for lo, hi in parts]:
        future.result()


class PanelTree:
    """The panels of one model sorted into a binary tree of nodes with centres and radii (module docstring).

    ``order`` lists the panels leaf by leaf; a node holds ``order[lo:hi]``.  Nodes are numbered depth first
    (the root is 0, children after their parent), ``left``/``right`` are -1 at leaves.  A leaf's radius
    bounds its panels' ends; an inner node's bounds its children's discs, so that moving their expansions
    to its centre adds terms whose sizes sum to at most the bound on the result, and nothing is lost to
    cancellation (:func:`_multipoles`).
    """

    def __init__(self, z1: NDArray[np.complex128], z2: NDArray[np.complex128], leaf_size: int = LEAF_SIZE):
        z1 = np.asarray(z1, dtype=np.complex128)
        z2 = np.asarray(z2, dtype=np.complex128)
        middle = 0.5 * (z1 + z2)
        lo: list[int] = []
        hi: list[int] = []
        left: list[int] = []
        right: list[int] = []
        order: list[int] = []

        def build(panels: NDArray[np.intp]) -> int:
            node = len(lo)
            lo.append(len(order))
            hi.append(-1)
            left.append(-1)
            right.append(-1)
            if len(panels) <= leaf_size:
                order.extend(panels.tolist())
            else:
                points = middle[panels]
                across = np.ptp(points.real) >= np.ptp(points.imag)
                key = points.real if across else points.imag
                ranked = panels[np.argsort(key, kind="stable")]
                half = len(ranked) // 2
                left[node] = build(ranked[:half])
                right[node] = build(ranked[half:])
            hi[node] = len(order)
            return node

        build(np.arange(len(z1)))
        self.order = np.array(order, dtype=np.int64)
        self.lo = np.array(lo, dtype=np.int64)
        self.hi = np.array(hi, dtype=np.int64)
        self.left = np.array(left, dtype=np.int64)
        self.right = np.array(right, dtype=np.int64)
        self.z1 = z1[self.order]
        self.z2 = z2[self.order]
        self.lengths = np.abs(self.z2 - self.z1)
        count = len(self.lo)
        self.centre = np.zeros(count, dtype=np.complex128)
        self.radius = np.zeros(count)
        for node in range(count - 1, -1, -1):  # children before parents
            ends = np.concatenate(
                [self.z1[self.lo[node] : self.hi[node]], self.z2[self.lo[node] : self.hi[node]]]
            )
            centre = 0.5 * complex(ends.real.min() + ends.real.max(), ends.imag.min() + ends.imag.max())
            self.centre[node] = centre
            if self.left[node] < 0:
                radius = float(np.abs(ends - centre).max())
            else:
                children = (self.left[node], self.right[node])
                radius = max(abs(self.centre[c] - centre) + self.radius[c] for c in children)
            self.radius[node] = max(radius, 1e-300)
        # binomial coefficients C(l-1, k-1) for the shift of an expansion (exact in doubles up to 2^53)
        binomial = np.zeros((ORDER, ORDER))
        for n in range(ORDER):
            for k in range(n + 1):
                binomial[n, k] = math.comb(n, k)
        self.binomial = binomial

    @property
    def n_nodes(self) -> int:
        return len(self.lo)

    def permute(self, kappa: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """Coefficients ``κ`` (..., P) in the model's panel order, put in the tree's order (a copy)."""
        return np.ascontiguousarray(np.asarray(kappa, dtype=np.complex128)[..., self.order])

    def multipoles(self, kappa: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """Every node's expansion for each coefficient set ``kappa`` (K, P) in tree order: (K, nodes, ORDER),
        scaled by the node's radius (coefficient k is ``A_k / ρ^k``)."""
        kappa = np.ascontiguousarray(np.atleast_2d(kappa), dtype=np.complex128)
        if kappa.ndim != 2 or kappa.shape[1] != len(self.order):
            raise ValueError(f"expected coefficient sets of {len(self.order)} panels, got {kappa.shape}")
        out = np.zeros((kappa.shape[0], self.n_nodes, ORDER), dtype=np.complex128)

        def task(lo: int, hi: int) -> None:
            _multipoles(
                kappa[lo:hi], self.z1, self.z2, self.lo, self.hi, self.left, self.right, self.centre,
                self.radius, self.binomial, out[lo:hi],
            )  # fmt: skip

        _run(_split(kappa.shape[0], PARALLEL_SETS), task)
        return out

    def evaluate(
        self,
        z: NDArray[np.complex128],
        which: NDArray[np.int64],
        kappa: NDArray[np.complex128],
        multipoles: NDArray[np.complex128],
    ) -> NDArray[np.complex128]:
        """``Σ_j κ_j log((z - a_j)/(z - b_j))`` at points ``z`` (N,), point i with set ``which[i]`` of
        ``kappa`` (K, P, tree order) and ``multipoles`` (K, nodes, ORDER)."""
        z = np.ascontiguousarray(z, dtype=np.complex128).reshape(-1)
        which = np.ascontiguousarray(which, dtype=np.int64).reshape(-1)
        kappa = np.ascontiguousarray(kappa, dtype=np.complex128)
        multipoles = np.ascontiguousarray(multipoles, dtype=np.complex128)
        # the kernel does not check bounds: a mismatch here would read other memory, not fail
        if kappa.ndim != 2 or kappa.shape[1] < len(self.order):
            raise ValueError(
                f"expected coefficient sets of at least {len(self.order)} panels, got {kappa.shape}"
            )
        if multipoles.shape[0] != kappa.shape[0] or multipoles.shape[1] < self.n_nodes:
            raise ValueError(f"expansions {multipoles.shape} do not match {kappa.shape[0]} sets of this tree")
        if multipoles.shape[2] != ORDER:
            raise ValueError(f"expansions of order {multipoles.shape[2]}, expected {ORDER}")
        if z.shape != which.shape:
            raise ValueError("one coefficient set per point")
        outside = (
            which.any()
            if kappa.shape[0] == 1
            else len(which) and (which.min() < 0 or which.max() >= kappa.shape[0])
        )
        if outside:
            raise ValueError(f"a point's set is outside 0..{kappa.shape[0] - 1}")
        out = np.empty(z.shape, dtype=np.complex128)

        def task(lo: int, hi: int) -> None:
            _evaluate(
                z[lo:hi], which[lo:hi], kappa, multipoles, self.z1, self.z2, self.lo, self.hi, self.left,
                self.right, self.centre, self.radius, THETA, _ORDERS, out[lo:hi],
            )  # fmt: skip

        _run(_split(len(z), PARALLEL_POINTS), task)
        return out


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _multipoles(kappa, z1, z2, lo, hi, left, right, centre, radius, binomial, out):  # pragma: no cover
    for s in range(kappa.shape[0]):
        _multipoles_of_set(s, kappa, z1, z2, lo, hi, left, right, centre, radius, binomial, out)


@numba.njit(cache=True, error_model="numpy")
def _multipoles_of_set(
    s, kappa, z1, z2, lo, hi, left, right, centre, radius, binomial, out
):  # pragma: no cover
    """Set s: leaves from their panels, inner nodes by moving their children's expansions (children first)."""
    order = out.shape[2]
    nodes = lo.shape[0]
    shifted = np.zeros(order, dtype=np.complex128)
    powers = np.zeros(order, dtype=np.complex128)
    for node in range(nodes - 1, -1, -1):
        c = centre[node]
        rho = radius[node]
        if left[node] < 0:
            for j in range(lo[node], hi[node]):
                alpha = (z1[j] - c) / rho
                beta = (z2[j] - c) / rho
                # d_k = β^k - α^k by d_k = β d_{k-1} + (β - α) α^{k-1}, with β - α from the panel's ends
                # (exact for close ends; from the rounded α, β a panel of length l would lose ε ρ/l)
                step = (z2[j] - z1[j]) / rho
                alpha_power = 1.0 + 0.0j
                d = 0.0j
                k_j = kappa[s, j]
                for k in range(order):
                    d = beta * d + step * alpha_power
                    alpha_power = alpha_power * alpha
                    out[s, node, k] += k_j * d / (k + 1)
        else:
            # A child's scaled expansion Ã (centre c', radius ρ') about this node's centre c, radius ρ:
            # B̃_l = Σ_{k<=l} C(l-1, k-1) Ã_k x^k y^{l-k}, x = ρ'/ρ, y = (c' - c)/ρ, |y| + x <= 1
            for child in (left[node], right[node]):
                x = radius[child] / rho
                y = (centre[child] - c) / rho
                scale_power = 1.0
                for k in range(order):
                    scale_power *= x
                    shifted[k] = out[s, child, k] * scale_power
                powers[0] = 1.0
                for k in range(1, order):
                    powers[k] = powers[k - 1] * y
                for m in range(order):
                    total = 0.0j
                    for k in range(m + 1):
                        total += binomial[m, k] * shifted[k] * powers[m - k]
                    out[s, node, m] += total


@numba.njit(cache=True, error_model="numpy")
def _point(
    z, s, kappa, multipoles, z1, z2, lo, hi, left, right, centre, radius, theta, orders
):  # pragma: no cover
    """The panel sum at one point with coefficient set s: the traversal of the module docstring."""
    bins = orders.shape[0]
    stack = np.empty(64, dtype=np.int64)
    top = 0
    stack[0] = 0
    top = 1
    real = 0.0
    imag = 0.0
    while top > 0:
        top -= 1
        node = stack[top]
        w = z - centre[node]
        distance = abs(w)
        rho = radius[node]
        if rho <= theta * distance:
            index = int(rho / distance * bins / theta)
            p = orders[min(index, bins - 1)]
            u = rho / w
            series = multipoles[s, node, p - 1]
            for k in range(p - 2, -1, -1):
                series = series * u + multipoles[s, node, k]
            term = series * u
            real += term.real
            imag += term.imag
        elif left[node] < 0:
            # κ_j (ln|a/b| + i arg(a/b)), a = z - a_j, b = z - b_j, in real arithmetic: arg(a/b) =
            # arg(a conj(b)) and ln|a/b| = ln(|a|^2/|b|^2)/2 need no complex division and no hypot
            x, y = z.real, z.imag
            for j in range(lo[node], hi[node]):
                ax, ay = x - z1[j].real, y - z1[j].imag
                bx, by = x - z2[j].real, y - z2[j].imag
                log_ratio = 0.5 * math.log((ax * ax + ay * ay) / (bx * bx + by * by))
                angle = math.atan2(ay * bx - ax * by, ax * bx + ay * by)
                k = kappa[s, j]
                real += k.real * log_ratio - k.imag * angle
                imag += k.imag * log_ratio + k.real * angle
        else:
            stack[top] = right[node]
            stack[top + 1] = left[node]
            top += 2
    return complex(real, imag)


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _evaluate(z, which, kappa, multipoles, z1, z2, lo, hi, left, right, centre, radius, theta, orders,
              out):  # pragma: no cover  # fmt: skip
    for i in range(z.shape[0]):
        out[i] = _point(z[i], which[i], kappa, multipoles, z1, z2, lo, hi, left, right, centre, radius, theta,
                        orders)  # fmt: skip
