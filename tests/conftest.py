import os

os.environ.setdefault("OMP_NUM_THREADS", "2")

import json
import struct

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def grid_mesh(nx=6, ny=5, size=1.0):
    """A flat (nx x ny)-vertex grid in the z = 0 plane, 2 triangles a cell."""
    xs, ys = np.meshgrid(np.linspace(0, size, nx), np.linspace(0, size, ny), indexing="ij")
    V = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def empty_layer(ms, label="empty"):
    """Add a layer with no vertices (pymeshlab refuses to build one directly)."""
    import pymeshlab

    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.eye(3)), label)
    ms.apply_filter("compute_selection_by_condition_per_vertex", condselect="x>-1e30")
    ms.apply_filter("meshing_remove_selected_vertices")
    return ms.current_mesh_id()


def sphere(radius=0.2, n=40):
    # a UV sphere of our own, outward oriented like body_mesh
    th = np.pi * (np.arange(n) + 0.5) / n
    ph = 2 * np.pi * np.arange(2 * n) / (2 * n)
    T, P = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), -np.cos(T)], -1).reshape(-1, 3)
    V = radius * np.concatenate([[[0, 0, -1.0]], ring, [[0, 0, 1.0]]])
    idx = 1 + np.arange(n * 2 * n).reshape(n, 2 * n)
    nxt = np.roll(idx, -1, axis=1)
    quads = np.concatenate(
        [
            np.stack([idx[:-1], nxt[:-1], nxt[1:]], -1).reshape(-1, 3),
            np.stack([idx[:-1], nxt[1:], idx[1:]], -1).reshape(-1, 3),
        ]
    )
    top = len(V) - 1
    F = np.concatenate(
        [
            np.stack([np.zeros(2 * n, int), nxt[0], idx[0]], 1),
            quads,
            np.stack([np.full(2 * n, top), idx[-1], nxt[-1]], 1),
        ]
    )
    return V, F


def make_dataset(root, bodies="abc", styles=(("s1", "abc"), ("s2", "ab")), n=6):
    """A tiny dataset (docs/dataset.md): grid 'bodies' and 'garments'."""
    os.makedirs(os.path.join(root, "bodies"))
    bd = {}
    for i, b in enumerate(bodies):
        V, F = grid_mesh(n, n)
        V[:, 2] = 0.1 * (i + 1) * np.sin(3 * V[:, 0])
        _write_mesh(os.path.join(root, "bodies", f"{b}.ply"), V, F)
        bd[b] = {"file": f"bodies/{b}.ply"}
    st = {}
    for s, bs in styles:
        os.makedirs(os.path.join(root, "garments", s))
        g = {}
        for i, b in enumerate(bs):
            V, F = grid_mesh(n + 1, n)
            V[:, 2] = 0.05 * (i + 1) * np.cos(4 * V[:, 1]) + 0.1 * len(s)
            _write_mesh(os.path.join(root, "garments", s, f"{b}.ply"), V, F)
            g[b] = f"garments/{s}/{b}.ply"
        st[s] = {"garments": g, "type": "test"}
    doc = {"format": "gst-dataset", "version": 1, "standard_body": bodies[0], "bodies": bd, "styles": st}
    with open(os.path.join(root, "manifest.json"), "w") as f:
        json.dump(doc, f, indent=2, sort_keys=True)
    return doc


def ply_head(fmt: str, n: int, m: int | None, kind: str = "double") -> str:
    """A PLY header: ``n`` vertices of x, y, z (``kind``), ``m`` faces (None: no face element)."""
    h = f"ply\nformat {fmt} 1.0\nelement vertex {n}\n" + "".join(f"property {kind} {c}\n" for c in "xyz")
    if m is not None:
        h += f"element face {m}\nproperty list uchar int vertex_indices\n"
    return h + "end_header\n"


def ascii_ply(V, F) -> bytes:
    """An ASCII PLY of our own (not the code under test's writer): any
    values, NaN and inf included, and polygons of any size."""
    rows = "".join(" ".join(repr(float(x)) for x in v) + "\n" for v in V)
    rows += "".join(f"{len(f)} " + " ".join(str(int(i)) for i in f) + "\n" for f in F)
    return (ply_head("ascii", len(V), len(F)) + rows).encode()


def binary_ply(V, F) -> bytes:
    """A binary little-endian PLY of doubles and triangles, of our own."""
    data = np.ascontiguousarray(V, dtype="<f8").tobytes()
    data += b"".join(struct.pack("<B3i", 3, *map(int, f)) for f in F)
    return ply_head("binary_little_endian", len(V), len(F)).encode() + data


def _write_mesh(path, V, F):
    from gst_filters.io.mesh import write_mesh

    write_mesh(path, V, F)
