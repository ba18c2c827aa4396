"""The thesis's global reproduction by A* search on a time-expanded lattice (§5.4.3).

Layer ℓ of the lattice is one time step (every ``stride``-th of the skill); its nodes are
configurations around the constraint means: an anchor configuration a(ℓ) that tracks the
product of the task Gaussians (a greedy pass without obstacles, i.e. IK solutions of the
constraint means), displaced by a task-space grid of offsets δ_j mapped to joint space with the
damped least-squares matrix, q_j = a(ℓ) + A(a(ℓ)) δ_j. A node costs the normalised Euclidean
(Mahalanobis) distance to all constraints, ½[Σ_i (f(q) − μ_i)ᵀ P_i (f(q) − μ_i) + Σ (q − μ̃)²/σ̃²],
plus ½‖Δq‖²/σ_m² for the motion from its predecessor. A node's actions are the moves to the
next layer's offsets at most ``reach`` grid cells away per axis; an edge exists when the joint
step is within the velocity limits and the sphere model keeps the margin at both ends and on
the chords between the end points' sphere centres (the cheap stand-in for sampling FK along it). The
heuristic is the thesis's: the cost of the product-of-Gaussians mean summed over the remaining
layers, which never exceeds the true remaining cost (the joint term's least value is 0).

The lattice is never built: networkx's ``astar_path`` walks :class:`LazyLatticeGraph`, whose
adjacency is generated when A* expands a node (an eager 100 × 2000 lattice costs 6 s and
0.9 GB, as measured when this module was written); a layer's node configurations and costs are computed the first time
the search reaches it.
"""

from __future__ import annotations

import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Iterator

import networkx as nx
import numpy as np

from ..errors import ConfigError
from . import greedy
from .geometry import ObstacleSet
from .kinematics import PointEffector, effector_position, limits, position_jacobian
from .supports import baseline_obstacles, support_free_steps, support_settings
from .targets import EffectorTargets, effector_targets, wrap_angles

__all__ = ["AStarSettings", "AStarResult", "Lattice", "LazyLatticeGraph", "plan", "GOAL"]

GOAL = ("goal",)
"""The virtual goal node, reached at no cost from every node of the last layer."""


@dataclass(frozen=True)
class AStarSettings:
    """Settings of the A* baseline.

    grid: offsets per task-space axis (odd; grid³ nodes per layer); spacing: distance between
    offsets (m); reach: the actions of a node — moves to offsets at most ``reach`` grid cells
    away per axis in the next layer ((2·reach + 1)³ of them); stride: skill steps per lattice layer; motion_sigma: σ_m of the smoothness cost
    (rad per layer); max_joint_step: cap on |Δq| per layer (rad; None: velocity limits × dt);
    collision_margin: clearance every collision sphere keeps (m); damping: λ of the offset mapping;
    max_expansions: give up (``found=False``) after this many expanded nodes; supports: the scene's supports (the
    table) are obstacles too, the hand exempt near a grasp and a release (:mod:`.supports`), at
    ``min(collision_margin, support_margin)`` of the task's inference settings.
    """

    grid: int = 7
    spacing: float = 0.05
    reach: int = 1
    stride: int = 1
    motion_sigma: float = 0.2
    max_joint_step: float | None = 0.3
    collision_margin: float = 0.01
    damping: float = 0.05
    use_joint_constraints: bool = True
    max_expansions: int = 200_000
    supports: bool = True

    def __post_init__(self) -> None:
        if self.grid < 1 or self.grid % 2 == 0:
            raise ConfigError(f"AStarSettings.grid: expected an odd number ≥ 1, got {self.grid}")
        if self.reach < 0:
            raise ConfigError(f"AStarSettings.reach: expected ≥ 0, got {self.reach}")
        if self.stride < 1:
            raise ConfigError(f"AStarSettings.stride: expected ≥ 1, got {self.stride}")
        for name in ("spacing", "motion_sigma", "damping"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"AStarSettings.{name}: expected a positive number, got {getattr(self, name)}")


@dataclass
class AStarResult:
    """An A* reproduction: joint trajectory (L, n) on the skill's steps and search statistics."""

    q: np.ndarray  # (L, n)
    t: np.ndarray  # (L,) s
    effector: np.ndarray  # (L, 3)
    found: bool
    cost: float  # lattice path cost (inf when not found)
    min_clearance: float  # m, sphere model along the returned trajectory (all skill steps)
    expanded_nodes: int
    layers_built: int
    layers: int
    nodes_per_layer: int
    seconds: float
    extras: dict[str, Any] = field(default_factory=dict)


class Lattice:
    """The time-expanded lattice of one reproduction problem, generated on demand.

    Nodes are ``(layer, j)`` tuples; layer 0 holds only the start ``(0, 0)``. ``successors`` builds
    a node's outgoing edges; ``layer(ℓ)`` computes (once) layer ℓ's configurations, effector
    positions, node costs and collision flags. ``free`` (L, S) bool: the spheres the supports do not count for at
    each skill step (:func:`.supports.support_free_steps`; None: all count); ``support_margin`` the clearance kept
    from a support (None: ``collision_margin``).
    """

    def __init__(self, chain: Any, targets: EffectorTargets, anchors: np.ndarray, steps: np.ndarray,
                 obstacles: ObstacleSet, settings: AStarSettings, q0: np.ndarray, dt: float,
                 free: np.ndarray | None = None, support_margin: float | None = None):
        self.chain, self.targets, self.obstacles, self.settings = chain, targets, obstacles, settings
        self.anchors = anchors  # (layers, n)
        self.steps = steps  # (layers,) skill step index of each layer
        self.q0 = q0
        # per layer and per edge (layer ℓ to ℓ + 1: free at any skill step it spans) the spheres free of the supports
        self.free_nodes = None if free is None else free[steps]
        self.free_edges = None if free is None else np.array(
            [free[a:b + 1].any(axis=0) for a, b in zip(steps[:-1], steps[1:])] or np.zeros((0, free.shape[1]), bool))
        # the broad phase (exact below a sphere's radius + margin) pays with a table, whose top face is one product per
        # sphere; without one the exact pass is faster (U-shape of boxes: 5.0 s against 11.0 s)
        self.within = len(obstacles.supports) > 0
        self.margins = np.full(len(obstacles), settings.collision_margin)
        if support_margin is not None:
            self.margins[obstacles.supports] = min(settings.collision_margin, float(support_margin))
        m = settings.grid
        self.cells = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3)
        self.offsets = (self.cells - m // 2) * settings.spacing
        r = np.arange(-settings.reach, settings.reach + 1)
        self.moves = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
        self.lower, self.upper = limits(chain)
        vel = np.asarray(getattr(chain, "velocity_limits", np.full(chain.n, np.inf)), dtype=float)
        cap = np.where(np.isfinite(vel) & (vel > 0), vel * dt * settings.stride, np.inf)
        if settings.max_joint_step is not None:
            cap = np.minimum(cap, settings.max_joint_step)
        self.cap = cap
        self._layers: dict[int, dict[str, np.ndarray]] = {}
        self.expanded = 0
        # admissible heuristic: least possible cost of every later layer (task part at the product mean)
        _, _, residual = targets.combined()
        bound = 0.5 * residual[steps]
        self._h = np.concatenate([np.cumsum(bound[::-1])[::-1][1:], [0.0]])  # h[ℓ] = Σ_{ℓ' > ℓ} bound

    @property
    def n_layers(self) -> int:
        """Number of layers (the first is the start)."""
        return len(self.steps)

    @property
    def layers_built(self) -> int:
        """How many layers have been materialised so far."""
        return len(self._layers)

    def node_costs(self, q: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Constraint cost ½ Σ squared whitened errors (P,) and effector positions (P, 3) at skill step."""
        x = effector_position(self.chain, q)
        diff = x[:, None, :] - self.targets.mean[step][None]
        cost = np.einsum("pri,rij,prj->p", diff, self.targets.precision[step], diff)
        if self.targets.joint_mean is not None:
            dq = wrap_angles(q - self.targets.joint_mean[step])
            cost = cost + np.sum(dq**2 * self.targets.joint_precision[step], axis=-1)
        return 0.5 * cost, x

    def layer(self, ell: int) -> dict[str, np.ndarray]:
        """Configurations, effectors, costs and collision flags of layer ℓ (computed once)."""
        if ell not in self._layers:
            if ell == 0:
                q = self.q0[None]
            else:
                a = self.anchors[ell]
                J = position_jacobian(self.chain, a)
                A = J.T @ np.linalg.inv(J @ J.T + self.settings.damping**2 * np.eye(3))
                q = np.clip(a[None] + self.offsets @ A.T, self.lower, self.upper)
            cost, x = self.node_costs(q, int(self.steps[ell]))
            centers = np.asarray(self.chain.sphere_centers(q))
            free = None if self.free_nodes is None else self.free_nodes[ell]
            self._layers[ell] = {"q": q, "x": x, "cost": cost, "centers": centers,
                                 "free": self._clear(centers, free)}
        return self._layers[ell]

    def _clear(self, centers: np.ndarray, free: np.ndarray | None = None) -> np.ndarray:
        """True where every sphere of the (..., S, 3) centres keeps the margin (sphere model); ``free`` (S,) the
        spheres that do not count the supports."""
        if not len(self.obstacles):
            return np.ones(centers.shape[:-2], dtype=bool)
        radii = np.asarray(self.chain.sphere_radii)
        reach = np.broadcast_to(radii + self.margins.max() + 1e-6, centers.shape[:-1])   # exact where it matters
        sd, _ = self.obstacles.signed(centers, free, within=reach if self.within else None)
        clearance = sd - radii[:, None] - self.margins
        return np.all(clearance >= 0.0, axis=(-2, -1))

    def _action_targets(self, ell: int, j: int) -> np.ndarray:
        """Indices of the next layer's nodes reachable from node j by one action."""
        if ell == 0:
            return np.arange(len(self.offsets))  # from the start, any node of the first layer
        m = self.settings.grid
        cells = self.cells[j][None] + self.moves
        ok = np.all((cells >= 0) & (cells < m), axis=1)
        cells = cells[ok]
        return (cells[:, 0] * m + cells[:, 1]) * m + cells[:, 2]

    def contains(self, node: Any) -> bool:
        """Whether ``node`` is a node of the lattice (without building anything)."""
        if node == GOAL:
            return True
        if not (isinstance(node, tuple) and len(node) == 2):
            return False
        ell, j = node
        size = 1 if ell == 0 else len(self.offsets)
        return 0 <= ell < self.n_layers and 0 <= j < size

    def heuristic(self, node: Any, target: Any = GOAL) -> float:
        """Lower bound of the remaining cost from ``node`` (thesis §5.4.3); 0 at the goal."""
        return 0.0 if node == GOAL else float(self._h[node[0]])

    def successors(self, node: Any) -> dict[Any, dict[str, float]]:
        """Outgoing edges of ``node`` with their weights, generated now (counts as one expansion)."""
        self.expanded += 1
        if self.expanded > self.settings.max_expansions:
            raise _SearchLimit()
        if node == GOAL:
            return {}
        ell, j = node
        if ell == self.n_layers - 1:
            return {GOAL: {"weight": 0.0}}
        this = self.layer(ell)
        here, here_centers = this["q"][j], this["centers"][j]
        nxt = self.layer(ell + 1)
        cand = self._action_targets(ell, j)
        step = nxt["q"][cand] - here[None]
        ok = nxt["free"][cand] & np.all(np.abs(step) <= self.cap, axis=-1)
        cand, step = cand[ok], step[ok]
        if len(cand):
            # sphere path along the edge, sampled on the chords between the end points' centres
            f = self._edge_fractions()[None, :, None, None]
            between = here_centers[None, None] + f * (nxt["centers"][cand][:, None] - here_centers[None, None])
            clear = self._clear(between, None if self.free_edges is None else self.free_edges[ell]).all(axis=1)
            cand, step = cand[clear], step[clear]
        motion = 0.5 * np.sum(step**2, axis=-1) / self.settings.motion_sigma**2
        weights = nxt["cost"][cand] + motion
        return {(ell + 1, int(k)): {"weight": float(w)} for k, w in zip(cand, weights)}

    def _edge_fractions(self) -> np.ndarray:
        s = self.settings.stride
        return np.arange(1, s) / s if s > 1 else np.array([0.5])


class _SearchLimit(Exception):
    """Raised inside the search when the expansion budget is spent."""


class _LazyAdjacency(Mapping):
    """``G._adj`` for networkx: a node's neighbour dict is generated on access, never stored."""

    def __init__(self, lattice: Lattice):
        self._lattice = lattice

    def __getitem__(self, node: Any) -> dict[Any, dict[str, float]]:
        if not self._lattice.contains(node):
            raise KeyError(node)
        return self._lattice.successors(node)

    def __iter__(self) -> Iterator[Any]:
        lat = self._lattice
        yield (0, 0)
        for ell in range(1, lat.n_layers):
            for j in range(len(lat.offsets)):
                yield (ell, j)
        yield GOAL

    def __len__(self) -> int:
        return 2 + (self._lattice.n_layers - 1) * len(self._lattice.offsets)


class LazyLatticeGraph:
    """The minimal directed-graph interface networkx's A* walks (``in``, ``_adj``), backed by a
    :class:`Lattice` that generates neighbours on demand."""

    __networkx_backend__ = "networkx"

    def __init__(self, lattice: Lattice):
        self.lattice = lattice
        self._adj = self._succ = _LazyAdjacency(lattice)

    def __contains__(self, node: Any) -> bool:
        return self.lattice.contains(node)

    def __len__(self) -> int:
        return len(self._adj)

    def is_directed(self) -> bool:
        return True

    def is_multigraph(self) -> bool:
        return False


def _layer_steps(L: int, stride: int) -> np.ndarray:
    steps = np.arange(0, L, stride)
    return steps if steps[-1] == L - 1 else np.append(steps, L - 1)


def _anchors(skill: Any, scene: Any, chain: Any, settings: AStarSettings) -> np.ndarray:
    """Configurations tracking the constraint means, obstacles ignored (greedy, 3 updates per step)."""
    track = greedy.GreedySettings(damping=settings.damping, avoid_obstacles=False, iterations_per_step=3,
                                  use_joint_constraints=settings.use_joint_constraints, max_joint_step=None)
    return greedy.plan(skill, scene, chain, track).q


def build_lattice(skill: Any, scene: Any, chain: Any | None, settings: AStarSettings | None = None,
                  inference: Any | None = None) -> Lattice:
    """The lazy lattice of reproducing ``skill`` in ``scene`` (nothing is materialised yet); ``inference`` as in
    :func:`plan`."""
    settings = settings or AStarSettings()
    chain = chain if chain is not None else PointEffector()
    q0 = greedy.start_configuration(chain, scene)
    T0 = np.asarray(chain.fk(q0))
    targets = effector_targets(skill, scene, (T0[:3, 3], T0[:3, :3]), settings.use_joint_constraints)
    steps = _layer_steps(targets.steps, settings.stride)
    tracked = _anchors(skill, scene, chain, settings)
    anchors = tracked[steps]
    dt = float(targets.t[1] - targets.t[0]) if targets.steps > 1 else 1.0
    inference = support_settings(skill, inference)
    obstacles = baseline_obstacles(scene, chain, settings.supports and bool(inference.supports))
    free = support_free_steps(chain, getattr(skill, "grasp", None), targets.steps, obstacles, inference)
    lattice = Lattice(chain, targets, anchors, steps, obstacles, settings, q0, dt, free, inference.support_margin)
    lattice.free = free
    lattice.tracked = tracked  # the obstacle-blind tracking trajectory the anchors come from
    return lattice


def path_configurations(lattice: Lattice, path: list[Any]) -> np.ndarray:
    """Joint trajectory (L, n) on every skill step: the path's layers, linearly interpolated."""
    nodes = [n for n in path if n != GOAL]
    q_layers = np.stack([lattice.layer(ell)["q"][j] for ell, j in nodes])
    steps = lattice.steps
    L = int(steps[-1]) + 1
    out = np.empty((L, q_layers.shape[1]))
    for d in range(q_layers.shape[1]):
        out[:, d] = np.interp(np.arange(L), steps, q_layers[:, d])
    return out


def plan(skill: Any, scene: Any, chain: Any | None, settings: AStarSettings | None = None,
         inference: Any | None = None) -> AStarResult:
    """Reproduce ``skill`` in ``scene`` by A* over the lazy lattice (thesis §5.4.3); ``inference``: the
    InferenceSettings whose ``supports`` / ``support_window`` / ``support_margin`` apply (default: the skill's task's)."""
    settings = settings or AStarSettings()
    started = _time.perf_counter()
    chain = chain if chain is not None else PointEffector()
    lattice = build_lattice(skill, scene, chain, settings, inference)
    graph = LazyLatticeGraph(lattice)
    found, cost = True, np.inf
    try:
        path = nx.astar_path(graph, (0, 0), GOAL, heuristic=lattice.heuristic, weight="weight")
        q = path_configurations(lattice, path)
        nodes = [n for n in path if n != GOAL]
        cost = float(sum(lattice.layer(ell)["cost"][j] for ell, j in nodes))
        steps_q = np.stack([lattice.layer(ell)["q"][j] for ell, j in nodes])
        cost += float(0.5 * np.sum(np.diff(steps_q, axis=0) ** 2) / settings.motion_sigma**2)
    except (nx.NetworkXNoPath, _SearchLimit):
        found = False
        q = lattice.tracked
    obstacles = lattice.obstacles
    min_clearance = float(np.min(greedy.sphere_clearance(chain, q, obstacles, lattice.free))) if len(obstacles) \
        else np.inf
    return AStarResult(
        q=q, t=lattice.targets.t, effector=effector_position(chain, q), found=found, cost=cost,
        min_clearance=min_clearance,
        expanded_nodes=lattice.expanded, layers_built=lattice.layers_built, layers=lattice.n_layers,
        nodes_per_layer=len(lattice.offsets), seconds=_time.perf_counter() - started,
    )
