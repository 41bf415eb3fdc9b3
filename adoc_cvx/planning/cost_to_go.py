r"""Shortest paths on the roadmap: the cost to go :math:`\tilde{\mathcal{L}}_k^{j, \jmath}` (30).

The shortest-path length from node :math:`j` to goal node :math:`\jmath` under the edge costs
(42)/(52) is :math:`\tilde{\mathcal{L}}_k^{j, \jmath}` of (30); their mixture (31) is the upper
bound :math:`\tilde{\mathcal{V}}_k` of Theorem 1. It is computed with L single-source
Dijkstra runs from the goal nodes on the reversed graph (not :math:`|\mathcal{I}_k| L` pair
queries), by one of two backends (``method=``-style strings, checked before any work):

``"networkx"``
    ``networkx.single_source_dijkstra_path_length`` on a reversed view of the roadmap's
    ``DiGraph`` (edge attribute ``"weight"``).
``"scipy"``
    ``scipy.sparse.csgraph.dijkstra`` on the reversed cost matrix; edges of ``inf`` cost
    (blocked) and self-edges are left out of the matrix.

Decisions (docs/decisions.md, "planning"):

* unreachable goals raise
* self-edges
* scipy shortest paths by default
"""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra as _csgraph_dijkstra

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM, exact_transport_plan
from adoc_cvx.planning.params import SHORTEST_PATH_BACKENDS

#: mass below which the weights count as fitting the reachable pairs (pruning leaves ~1e-12)
_WEIGHT_FIT_TOL = 1e-9

__all__ = [
    "SHORTEST_PATH_BACKENDS",
    "cost_to_go_table",
    "LazyDiGraph",
    "shortest_path",
    "check_reachable",
    "goal_list",
]


def _check_backend(backend: str) -> str:
    if backend not in SHORTEST_PATH_BACKENDS:
        raise ValueError(
            f"shortest_path_backend must be one of {SHORTEST_PATH_BACKENDS}, got {backend!r}"
        )
    return backend


def cost_to_go_table(
    graph: nx.DiGraph | None,
    goal_nodes: np.ndarray,
    edges: np.ndarray,
    edge_costs: np.ndarray,
    backend: str,
    *,
    n_nodes: int | None = None,
) -> np.ndarray:
    r"""Shortest-path costs (30) from every node to every goal node.

    Parameters
    ----------
    graph : networkx.DiGraph or None
        Nodes ``0 .. n - 1``, edge attribute ``"weight"`` equal to ``edge_costs``; the
        ``"scipy"`` backend reads only the arrays and takes None (with ``n_nodes``).
    goal_nodes : ndarray of int, shape (L,)
    edges : ndarray of int, shape (E, 2)
        (source, target) of every edge of ``graph``, in the order of ``edge_costs``.
    edge_costs : ndarray, shape (E,)
        ``inf`` on blocked edges.
    backend : {"networkx", "scipy"}
    n_nodes : int, keyword-only, optional
        n; default: the nodes of ``graph``.

    Returns
    -------
    ndarray, shape (n, L), read-only
        :math:`\tilde{\mathcal{L}}^{j, \jmath}`; ``inf`` where no finite path exists.
    """
    backend = _check_backend(backend)
    if graph is None and (backend == "networkx" or n_nodes is None):
        raise ValueError(
            "cost_to_go_table needs the graph (networkx backend) or n_nodes (scipy backend)"
        )
    n_nodes = graph.number_of_nodes() if n_nodes is None else int(n_nodes)
    table = np.full((n_nodes, goal_nodes.shape[0]), np.inf)
    if backend == "networkx":
        reverse = graph.reverse(copy=False)
        # L single-source runs on the reversed graph, not |I_k| * L pair queries
        for col, goal_node in enumerate(goal_nodes.tolist()):
            lengths = nx.single_source_dijkstra_path_length(reverse, goal_node, weight="weight")
            nodes = np.fromiter(lengths.keys(), dtype=np.intp, count=len(lengths))
            table[nodes, col] = np.fromiter(lengths.values(), dtype=float, count=len(lengths))
    else:
        src, dst = edges[:, 0], edges[:, 1]
        keep = np.isfinite(edge_costs) & (src != dst)
        reverse = sp.csr_matrix(
            (edge_costs[keep], (dst[keep], src[keep])),
            shape=(n_nodes, n_nodes),
        )
        table = _csgraph_dijkstra(reverse, directed=True, indices=goal_nodes).T.copy()
    table.setflags(write=False)
    return table


class LazyDiGraph:
    """A roadmap as a :class:`networkx.DiGraph` (nodes with ``mean`` and ``goal``, edges
    with ``weight`` and ``w2_squared``), built on the first :meth:`graph` call and from
    then on given the new ``weight`` of each edge whose cost changes.

    Parameters
    ----------
    node_means : ndarray, shape (n, 2)
    node_is_goal : ndarray of bool, shape (n,)
    edges : ndarray of int, shape (E, 2)
    w2_squared : ndarray, shape (E,)
    """

    def __init__(
        self,
        node_means: np.ndarray,
        node_is_goal: np.ndarray,
        edges: np.ndarray,
        w2_squared: np.ndarray,
    ) -> None:
        self._nodes = (node_means, node_is_goal)
        self._edges, self._w2 = edges, w2_squared
        self._graph: nx.DiGraph | None = None
        self._edge_data: list[dict] = []  # the edges' attribute dicts, in edge order

    @property
    def built(self) -> bool:
        return self._graph is not None

    def graph(self, edge_costs: np.ndarray) -> nx.DiGraph:
        """The graph (``edge_costs``, shape (E,), are the weights when it is built now)."""
        if self._graph is None:
            means, is_goal = self._nodes
            graph = nx.DiGraph()
            graph.add_nodes_from(
                (i, {"mean": tuple(means[i]), "goal": bool(is_goal[i])})
                for i in range(means.shape[0])
            )
            src, dst = self._edges[:, 0].tolist(), self._edges[:, 1].tolist()
            graph.add_edges_from(
                (u, v, {"weight": c, "w2_squared": w})
                for u, v, c, w in zip(src, dst, edge_costs.tolist(), self._w2.tolist(), strict=True)
            )
            succ = graph.succ
            self._edge_data = [succ[u][v] for u, v in zip(src, dst, strict=True)]
            self._graph = graph
        return self._graph

    def costs_changed(self, changed: np.ndarray, edge_costs: np.ndarray) -> None:
        """The new ``weight`` of the edges ``changed`` (a Python loop over them: networkx
        keeps attributes in dicts); nothing before the graph is built."""
        if self._graph is None:
            return
        data = self._edge_data
        for e, c in zip(changed.tolist(), edge_costs[changed].tolist(), strict=True):
            data[e]["weight"] = c


def shortest_path(graph: nx.DiGraph, source: int, target: int) -> list[int]:
    """A shortest path from ``source`` to ``target`` under the ``"weight"`` attribute.

    Returns
    -------
    list of int
        Node indices from ``source`` to ``target``.
    """
    return nx.dijkstra_path(graph, source, target, weight="weight")


def goal_list(goal: GMM, indices: Sequence[int] | range) -> str:
    """``"i (mean [x, y])"`` for each goal component index, comma-separated (for messages)."""
    return ", ".join(f"{i} (mean {goal.means[i].tolist()})" for i in indices)


def check_reachable(start: GMM, goal: GMM, stage: np.ndarray, ctg: np.ndarray) -> None:
    r"""Raise if some goal (or some source) has no admissible route: a move of finite stage
    cost followed by a roadmap path of finite cost to go.

    Parameters
    ----------
    start : GMM
        :math:`\varphi_k`, N_k components.
    goal : GMM
        :math:`\varphi_f`, L components.
    stage : ndarray, shape (N_k, J)
        Stage costs (37); ``inf`` where a move is not admissible.
    ctg : ndarray, shape (J, L)
        Cost to go (30) of the same J nodes.

    Raises
    ------
    UnreachableGoalError
        Naming the goal components (index and mean) that cannot be reached.
    """
    allowed = np.isfinite(stage)  # (N_k, J)
    reach = np.isfinite(ctg)  # (J, L)
    carrying = start.weights > 0
    # goal l is reachable from source i iff some j with finite stage and finite ctg
    source_goal = (allowed.astype(np.int64) @ reach.astype(np.int64)) > 0  # (N_k, L)
    orphan = np.flatnonzero((goal.weights > 0) & ~source_goal[carrying].any(axis=0))
    if orphan.size:
        raise UnreachableGoalError(
            f"goal component(s) {goal_list(goal, orphan.tolist())} cannot be reached: "
            "no admissible move from the current PDF leads to a roadmap path to them "
            "(enclosed by known obstacles, or farther than d_th from every node)",
            goal_indices=tuple(int(i) for i in orphan),
        )
    stuck = np.flatnonzero(carrying & ~source_goal.any(axis=1))
    if stuck.size:
        where = ", ".join(f"{i} (mean {start.means[i].tolist()})" for i in stuck.tolist())
        raise UnreachableGoalError(
            f"component(s) {where} of the current PDF reach no goal component "
            f"({goal_list(goal, range(goal.n_components))})",
            goal_indices=tuple(range(goal.n_components)),
        )
    _check_weights_fit(start, goal, source_goal)


def _check_weights_fit(start: GMM, goal: GMM, source_goal: np.ndarray) -> None:
    """Raise if the weights cannot be carried on the reachable (source, goal) pairs (Hall's
    condition: LP (48) is then infeasible although every goal and source has a route).

    Decided exactly, by the least mass a transport of the weights must put on unreachable
    pairs (``exact_transport_plan`` with cost 1 on them, 0 elsewhere): an interior-point
    solver meets such an LP with ``infeasible_inaccurate`` or ``user_limit`` instead of a
    clean ``infeasible``.
    """
    a = start.weights / start.weights.sum()
    b = goal.weights / goal.weights.sum()
    blocked = ~source_goal
    if not blocked.any():
        return
    plan = exact_transport_plan(a, b, blocked.astype(float))
    short = (plan * blocked).sum(axis=0)
    if short.sum() > _WEIGHT_FIT_TOL:
        missing = np.flatnonzero(short > _WEIGHT_FIT_TOL).tolist() or [int(short.argmax())]
        raise UnreachableGoalError(
            f"goal component(s) {goal_list(goal, missing)} cannot receive their weight: the "
            f"components of the current PDF that reach them carry {short.sum():.3g} too "
            "little (the rest is cut off from them by known obstacles)",
            goal_indices=tuple(int(i) for i in missing),
        )
