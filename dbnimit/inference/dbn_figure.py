"""The DBN structure as a networkx graph and a PNG in the style of thesis figure 5.2 (a few slices).

Nodes per slice t: q_t (joint configuration), z̃_t (its observation), r̃_t (joint relation),
x_E,t (effector), r_i,t (task relation per object); objects x_i (one node for a static object,
one per slice for a moving one) with observations z_i. Edges follow the conditional dependencies
p(z|x) p(z̃|q) p(r̃) p(r) p(x|q,r) p(q|r̃) and the temporal link q_t → q_{t+1}.
"""

from __future__ import annotations

from pathlib import Path

import networkx as nx

from ..fileio import atomic_write
from .problem import Problem

__all__ = ["dbn_graph", "draw_dbn"]


def dbn_graph(problem: Problem, slices: int = 3) -> nx.DiGraph:
    """Directed graph of the first ``slices`` slices; node attributes: kind, slice, label."""
    G = nx.DiGraph()
    slices = max(1, min(slices, problem.L))
    objects = list(dict.fromkeys(rel.object for rel in problem.relations))
    static = {rel.object: rel.static for rel in problem.relations}
    for i, name in enumerate(objects):
        if static[name]:
            G.add_node(f"x_{name}", kind="object", slice=None, label=f"$x_{{{name}}}$")
            G.add_node(f"z_{name}", kind="evidence", slice=None, label=f"$z_{{{name}}}$")
            G.add_edge(f"x_{name}", f"z_{name}")
    for t in range(slices):
        q, e = f"q{t}", f"xE{t}"
        G.add_node(q, kind="latent", slice=t, label=f"$q_{t}$")
        G.add_node(f"zq{t}", kind="evidence", slice=t, label=rf"$\tilde z_{t}$")
        G.add_edge(q, f"zq{t}")
        if problem.joint_mean is not None:
            G.add_node(f"rq{t}", kind="relation", slice=t, label=rf"$\tilde r_{t}$")
            G.add_edge(f"rq{t}", q)
        G.add_node(e, kind="latent", slice=t, label=f"$x_{{E,{t}}}$")
        G.add_edge(q, e)
        if t > 0:
            G.add_edge(f"q{t - 1}", q)
        for name in objects:
            x = f"x_{name}" if static[name] else f"x_{name}{t}"
            if not static[name]:
                G.add_node(x, kind="object", slice=t, label=f"$x_{{{name},{t}}}$")
                G.add_node(f"z_{name}{t}", kind="evidence", slice=t, label=f"$z_{{{name},{t}}}$")
                G.add_edge(x, f"z_{name}{t}")
            r = f"r_{name}{t}"
            G.add_node(r, kind="relation", slice=t, label=f"$r_{{{name},{t}}}$")
            G.add_edge(r, x)
            G.add_edge(e, x)
    return G


def draw_dbn(problem: Problem, path: str | Path, slices: int = 3) -> Path:
    """Write a PNG of :func:`dbn_graph` (slices left to right, rows by node kind), atomically."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    G = dbn_graph(problem, slices)
    rows = {"relation_joint": 4.0, "latent_q": 3.0, "evidence_q": 2.0, "latent_e": 1.0, "relation": 0.0,
            "object": -1.0, "evidence": -2.0}
    pos, statics = {}, [n for n, d in G.nodes(data=True) if d["slice"] is None]
    for node, data in G.nodes(data=True):
        t = data["slice"]
        x = 3.0 * t if t is not None else 3.0 * (slices - 1) / 2 + 1.2 * statics.index(node) - 0.6 * (len(statics) // 2)
        if node.startswith("rq"):
            y = rows["relation_joint"]
        elif node.startswith("zq"):
            y, x = rows["evidence_q"], x + 0.8
        elif node.startswith("q"):
            y = rows["latent_q"]
        elif node.startswith("xE"):
            y = rows["latent_e"]
        elif data["kind"] == "relation":
            y = rows["relation"]  # x spread below, per slice
        elif data["kind"] == "object":
            y = rows["object"] - (1.0 if t is None else 0.0)
        else:
            y = rows["evidence"] - (1.0 if t is None else 0.0)
        pos[node] = (x, y)
    # spread per-slice relation nodes of several objects
    for t in range(slices):
        rel_nodes = [n for n, d in G.nodes(data=True) if d["slice"] == t and d["kind"] == "relation" and n.startswith("r_")]
        for k, n in enumerate(rel_nodes):
            pos[n] = (3.0 * t - 0.6 * (len(rel_nodes) - 1) / 2 + 0.6 * k, rows["relation"])
    colours = {"latent": "#ffffff", "evidence": "#bbbbbb", "relation": "#cfe3ff", "object": "#ffffff"}
    fig, ax = plt.subplots(figsize=(2.6 * slices + 2, 6))
    nx.draw_networkx_edges(G, pos, ax=ax, arrows=True, arrowsize=12, node_size=900)
    nx.draw_networkx_nodes(G, pos, ax=ax, node_size=900, edgecolors="black",
                           node_color=[colours[d["kind"]] for _, d in G.nodes(data=True)])
    nx.draw_networkx_labels(G, pos, ax=ax, labels={n: d["label"] for n, d in G.nodes(data=True)}, font_size=9)
    ax.set_title("DBN of the reproduction (thesis fig. 5.2): grey = observed, blue = learned relations")
    ax.axis("off")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return atomic_write(path, lambda f: f.write(buf.getvalue()))
