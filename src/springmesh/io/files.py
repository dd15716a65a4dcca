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
            try:
                # The values as they are (a 0.5 stays 0.5, to be refused as an index, not
                # cut to 0); the declared dtype only where there are none.
                data = v["data"]
                a = np.asarray(data) if len(data) else np.zeros(0, np.dtype(v["dtype"]))
                v = a.reshape(v["shape"])
            except (KeyError, TypeError, ValueError, OverflowError) as e:
                raise ParameterError(f.name, "the stored array", f"is damaged ({e})") from None
        kwargs[f.name] = v
    kwargs["cells"] = tuple(kwargs["cells"])
    return Topology(**kwargs)


def max_file_bytes() -> int:
    """The most a file may hold once read (or decompressed): about 400 bytes per node of
    the node limit (a topology's arrays and their JSON text)."""
    from springmesh.topology.lattice import max_nodes

    return 400 * max_nodes()


def read_text(path: str | os.PathLike, name: str, what: str = "UTF-8") -> str:
    """A text file's content, its size capped before it is read (as a topology file's is);
    every way it can fail is one ParameterError naming the file. ``what``: the kind of text,
    for the message."""
    p = Path(path)
    cap = max_file_bytes()
    try:
        size = p.stat().st_size
        if size > cap:
            raise ParameterError(name, str(p), f"is {size:,} bytes, more than {cap:,}")
        return p.read_bytes().decode("utf-8")
    except OSError as e:
        raise ParameterError(name, str(p), f"cannot be read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ParameterError(name, str(p), f"is not a text ({what}) file") from None


def _read_json(path: Path, name: str) -> Any:
    """A JSON file's content, every way it can fail as one ParameterError naming the file."""
    text = read_text(path, name, "UTF-8 JSON")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ParameterError(
            name, str(path), f"is not valid JSON ({e.msg}, line {e.lineno})"
        ) from None
    except RecursionError:
        raise ParameterError(name, str(path), "is JSON nested too deeply") from None


def _read_npz(path: Path) -> dict[str, Any]:
    """The topology dict of an NPZ file; its sizes checked before anything is inflated."""
    import zipfile

    cap = max_file_bytes()
    try:
        with zipfile.ZipFile(path) as zf:
            inflated = sum(info.file_size for info in zf.infolist())
            if inflated > cap:
                raise ParameterError(
                    "file", str(path), f"inflates to {inflated:,} bytes, more than {cap:,}"
                )
        with np.load(path, allow_pickle=False) as z:
            d = json.loads(str(z["__meta__"]))
            if not isinstance(d, dict):
                raise ParameterError("file", str(path), "is not a springmesh topology")
            for name in ARRAY_FIELDS:
                a = z[name]
                d[name] = {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.ravel().tolist()}
        return d
    except ParameterError:
        raise
    except OSError as e:
        raise ParameterError("file", str(path), f"cannot be read: {e.strerror or e}") from None
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, RecursionError) as e:
        raise ParameterError("file", str(path), f"is not a springmesh NPZ ({e})") from None
    except Exception as e:  # zlib.error and the like: a damaged file, said in one line
        raise ParameterError("file", str(path), f"is damaged ({type(e).__name__})") from None


def load(path: str | os.PathLike) -> Topology:
    """Load a topology written by :func:`export` as .json or .npz; anything else in the file
    is one ParameterError that names the file and what is wrong."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        d = _read_json(path, "file")
    elif suffix == ".npz":
        d = _read_npz(path)
    else:
        raise ParameterError("path", str(path), "must end in .json or .npz to load a topology")
    if not isinstance(d, dict):
        raise ParameterError("file", str(path), "is not a springmesh topology")
    try:
        return from_dict(d)
    except ParameterError as e:
        raise ParameterError("file", str(path), f"is not a valid topology: {e}") from None
    except (KeyError, TypeError, ValueError, OverflowError) as e:
        raise ParameterError("file", str(path), f"is not a springmesh topology ({e})") from None


# -- node-position templates ------------------------------------------------------------
TEMPLATE_FORMAT = "springmesh.template/1"


def save_template(path: str | os.PathLike, positions: np.ndarray) -> None:
    """Save node positions (z-up, metres) as a springmesh template JSON."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ParameterError("positions", f"array of shape {p.shape}", "must be (N, 3)")
    atomic_write_text(path, json.dumps({"format": TEMPLATE_FORMAT, "positions": p.tolist()}))


def _is_xyz(row: Any) -> bool:
    """Three real numbers (not text, booleans or null)."""
    return (
        isinstance(row, (list, tuple))
        and len(row) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
    )


def template_shape_error(top: Topology, positions: np.ndarray) -> str | None:
    """Why ``positions`` (a template) do not fit ``top``: None if every link keeps a length
    within a factor 1.5 of the topology's, else what shape of grid the template has."""
    p = np.asarray(positions, dtype=np.float64)
    if p.shape != top.positions.shape:
        return f"has {len(p)} nodes; the mesh has {top.n_nodes}"
    if not top.n_links:
        return None
    ratio = np.linalg.norm(p[top.links[:, 1]] - p[top.links[:, 0]], axis=1) / top.rest_length
    if ratio.min() > 0 and ratio.max() / ratio.min() <= 1.5:
        return None
    n = len(p)
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)  # from each node to the next
    for cols in range(2, n):  # a grid template: rows of `cols` nodes, row after row
        if n % cols:
            continue
        in_row = np.ones(n - 1, bool)
        in_row[cols - 1 :: cols] = False
        if in_row.any() and step[in_row].max() <= 1.5 * step[in_row].min():
            return (
                f"is a grid of {cols} x {n // cols} nodes (--cells {cols - 1} {n // cols - 1}),"
                f" not this mesh's: its links would be {ratio.max():.2g}x their length"
            )
    return f"does not fit this mesh: its links would be {ratio.max():.2g}x their length"


def unity_to_zup(xyz: np.ndarray) -> np.ndarray:
    """Unity (left-handed, Y-up) to springmesh (right-handed, z-up): swap y and z."""
    return np.asarray(xyz, dtype=np.float64)[:, [0, 2, 1]]


def load_template(path: str | os.PathLike) -> np.ndarray:
    """Node positions (N, 3), z-up, from a springmesh template or an original Unity template."""
    d = _read_json(Path(path), "template")
    if isinstance(d, dict) and d.get("format") == TEMPLATE_FORMAT:
        rows = d.get("positions")
        if not isinstance(rows, list) or not all(_is_xyz(r) for r in rows):
            raise ParameterError(
                "template", str(path), "positions must be a list of [x, y, z] numbers"
            )
        p = np.array(rows, dtype=np.float64).reshape(-1, 3)
    elif isinstance(d, dict) and isinstance(d.get("array"), list):
        entries = d["array"]
        ok = all(isinstance(v, dict) and _is_xyz([v.get(k) for k in "xyz"]) for v in entries)
        if not ok:
            raise ParameterError(
                "template", str(path), 'Unity entries must be {"x": .., "y": .., "z": ..} numbers'
            )
        yup = np.array([[v["x"], v["y"], v["z"]] for v in entries], dtype=np.float64)
        p = unity_to_zup(yup.reshape(-1, 3))
    else:
        raise ParameterError(
            "template", str(path), 'must be a springmesh template or Unity {"array": [...]} JSON'
        )
    if not np.isfinite(p).all():
        raise ParameterError("template", str(path), "positions must be finite")
    return p
