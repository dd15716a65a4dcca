"""The PNG plots of reproduction.md, each written atomically; each function returns the
file's name."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from springmesh.io import atomic_write_bytes
from springmesh.reproduce import paper
from springmesh.reproduce.protocol import JOINTS
from springmesh.reproduce.tables import LABEL, Index, index, load_means, lost, variant_names

FIG4 = "fig4_tip_sag.png"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, name: str) -> str:
    """Write the PNG atomically, close the figure; the file's name."""
    plt = _pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(out / name, buf.getvalue())
    plt.close(fig)
    return name


def _finish(fig, ax, out: Path, name: str, fontsize: int = 7) -> str:
    """Grid, legend, write."""
    ax.grid(alpha=0.3)
    ax.legend(fontsize=fontsize)
    return _save(fig, out, name)


def vs_resolution(idx: Index, key: str, out: Path) -> str:
    """``key`` (d_mean or k_eq) against the cells per side, one panel per joint set-up."""
    plt = _pyplot()
    ylabel, fname, paper_sj, paper_cj = {
        "d_mean": ("D_mean [m]", "d_mean_vs_resolution.png", paper.TABLE2_D_MEAN,
                   paper.TABLE4_D_MEAN),
        "k_eq": ("K_eq [N/m]", "k_eq_vs_resolution.png", paper.TABLE2_K_EQ, paper.TABLE4_K_EQ),
    }[key]  # fmt: skip
    fig, axes = plt.subplots(1, len(JOINTS), figsize=(5 * len(JOINTS), 4), sharey=True)
    for ax, joint in zip(axes, JOINTS, strict=True):
        ref = paper_cj if joint == "cj" else paper_sj
        for i, e in enumerate(paper.CUBE_EDGES):
            pts = [
                (c, idx[(joint, c, 10.0, e)].get(key))
                for c in paper.RESOLUTIONS
                if (joint, c, 10.0, e) in idx
            ]
            pts = [(c, v) for c, v in pts if v is not None]
            color = f"C{i}"
            if pts:
                ax.plot(*zip(*pts, strict=True), "o-", color=color, label=f"ours, cube {e:g}")
            ax.plot(
                paper.RESOLUTIONS,
                [ref[c][i] for c in paper.RESOLUTIONS],
                "x--",
                color=color,
                alpha=0.6,
                label=f"paper, cube {e:g}",
            )
        if key == "d_mean":
            pts = [
                (c, idx[(joint, c, 10.0, 4.0)].get("oracle_d_mean"))
                for c in paper.RESOLUTIONS
                if (joint, c, 10.0, 4.0) in idx
            ]
            if pts:
                ax.plot(*zip(*pts, strict=True), "k:", label="oracle, cube 4")
        ax.set_title(f"{LABEL[joint]}, 10 kg")
        ax.set_xlabel("cells per side")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[-1].legend(fontsize=7)
    return _save(fig, out, fname)


def k_eq_vs_load(idx: Index, out: Path) -> str:
    """Mean K_eq against the cube mass, ours, the oracles' and the paper's."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, joint in enumerate(JOINTS):
        pts = load_means(idx, joint, "k_eq")
        if pts:
            ax.plot(*zip(*pts, strict=True), "o-", color=f"C{i}", label=f"ours: {LABEL[joint]}")
        pts = load_means(idx, joint, "oracle_k_eq")
        if pts:
            ax.plot(*zip(*pts, strict=True), ":", color=f"C{i}", label="  its oracle")
    for table, style, color, label in (
        (paper.TABLE3, "x--", "k", "paper SJ (Table 3)"),
        (paper.TABLE5, "s--", "grey", "paper CJ (Table 5)"),
    ):
        k_mean = [table[m][2] for m in paper.CUBE_MASSES]
        ax.plot(paper.CUBE_MASSES, k_mean, style, color=color, label=label)
    ax.set_xlabel("cube mass [kg]")
    ax.set_ylabel("mean K_eq [N/m]")
    ax.set_yscale("log")
    return _finish(fig, ax, out, "k_eq_vs_load.png")


def deflection_profile(idx: Index, out: Path) -> str:
    """The centre-line deflection of the largest 10 kg, 4 m case of each set-up."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, joint in enumerate(JOINTS):
        cand = [r for (j, c, m, e), r in idx.items() if j == joint and m == 10.0 and e == 4.0]
        if not cand:
            continue
        r = max(cand, key=lambda r: r["cells"])
        ax.plot(
            r["profile_x"],
            r["profile_w"],
            "-",
            color=f"C{i}",
            label=f"{LABEL[joint]}, {r['cells']} cells" + ("" if r["settled"] else " (n/s)"),
        )
        if r.get("oracle_profile_w"):
            ax.plot(r["profile_x"], r["oracle_profile_w"], ":", color=f"C{i}", label="  oracle")
    ax.invert_yaxis()
    ax.set_xlabel("x along the centre line [m]")
    ax.set_ylabel("deflection, down [m]")
    ax.set_title("10 kg cube, edge 4 m")
    return _finish(fig, ax, out, "deflection_profile.png")


def fig4_tip_sag(f4: dict[str, Any], out: Path, name: str = FIG4) -> str:
    """Tip sag over time, Spring and Configurable Joint, for each engine run of Fig. 4."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, run in enumerate(f4["runs"]):
        for joint, style in (("spring", "-"), ("configurable", "--")):
            ax.plot(
                run[joint]["t"],
                run[joint]["tip_sag"],
                style,
                color=f"C{i}",
                label=f"{joint}, {run['label']}",
            )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tip sag [m]")
    ax.set_title(f"Sheet held by one edge ({f4['size']:g} m, k = {f4['k']:g} N/m)")
    return _finish(fig, ax, out, name)


def write(rows: Sequence[dict[str, Any]], exps: dict[str, Any], out: Path) -> list[str]:
    """Every plot the rows and experiments allow; their file names."""
    idx = index(rows)
    made = [
        vs_resolution(idx, "d_mean", out),
        vs_resolution(idx, "k_eq", out),
        k_eq_vs_load(idx, out),
        deflection_profile(idx, out),
    ]
    if "fig4" in exps:
        made.append(fig4_tip_sag(exps["fig4"], out))
    return made


ENGINES_SJ_BED = "engines_sj_bed.png"


def engines_sj_bed(variants, out: Path, edge: float = 4.0) -> str:
    """The SJ bed's D_mean against the cells per side (10 kg, ``edge`` m cube) for each
    engine variant, the oracle and the paper; a lost load is a cross at the oracle's value."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    _engines_panel(ax, variants, "sj-unity", edge)
    ax.set_title(f"SJ bed, 10 kg cube of {edge:g} m: each engine against the oracle", fontsize=9)
    return _finish(fig, ax, out, ENGINES_SJ_BED)


ENGINES_VS_RESOLUTION = "engines_d_mean_vs_resolution.png"


def _per_setup(draw, out: Path, name: str) -> str:
    """A figure of one panel per joint set-up, each drawn by ``draw(ax, joint)``."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(JOINTS), figsize=(5 * len(JOINTS), 4))
    for ax, joint in zip(axes, JOINTS, strict=True):
        draw(ax, joint)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # a set-up not in this run: an empty panel
            ax.legend(fontsize=6)
    return _save(fig, out, name)


def engines_vs_resolution(variants, out: Path, edge: float = 4.0) -> str:
    """D_mean against the cells per side for every set-up, one panel each, every engine
    variant overlaid with the paper and the oracle."""

    def draw(ax, joint: str) -> None:
        _engines_panel(ax, variants, joint, edge)
        ax.set_title(f"{LABEL[joint]}, 10 kg, {edge:g} m cube", fontsize=9)

    return _per_setup(draw, out, ENGINES_VS_RESOLUTION)


def _engines_panel(ax, variants, joint: str, edge: float) -> None:
    i_edge = paper.CUBE_EDGES.index(edge)
    cells = list(paper.RESOLUTIONS)
    ref = paper.TABLE4_D_MEAN if joint == "cj" else paper.TABLE2_D_MEAN
    ax.plot(cells, [ref[c][i_edge] for c in cells], "k:", marker=".",
            label="paper (Unity's PhysX)")  # fmt: skip
    oracle: dict[int, float] = {}
    for name, (_, _, rows, _) in zip(variant_names(variants), variants, strict=True):
        idx = index(rows)
        ok, fell = [], []
        for c in cells:
            r = idx.get((joint, c, 10.0, edge))
            if r is None:
                continue
            if r.get("oracle_d_mean") is not None:
                oracle[c] = r["oracle_d_mean"]
            if lost(r):
                fell.append(c)
            elif r.get("d_mean") is not None:
                ok.append((c, r["d_mean"]))
        xs, ys = (list(v) for v in zip(*ok, strict=True)) if ok else ([], [])
        (line,) = ax.plot(xs, ys, marker="o", label=name)
        if fell:  # at the oracle's value, or the paper's where the record has none
            at = [oracle.get(c, ref[c][i_edge]) for c in fell]
            ax.plot(fell, at, ls="", marker="x", ms=10, mew=2, color=line.get_color(),
                    label=f"{name}: load lost")  # fmt: skip
    if oracle:
        xs = sorted(oracle)
        ax.plot(xs, [oracle[c] for c in xs], "k-", lw=2, alpha=0.4, label="oracle (static)")
    ax.set_xlabel("cells per side")
    ax.set_ylabel("D_mean [m]")


ENGINES_K_EQ_VS_LOAD = "engines_k_eq_vs_load.png"
ENGINES_PROFILE = "engines_deflection_profile.png"
ENGINES_FIG4 = "engines_fig4_tip_sag.png"


def engines_k_eq_vs_load(variants, out: Path) -> str:
    """Mean K_eq against the cube mass, a panel per set-up, every engine variant overlaid
    with its oracle and the paper's Table 3 or 5."""
    names = variant_names(variants)

    def draw(ax, joint: str) -> None:
        table = paper.TABLE5 if joint == "cj" else paper.TABLE3
        ax.plot(paper.CUBE_MASSES, [table[m][2] for m in paper.CUBE_MASSES], "k:", marker=".",
                label="paper")  # fmt: skip
        oracle = None
        for name, (_, _, rows, _) in zip(names, variants, strict=True):
            idx = index(rows)
            pts = load_means(idx, joint, "k_eq")
            ax.plot(*(zip(*pts, strict=True) if pts else ([], [])), "o-", label=name)
            if oracle is None:
                oracle = load_means(idx, joint, "oracle_k_eq") or None
        if oracle:
            ax.plot(*zip(*oracle, strict=True), "k-", lw=2, alpha=0.4, label="oracle (static)")
        ax.set_xlabel("cube mass [kg]")
        ax.set_ylabel("mean K_eq [N/m]")
        ax.set_yscale("log")
        ax.set_title(LABEL[joint], fontsize=9)

    return _per_setup(draw, out, ENGINES_K_EQ_VS_LOAD)


def engines_deflection_profile(variants, out: Path) -> str:
    """The centre-line deflection under the 10 kg, 4 m cube at the largest resolution run, a
    panel per set-up, every engine variant overlaid with the oracle's."""
    names = variant_names(variants)

    def draw(ax, joint: str) -> None:
        oracle = None
        for name, (_, _, rows, _) in zip(names, variants, strict=True):
            cand = [r for (j, c, m, e), r in index(rows).items()
                    if j == joint and m == 10.0 and e == 4.0]  # fmt: skip
            if not cand:
                continue
            r = max(cand, key=lambda r: r["cells"])
            note = "" if r["settled"] else " (n/s)"
            ax.plot(r["profile_x"], r["profile_w"], "-", label=f"{name}, {r['cells']} cells{note}")
            if r.get("oracle_profile_w") and oracle is None:
                oracle = (r["profile_x"], r["oracle_profile_w"])
        if oracle:
            ax.plot(*oracle, "k-", lw=2, alpha=0.4, label="oracle (static)")
        ax.invert_yaxis()
        ax.set_xlabel("x along the centre line [m]")
        ax.set_ylabel("deflection, down [m]")
        ax.set_title(f"{LABEL[joint]}, 10 kg cube, edge 4 m", fontsize=9)

    return _per_setup(draw, out, ENGINES_PROFILE)


def engines_fig4_tip_sag(variants, out: Path) -> str | None:
    """Fig. 4's tip sag over time for every engine run of every variant (each run once)."""
    runs, seen = [], set()
    for _, _, _, exps in variants:
        for run in (exps.get("fig4") or {}).get("runs", []):
            if run["label"] not in seen:
                seen.add(run["label"])
                runs.append(run)
    if not runs:
        return None
    engines = [r["label"].split(" ")[0] for r in runs]  # the engine alone where that is enough
    runs = [
        {**r, "label": e} if engines.count(e) == 1 else r
        for r, e in zip(runs, engines, strict=True)
    ]
    f4 = next(exps["fig4"] for *_, exps in variants if exps.get("fig4"))
    return fig4_tip_sag({**f4, "runs": runs}, out, ENGINES_FIG4)
