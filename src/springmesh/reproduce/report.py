"""reproduction.md and its plots, from the case records and the experiments."""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from springmesh.io import atomic_write_bytes, atomic_write_text
from springmesh.reproduce import paper
from springmesh.reproduce.protocol import JOINTS, mean_or_none

LABEL = {
    "sj-unity": "SJ, Unity semantics (SJ bed)",
    "sj-axial": "SJ, axial spring",
    "cj": "CJ",
}


def _index(rows: Sequence[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    return {
        (r["joint"], r["cells"], r["cube_mass"], r["cube_edge"]): r
        for r in rows
        if r.get("scale", 1.0) == 1.0 and r.get("profile", "unity") == "unity"
    }


def _rel(ours: float | None, ref: float | None) -> str:
    if ours is None or ref is None or ref == 0:
        return ""
    return f" ({100 * (ours / ref - 1):+.0f} %)"


def _fmt(v: float | None, digits: int = 3) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _cell(row: dict[str, Any] | None, key: str, ref: float | None, digits: int = 3) -> str:
    if row is None:
        return "–"
    v = row.get(key)
    if v is None:
        return "n/s" if key in ("d_mean", "k_eq") else "–"
    return f"{v:.{digits}f} / {ref:.{digits}f}{_rel(v, ref)}" if ref is not None else _fmt(v)


def _resolution_table(idx, joint: str, key: str, paper_table: dict, digits: int) -> str:
    head = "| cells | " + " | ".join(f"cube {e:g} m" for e in paper.CUBE_EDGES) + " |"
    lines = [head, "|---" * (1 + len(paper.CUBE_EDGES)) + "|"]
    for c in paper.RESOLUTIONS:
        cells = [
            _cell(idx.get((joint, c, 10.0, e)), key, paper_table[c][i], digits)
            for i, e in enumerate(paper.CUBE_EDGES)
        ]
        lines.append(f"| {c}x{c} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _at_load(idx, joint: str, mass: float) -> list[dict[str, Any]]:
    """The cases of one set-up and cube mass that Tables 3 and 5 average (>= 10 cells)."""
    return [r for (j, c, m, _), r in idx.items() if j == joint and m == mass and c >= 10]


def _load_means(idx, joint: str, key: str) -> list[tuple[float, float]]:
    """(mass, mean of ``key``) for each cube mass that has a value."""
    means = [
        (m, mean_or_none(r.get(key) for r in _at_load(idx, joint, m))) for m in paper.CUBE_MASSES
    ]
    return [(m, v) for m, v in means if v is not None]


def _load_table(idx, joint: str, paper_table: dict) -> str:
    with_oracle = joint in ("sj-unity", "sj-axial")
    head = "| load [kg] | F [N] | D_mean ours / paper | K_mean ours / paper | ΔK ours / paper |"
    if with_oracle:
        head += " K_mean oracle | ΔK oracle |"
    lines = [head, "|---" * (7 if with_oracle else 5) + "|"]
    base = base_o = None
    used = 0
    for m in paper.CUBE_MASSES:
        sel = _at_load(idx, joint, m)
        used += sum(1 for r in sel if r.get("d_mean") is not None)
        d = mean_or_none(r.get("d_mean") for r in sel)
        k = mean_or_none(r.get("k_eq") for r in sel)
        ko = mean_or_none(r.get("oracle_k_eq") for r in sel)
        if m == paper.CUBE_MASSES[0]:
            base, base_o = k, ko
        dk = 100 * (k / base - 1) if k is not None and base else None
        dko = 100 * (ko / base_o - 1) if ko is not None and base_o else None
        fc, pd, pk, pdk = paper_table[m]
        line = (
            f"| {m:g} | {fc:.2f} | {_fmt(d)} / {pd:.3f} | {_fmt(k, 1)} / {pk:.1f} | "
            f"{_fmt(dk, 0)} % / {pdk:.0f} % |"
        )
        if with_oracle:
            line += f" {_fmt(ko, 1)} | {_fmt(dko, 0)} % |"
        lines.append(line)
    total = sum(1 for (j, c, _, _) in idx if j == joint and c >= 10)
    lines.append(
        f"\nMeans over the {used} settled of {total} cases with ≥ 10 cells in this run (the"
        " oracle over all of them); the paper averages 10–50 cells and every edge."
    )
    return "\n".join(lines)


def _summary(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Data-driven headline numbers, per joint set-up."""
    out = [
        "## Summary",
        "",
        "| set-up | cases | settled | load fell through | median Δ to the "
        "paper's D_mean | median PhysX error against the oracle |",
        "|---|---|---|---|---|---|",
    ]
    ref = {
        "sj-unity": paper.TABLE2_D_MEAN,
        "sj-axial": paper.TABLE2_D_MEAN,
        "cj": paper.TABLE4_D_MEAN,
    }
    for joint in JOINTS:
        sel = [r for r in rows if r["joint"] == joint and r.get("scale", 1.0) == 1.0]
        if not sel:
            continue
        fell = sum("fell through" in r["reason"] for r in sel)
        diffs = [
            r["d_mean"] / ref[joint][r["cells"]][paper.CUBE_EDGES.index(r["cube_edge"])] - 1
            for r in sel
            if r.get("d_mean") is not None
            and r["cube_mass"] == 10.0
            and r["cube_edge"] in paper.CUBE_EDGES
        ]
        errs = [r["oracle_rel_err"] for r in sel if r.get("oracle_rel_err") is not None]
        med = f"{100 * float(np.median(diffs)):+.0f} % ({len(diffs)})" if diffs else "–"
        med_o = f"{100 * float(np.median(errs)):+.1f} % ({len(errs)})" if errs else "–"
        out.append(
            f"| {LABEL[joint]} | {len(sel)} | {sum(r['settled'] for r in sel)} | "
            f"{fell} | {med} | {med_o} |"
        )
    out.append("")
    return out


def _savefig(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())


def _finish(fig, ax, out: Path, name: str, made: list[str], fontsize: int = 7) -> None:
    """Grid, legend, write the PNG atomically, close, and list it."""
    import matplotlib.pyplot as plt

    ax.grid(alpha=0.3)
    ax.legend(fontsize=fontsize)
    _savefig(fig, out / name)
    plt.close(fig)
    made.append(name)


def plots(rows: Sequence[dict[str, Any]], exps: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = _index(rows)
    made = []
    for key, ylabel, fname, paper_sj, paper_cj in (
        (
            "d_mean",
            "D_mean [m]",
            "d_mean_vs_resolution.png",
            paper.TABLE2_D_MEAN,
            paper.TABLE4_D_MEAN,
        ),
        ("k_eq", "K_eq [N/m]", "k_eq_vs_resolution.png", paper.TABLE2_K_EQ, paper.TABLE4_K_EQ),
    ):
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
            if key == "d_mean" and joint != "cj":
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
        _savefig(fig, out / fname)
        plt.close(fig)
        made.append(fname)

    fig, ax = plt.subplots(figsize=(6, 4))
    for i, joint in enumerate(JOINTS):
        pts = _load_means(idx, joint, "k_eq")
        if pts:
            ax.plot(*zip(*pts, strict=True), "o-", color=f"C{i}", label=f"ours: {LABEL[joint]}")
        pts = _load_means(idx, joint, "oracle_k_eq") if joint != "cj" else []
        if pts:
            ax.plot(*zip(*pts, strict=True), ":", color=f"C{i}", label="  its oracle")
    ax.plot(
        paper.CUBE_MASSES,
        [paper.TABLE3[m][2] for m in paper.CUBE_MASSES],
        "x--",
        color="k",
        label="paper SJ (Table 3)",
    )
    ax.plot(
        paper.CUBE_MASSES,
        [paper.TABLE5[m][2] for m in paper.CUBE_MASSES],
        "s--",
        color="grey",
        label="paper CJ (Table 5)",
    )
    ax.set_xlabel("cube mass [kg]")
    ax.set_ylabel("mean K_eq [N/m]")
    ax.set_yscale("log")
    _finish(fig, ax, out, "k_eq_vs_load.png", made)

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
    _finish(fig, ax, out, "deflection_profile.png", made)

    if "fig4" in exps:
        f4 = exps["fig4"]
        fig, ax = plt.subplots(figsize=(6, 4))
        for i, prof in enumerate(f4["profiles"]):
            for joint, style in (("spring", "-"), ("configurable", "--")):
                run = f4[prof][joint]
                ax.plot(run["t"], run["tip_sag"], style, color=f"C{i}", label=f"{joint}, {prof}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("tip sag [m]")
        ax.set_title(f"Sheet held by one edge ({f4['size']:g} m, k = {f4['k']:g} N/m)")
        _finish(fig, ax, out, "fig4_tip_sag.png", made)
    return made


def write(rows: Sequence[dict[str, Any]], exps: dict[str, Any], out: str | os.PathLike) -> Path:
    """Write reproduction.md (and its PNG plots) into ``out``."""
    from springmesh.reproduce.experiments import load_law
    from springmesh.topology import table1

    out = Path(out)
    idx = _index(rows)
    figures = plots(rows, exps, out)
    n_set = sum(1 for r in rows if r["settled"])
    md: list[str] = [
        "# Reproduction of Sellart et al. 2026, section 4",
        "",
        "Generated by `springmesh reproduce`. Engine: PhysX 5 through SAPIEN, `unity` profile",
        "(PGS, 6/1 iterations, sleep threshold 0.005: the original project's settings),",
        "dt = 0.01 s.",
        f"Cases run: {len(rows)}, settled: {n_set}. Every case: `cases.csv`.",
        "",
        "Cells read `ours / paper (relative difference)`. `n/s`: the case did not settle or its",
        "load fell through the mesh (the reason is in `cases.csv`); `–`: not in this run",
        "(`--full` runs every case).",
        "",
        "## What differs from the paper's runs",
        "",
        "- PhysX 5.x (SAPIEN 3.0.3) instead of Unity 2021.3's PhysX 4.1; no game engine around it.",
        "- The paper does not say when it read the state (its settle criterion): ours is",
        "  'every free node and the cube move slower than 1 mm/s for 0.5 s', at most 60 s.",
        "- The paper does not give the damping, the collider radius or the friction of its",
        "  experiment: we use c = k/10 = 1 N s/m (as in every scene of the original),",
        "  radius = spacing (the original's default) and friction 0.6.",
        "- Unity's Spring Joint has two readings (docs/engine.md): `sj-unity` is what Unity",
        "  builds (coincident anchors, rotation frozen as in the original's SJ bed, tolerance",
        "  0.025 m); `sj-axial` is the axial spring of the paper's text. Both are shown, each",
        "  beside its own static-equilibrium oracle (`springmesh.oracle`).",
        "- Nothing is tuned to match: every parameter is the protocol's or the original's.",
        "",
        *_summary(rows),
        "## Table 1: resources (grid vs beehive)",
        "",
        "| topology | nodes | links | max connectivity | area [m²] |",
        "|---|---|---|---|---|",
    ]
    for r in table1():
        md.append(
            f"| {r['label']} | {r['nodes']} | {r['links']} | {r['max_connectivity']} | "
            f"{r['area']:.1f} |"
        )
    md += [
        "",
        "Paper: grid 6x7 → 56 / 181 / 8, beehive 6x7 → 28 / 63 / 6 (reproduced exactly).",
        "",
    ]

    for joint in ("sj-unity", "sj-axial"):
        md += [
            f"## Table 2: {LABEL[joint]}, 10 kg cube — D_mean [m]",
            "",
            _resolution_table(idx, joint, "d_mean", paper.TABLE2_D_MEAN, 3),
            "",
            f"K_eq [N/m] ({LABEL[joint]}):",
            "",
            _resolution_table(idx, joint, "k_eq", paper.TABLE2_K_EQ, 1),
            "",
        ]
        oracle_rows = [
            f"| {c}x{c} | "
            + " | ".join(
                _fmt((idx.get((joint, c, 10.0, e)) or {}).get("oracle_d_mean"))
                for e in paper.CUBE_EDGES
            )
            + " |"
            for c in paper.RESOLUTIONS
        ]
        md += [
            "Static-equilibrium oracle of the same model, D_mean [m]:",
            "",
            "| cells | " + " | ".join(f"cube {e:g} m" for e in paper.CUBE_EDGES) + " |",
            "|---" * 5 + "|",
            *oracle_rows,
            "",
        ]
    md += [
        "## Table 4: CJ, 10 kg cube — D_mean [m]",
        "",
        _resolution_table(idx, "cj", "d_mean", paper.TABLE4_D_MEAN, 3),
        "",
        "K_eq [N/m] (CJ):",
        "",
        _resolution_table(idx, "cj", "k_eq", paper.TABLE4_K_EQ, 1),
        "",
    ]
    for joint in ("sj-unity", "sj-axial"):
        md += [
            f"## Table 3: load dependence, {LABEL[joint]}",
            "",
            _load_table(idx, joint, paper.TABLE3),
            "",
        ]
    md += ["## Table 5: load dependence, CJ", "", _load_table(idx, "cj", paper.TABLE5), ""]

    fits = load_law(rows)
    oracle_fits = {
        (f["joint"], f["cells"], f["cube_edge"]): f["b"] for f in load_law(rows, "oracle_d_mean")
    }
    md += [
        "## The load–stiffness law: D_mean = a·F^b",
        "",
        "A flat network of axial springs without pretension has no linear stiffness and",
        "stiffens as it deflects (b → 1/3), which makes K_eq = m g / D_mean rise with the",
        "load. A linear spring gives b = 1; Unity's tolerance (a 2.5 cm dead zone per link)",
        "makes the coincident-anchor spring stiffen too.",
        "",
        "| set-up | cells | cube | loads | b (PhysX) | b (oracle) |",
        "|---|---|---|---|---|---|",
    ]
    physx_fits = {(f["joint"], f["cells"], f["cube_edge"]): f for f in fits}
    for key in sorted(set(physx_fits) | set(oracle_fits)):
        f = physx_fits.get(key)
        md.append(
            f"| {LABEL[key[0]]} | {key[1]} | {key[2]:g} | {f['loads'] if f else '–'} | "
            f"{_fmt(f['b'] if f else None)} | {_fmt(oracle_fits.get(key))} |"
        )
    for joint, tab in (("SJ", paper.TABLE3), ("CJ", paper.TABLE5)):
        pf = np.array([tab[m][0] for m in paper.CUBE_MASSES])
        pdm = np.array([tab[m][1] for m in paper.CUBE_MASSES])
        md.append(
            f"| paper {joint} (Tables 3/5 means) | 10–50 | all | 3 | "
            f"{np.polyfit(np.log(pf), np.log(pdm), 1)[0]:.3f} | – |"
        )
    md.append("")

    scaled = [
        r
        for r in rows
        if r.get("scale", 1.0) != 1.0
        or (
            r["joint"] in ("sj-axial", "sj-unity")
            and r["cells"] == 10
            and r["cube_mass"] == 10.0
            and r["cube_edge"] == 4.0
        )
    ]
    if any(r.get("scale", 1.0) != 1.0 for r in scaled):
        md += [
            "## Section 5: precision at small scale",
            "",
            "Mesh, cube and load scaled together (10 cells, 10 kg·s cube of edge 4 m·s);",
            "the relative error of PhysX against the oracle of the same model.",
            "",
            "| set-up | scale | D_mean PhysX [m] | D_mean oracle [m] | relative error | note |",
            "|---|---|---|---|---|---|",
        ]
        for r in sorted(scaled, key=lambda r: (r["joint"], -r.get("scale", 1.0))):
            err = r.get("oracle_rel_err")
            md.append(
                f"| {LABEL[r['joint']]} | {r.get('scale', 1.0):g} | {_fmt(r.get('d_mean'), 5)} | "
                f"{_fmt(r.get('oracle_d_mean'), 5)} | "
                f"{'–' if err is None else f'{100 * err:+.1f} %'} | {r['reason']} |"
            )
        md.append("")

    if "fig4" in exps:
        f4 = exps["fig4"]
        md += [
            "## Fig. 4: a sheet held by one edge",
            "",
            f"{f4['cells']}x{f4['cells']} cells on {f4['size']:g} m (the sheet's length), "
            f"k = {f4['k']:g} N/m, c = {f4['c']:g} N s/m (the original's cloth scene), gravity "
            "on the nodes. Mean tip sag over the last 0.1 s:",
            "",
            "| profile | Spring Joint [m] | Configurable Joint [m] |",
            "|---|---|---|",
        ]
        for prof in f4["profiles"]:
            md.append(
                f"| {prof} | {f4[prof]['spring']['final']:.2f} | "
                f"{f4[prof]['configurable']['final']:.2f} |"
            )
        md += [
            "",
            "Under PGS with 6 iterations a stiff, heavily damped joint delivers only part "
            "of its stiffness (docs/engine.md), which hides most of the CJ's bending "
            "stiffness; TGS with 32 iterations shows it.",
            "",
            "![tip sag](fig4_tip_sag.png)",
            "",
        ]
    if "fig3_penetration" in exps:
        p = exps["fig3_penetration"]
        md += [
            "## Fig. 3 / section 2.3: a cube pressed into a multilayer pad",
            "",
            f"{p['layers']} layers of {p['cells']}x{p['cells']} cells, bottom layer frozen, "
            f"{p['mass']:g} kg cube of edge 1 m, Configurable Joints.",
            "",
            "| colliders | penetration [m] | outcome |",
            "|---|---|---|",
            f"| every layer | {p['all']['penetration']:.3f} | {p['all']['reason']} |",
            f"| top layer only | {p['top']['penetration']:.3f} | {p['top']['reason']} |",
            "",
        ]
    if "fig3_shear" in exps:
        s = exps["fig3_shear"]
        md += [
            "## Fig. 3a: shear of a multilayer pad",
            "",
            f"{s['layers']} layers of {s['cells']}x{s['cells']} cells, bottom frozen, axial "
            f"springs, {s['force_per_node']:g} N sideways on every top-layer node.",
            "",
            "| inter-layer links | mean top-layer shear [m] | outcome |",
            "|---|---|---|",
            f"| vertical only | {s['vertical']['shear']:.4f} | {s['vertical']['reason']} |",
            f"| vertical + 4 diagonals | {s['vertical+4']['shear']:.4f} | "
            f"{s['vertical+4']['reason']} |",
            "",
        ]
    md += ["## Plots", ""] + [f"![{f}]({f})" for f in figures if f != "fig4_tip_sag.png"] + [""]
    path = out / "reproduction.md"
    atomic_write_text(path, "\n".join(md))
    return path
