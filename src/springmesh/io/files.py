"""Files: surface meshes (OBJ, PLY), lossless descriptions (JSON, NPZ), node templates.

OBJ and PLY are written with trimesh; JSON and NPZ hold every array of a Topology and load
back identically. Templates hold node positions only; the original's Unity template JSON
(``{"array": [{"x":..,"y":..,"z":..}, ...]}``, Y-up) is converted to z-up on import.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from springmesh.errors import ParameterError
from springmesh.io.atomic import atomic_write_bytes, atomic_write_text
from springmesh.topology import Topology
from springmesh.topology._base import ARRAY_FIELDS

FORMAT = "springmesh.topology/1"
SUFFIXES = (".obj", ".ply", ".json", ".npz")


def height_colors(z: np.ndarray) -> np.ndarray:
    """RGBA uint8 per vertex: blue (lowest) to red (highest), the original's height gradient."""
    z = np.asarray(z, dtype=np.float64)
    span = float(z.max() - z.min()) if len(z) else 0.0
    t = (z - z.min()) / span if span > 0 else np.full(len(z), 0.5)
    rgba = np.empty((len(z), 4), np.uint8)
    rgba[:, 0] = np.round(255 * t)
    rgba[:, 1] = np.round(255 * (1 - np.abs(2 * t - 1)))
    rgba[:, 2] = np.round(255 * (1 - t))
    rgba[:, 3] = 255
    return rgba


def surface_mesh(
    top: Topology, positions: np.ndarray | None = None, triangles: np.ndarray | None = None
):
    """A trimesh.Trimesh of every layer's surface, vertices in node order, coloured by height
    (``triangles``: a subset of the topology's, e.g. where the mesh has not torn)."""
    import trimesh

    p = top.positions if positions is None else np.asarray(positions, np.float64)
    faces = top.triangles if triangles is None else triangles
    return trimesh.Trimesh(
        vertices=p, faces=faces, vertex_colors=height_colors(p[:, 2]), process=False
    )


def export(top: Topology, path: str | os.PathLike, positions: np.ndarray | None = None) -> Path:
    """Write ``top`` (optionally at simulated ``positions``) to a file chosen by its suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ParameterError("out", str(path), "suffix must be one of " + ", ".join(SUFFIXES))
    if positions is not None:
        top = top.with_positions(positions) if suffix in (".json", ".npz") else top
    if suffix in (".obj", ".ply"):
        mesh = surface_mesh(top, positions)
        data = mesh.export(file_type=suffix[1:])
        atomic_write_bytes(path, data if isinstance(data, bytes) else data.encode())
    elif suffix == ".json":
        atomic_write_text(path, json.dumps(to_dict(top)))
    else:
        buf = io.BytesIO()
        arrays = {name: getattr(top, name) for name in ARRAY_FIELDS}
        meta = json.dumps({k: v for k, v in to_dict(top).items() if k not in ARRAY_FIELDS})
        np.savez_compressed(buf, __meta__=np.array(meta), **arrays)
        atomic_write_bytes(path, buf.getvalue())
    return path


def to_dict(top: Topology) -> dict[str, Any]:
    """A JSON-ready dict of every field; floats keep their exact value through JSON."""
    out: dict[str, Any] = {"format": FORMAT}
    for f in dataclasses.fields(top):
        v = getattr(top, f.name)
        if isinstance(v, np.ndarray):
            out[f.name] = {"dtype": v.dtype.str, "shape": list(v.shape), "data": v.ravel().tolist()}
        else:
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def from_dict(d: dict[str, Any]) -> Topology:
    if d.get("format") != FORMAT:
        raise ParameterError("format", d.get("format"), f"must be {FORMAT!r}")
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(Topology):
        if f.name not in d:
            raise ParameterError("file", f"missing field {f.name!r}", "not a springmesh topology")
        v = d[f.name]
        if f.name in ARRAY_FIELDS:
            v = np.asarray(v["data"], dtype=np.dtype(v["dtype"])).reshape(v["shape"])
        kwargs[f.name] = v
    kwargs["cells"] = tuple(kwargs["cells"])
    return Topology(**kwargs)


def load(path: str | os.PathLike) -> Topology:
    """Load a topology written by :func:`export` as .json or .npz."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        return from_dict(json.loads(path.read_text()))
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            d = json.loads(str(z["__meta__"]))
            for name in ARRAY_FIELDS:
                a = z[name]
                d[name] = {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.ravel().tolist()}
        return from_dict(d)
    raise ParameterError("path", str(path), "must end in .json or .npz to load a topology")


# -- node-position templates ------------------------------------------------------------
TEMPLATE_FORMAT = "springmesh.template/1"


def save_template(path: str | os.PathLike, positions: np.ndarray) -> None:
    """Save node positions (z-up, metres) as a springmesh template JSON."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ParameterError("positions", f"array of shape {p.shape}", "must be (N, 3)")
    atomic_write_text(path, json.dumps({"format": TEMPLATE_FORMAT, "positions": p.tolist()}))


def unity_to_zup(xyz: np.ndarray) -> np.ndarray:
    """Unity (left-handed, Y-up) to springmesh (right-handed, z-up): swap y and z."""
    return np.asarray(xyz, dtype=np.float64)[:, [0, 2, 1]]


def load_template(path: str | os.PathLike) -> np.ndarray:
    """Node positions (N, 3), z-up, from a springmesh template or an original Unity template."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ParameterError("template", str(path), f"must be a readable JSON file ({e})") from None
    if isinstance(d, dict) and d.get("format") == TEMPLATE_FORMAT:
        p = np.asarray(d["positions"], dtype=np.float64).reshape(-1, 3)
    elif isinstance(d, dict) and isinstance(d.get("array"), list):
        try:
            yup = np.array([[v["x"], v["y"], v["z"]] for v in d["array"]], dtype=np.float64)
        except (KeyError, TypeError):
            raise ParameterError(
                "template", str(path), 'Unity entries must be {"x":..,"y":..,"z":..}'
            ) from None
        p = unity_to_zup(yup.reshape(-1, 3))
    else:
        raise ParameterError(
            "template", str(path), 'must be a springmesh template or Unity {"array": [...]} JSON'
        )
    if not np.isfinite(p).all():
        raise ParameterError("template", str(path), "positions must be finite")
    return p
