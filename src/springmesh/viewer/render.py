"""Offscreen frames without a browser or a display: PNG screenshots and MP4 recordings.

A small painter's-algorithm renderer: numpy projects, shades and depth-sorts every triangle
and box face at once, and matplotlib's Agg backend fills them in a single PolyCollection
draw. Nothing here needs a GPU, a display or a window system.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from springmesh.errors import ParameterError
from springmesh.io import atomic_write_bytes, height_colors
from springmesh.rotations import quat_to_matrix

BACKGROUND = (0.96, 0.96, 0.97)
GROUND = np.array([0.80, 0.80, 0.78])
LIGHT = np.array([0.3, -0.4, 0.87]) / np.linalg.norm([0.3, -0.4, 0.87])


_CUBE_QUADS = np.array(  # corner indices (bit 0: x, bit 1: y, bit 2: z) of the 6 faces
    [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
)
_CORNERS = np.array([[(i >> b & 1) * 2 - 1 for b in range(3)] for i in range(8)], float)


def box_quads(centres: np.ndarray, quats: np.ndarray, halves: np.ndarray) -> np.ndarray:
    """(6K, 4, 3) world-space face quads of K oriented boxes."""
    centres = np.asarray(centres, float).reshape(-1, 3)
    if not len(centres):
        return np.zeros((0, 4, 3))
    R = quat_to_matrix(quats)
    local = _CORNERS[None] * np.asarray(halves, float).reshape(-1, 1, 3)  # (K, 8, 3)
    world = np.einsum("kij,kcj->kci", R, local) + centres[:, None]
    return world[:, _CUBE_QUADS].reshape(-1, 4, 3)


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera; ``fov`` is the vertical field of view in degrees."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov: float = 40.0

    @classmethod
    def framing(
        cls,
        lo: np.ndarray,
        hi: np.ndarray,
        azimuth: float = -55.0,
        elevation: float = 30.0,
        fov: float = 40.0,
    ) -> Camera:
        """A camera that sees the box [lo, hi] from the given direction (degrees)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        centre = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
        dist = radius / np.sin(np.radians(fov) / 2) * 1.05
        a, e = np.radians(azimuth), np.radians(elevation)
        d = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        return cls(tuple(centre + dist * d), tuple(centre), fov=fov)

    def project(self, points: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) (origin bottom-left) and depth (...) of world points."""
        eye, target = np.asarray(self.eye, float), np.asarray(self.target, float)
        f = target - eye
        f /= np.linalg.norm(f)
        r = np.cross(f, np.asarray(self.up, float))
        if np.linalg.norm(r) < 1e-9:  # looking straight along "up"
            r = np.cross(f, [0.0, 1.0, 0.0])
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        rel = np.asarray(points, float) - eye
        x, y, depth = rel @ r, rel @ u, rel @ f
        focal = (height / 2) / np.tan(np.radians(self.fov) / 2)
        safe = np.where(depth > 1e-6, depth, 1e-6)
        uv = np.stack([width / 2 + focal * x / safe, height / 2 + focal * y / safe], axis=-1)
        return uv, depth


@dataclasses.dataclass
class FrameData:
    """What one frame shows: the mesh, optional nodes and links, boxes, a ground, a caption."""

    positions: np.ndarray  # (N, 3)
    triangles: np.ndarray  # (T, 3)
    links: np.ndarray | None = None  # (M, 2), drawn when given
    show_nodes: bool = False
    box_centres: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    box_quats: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 4)))
    box_halves: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    box_colors: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    # other meshes as world triangles (F, 3, 3) and their colours (F, 3): a gripper's fingers
    solid_triangles: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3, 3)))
    solid_colors: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    ground: float | None = None  # height of a ground plane to draw
    caption: str = ""
    color_range: tuple[float, float] | None = None  # heights of blue and red; None: auto


def mesh_colors(z: np.ndarray, color_range: tuple[float, float] | None = None) -> np.ndarray:
    """(N, 3) floats in 0..1: the height gradient over ``color_range``, or over the heights
    present but never narrower than 2 mm, so float noise on a flat sheet stays one colour."""
    z = np.asarray(z, float)
    if color_range is None:
        mid = (z.max() + z.min()) / 2 if len(z) else 0.0
        half = max(float(np.ptp(z)) / 2 if len(z) else 0.0, 1e-3)
        color_range = (mid - half, mid + half)
    lo, hi = color_range
    # height_colors spans min..max of what it is given: pin both ends with two sentinels.
    return height_colors(np.concatenate([np.clip(z, lo, hi), [lo, hi]]))[:-2, :3] / 255


class Renderer:
    """Renders FrameData to (H, W, 3) uint8 images with one reusable Agg figure."""

    def __init__(self, width: int = 640, height: int = 480, camera: Camera | None = None) -> None:
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 4096:
                raise ParameterError(name, v, "must be an integer number of pixels in 16..4096")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.width, self.height = width, height
        self.camera = camera
        self._fig = Figure(figsize=(width / 100, height / 100), dpi=100)
        self._canvas = FigureCanvasAgg(self._fig)
        self._ax = self._fig.add_axes((0, 0, 1, 1))

    def fit(self, points: np.ndarray, margin: float = 0.1) -> Camera:
        """Frame the camera on ``points`` (kept for later frames, so the view stays put)."""
        p = np.asarray(points, float).reshape(-1, 3)
        lo, hi = p.min(axis=0), p.max(axis=0)
        pad = margin * max(float(np.max(hi - lo)), 1e-2)
        self.camera = Camera.framing(lo - pad, hi + pad)
        return self.camera

    def render(self, frame: FrameData) -> np.ndarray:
        from matplotlib.collections import LineCollection, PolyCollection

        pos = np.asarray(frame.positions, float)
        cam = self.camera or self.fit(pos)
        W, H = self.width, self.height
        ax = self._ax
        ax.clear()
        ax.set_xlim(0, W)
        ax.set_ylim(0, H)
        ax.set_axis_off()
        self._fig.set_facecolor(BACKGROUND)

        # Triangles padded to quads (last vertex repeated) so every face is one array.
        tri = pos[np.asarray(frame.triangles, np.int64)]  # (T, 3, 3)
        tri_rgb = mesh_colors(pos[:, 2], frame.color_range)[frame.triangles].mean(axis=1)
        quads = np.concatenate([tri, tri[:, 2:3]], axis=1)
        box = box_quads(frame.box_centres, frame.box_quats, frame.box_halves)
        box_rgb = np.repeat(np.asarray(frame.box_colors, float).reshape(-1, 3), 6, axis=0)
        solid = np.asarray(frame.solid_triangles, float).reshape(-1, 3, 3)
        faces = np.concatenate([quads, box, np.concatenate([solid, solid[:, 2:3]], axis=1)])
        rgb = np.concatenate(
            [tri_rgb, box_rgb, np.asarray(frame.solid_colors, float).reshape(-1, 3)]
        )
        if frame.ground is not None:
            ext = np.ptp(pos[:, :2], axis=0).max() * 1.5 + 0.2
            c = (pos.max(axis=0) + pos.min(axis=0)) / 2
            g = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * ext + c[:2]
            ground = np.column_stack([g, np.full(4, frame.ground)])[None]
            faces = np.concatenate([ground, faces])
            rgb = np.concatenate([GROUND[None], rgb])

        # Two-sided Lambert shading, then back-to-front order (painter's algorithm).
        n = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
        shade = 0.55 + 0.45 * np.abs(n @ LIGHT)
        uv, depth = cam.project(faces, W, H)
        visible = (depth > 1e-3).all(axis=1)
        order = np.argsort(-depth.mean(axis=1)[visible], kind="stable")
        if frame.ground is not None:  # the ground is under everything: always first
            order = np.concatenate([[0], order[order != 0]]) if visible[0] else order
        idx = np.flatnonzero(visible)[order]
        colors = np.clip(rgb[idx] * shade[idx, None], 0, 1)
        ax.add_collection(
            PolyCollection(uv[idx], facecolors=colors, edgecolors=colors, linewidths=0.3)
        )
        if frame.links is not None and len(frame.links):
            seg, _ = cam.project(pos[np.asarray(frame.links, np.int64)], W, H)
            ax.add_collection(LineCollection(seg, colors=(0.15, 0.15, 0.2, 0.6), linewidths=0.6))
        if frame.show_nodes:
            pts, _ = cam.project(pos, W, H)
            ax.scatter(pts[:, 0], pts[:, 1], s=4, c="#222233", linewidths=0)
        if frame.caption:
            ax.text(8, H - 8, frame.caption, va="top", ha="left", fontsize=9, family="monospace")
        self._canvas.draw()
        return np.asarray(self._canvas.buffer_rgba())[:, :, :3].copy()


def png_bytes(image: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def write_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ParameterError("screenshot", str(path), "must end in .png")
    atomic_write_bytes(path, png_bytes(image))
    return path


class VideoWriter:
    """MP4 (H.264 through imageio-ffmpeg's own ffmpeg) written to a temporary file beside
    ``path`` and renamed into place on close, so a killed run never leaves half a video."""

    def __init__(self, path: str | os.PathLike, fps: float = 25.0) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ParameterError("video", str(self.path), "must end in .mp4")
        if not 1 <= float(fps) <= 240:
            raise ParameterError("fps", fps, "must be a number in 1..240")
        import imageio.v2 as imageio

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".mp4"
        )
        os.close(fd)
        self._tmp = Path(tmp)
        # macro_block_size=1: any frame size; yuv420p so that every player can read it.
        self._writer = imageio.get_writer(
            self._tmp, fps=float(fps), codec="libx264", macro_block_size=1, quality=7,
            pixelformat="yuv420p", ffmpeg_log_level="error",
        )  # fmt: skip
        self.frames = 0

    def add(self, image: np.ndarray) -> None:
        img = np.asarray(image, np.uint8)
        # yuv420p needs even sizes: drop a last odd row/column.
        self._writer.append_data(img[: img.shape[0] // 2 * 2, : img.shape[1] // 2 * 2])
        self.frames += 1

    def close(self) -> Path:
        self._writer.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self._writer.close()
        with contextlib.suppress(FileNotFoundError):
            self._tmp.unlink()


@contextlib.contextmanager
def video(path: str | os.PathLike, fps: float = 25.0) -> Iterator[VideoWriter]:
    w = VideoWriter(path, fps)
    try:
        yield w
    except BaseException:
        w.abort()
        raise
    w.close()
