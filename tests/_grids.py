"""Brute-force grid graphs shared by the tests."""

from __future__ import annotations

import networkx as nx
import numpy as np


def networkx_grid_graph(blocked: np.ndarray, cell: float) -> nx.Graph:
    """The 8-connected graph over the free cells of ``blocked`` without corner cutting (a
    diagonal move needs both orthogonal neighbours free), nodes ``(row, col)``, edge weight
    ``cell`` times the centre distance in cells: what ``planning.grid_graph`` builds."""
    g = nx.Graph()
    cy, cx = blocked.shape
    for r in range(cy):
        for c in range(cx):
            if blocked[r, c]:
                continue
            g.add_node((r, c))
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                r2, c2 = r + dr, c + dc
                if not (0 <= r2 < cy and 0 <= c2 < cx) or blocked[r2, c2]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                g.add_edge((r, c), (r2, c2), weight=cell * np.hypot(dr, dc))
    return g
