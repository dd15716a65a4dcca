"""The markdown sections of reproduction.md: each function returns one section's text.

Sections end with an empty line, so that joining them with newlines separates them.
The rows given are one engine run's case records (see ``engine_of``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from springmesh.errors import ParameterError
from springmesh.reproduce import paper
from springmesh.reproduce.protocol import JOINTS, mean_or_none

LABEL = {
    "sj-unity": "SJ, Unity semantics (SJ bed)",
    "sj-axial": "SJ, axial spring",
    "cj": "CJ",
}

Index = dict[tuple, dict[str, Any]]


# --- the rows --------------------------------------------------------------------------


# What the CJ's oracle is, and why an exact engine is not on it under the protocol's friction.
CJ_ORACLE_NOTE = (
    "The CJ's oracle solves the Configurable Joint's law with the nodes turning (angular",
    "drives, per-axis soft limit) under a frictionless cube held centred and upright. Only a",
    "joint's parent carries its anchor, so a CJ mesh pushes a centred cube sideways and tilts",
    "it; the protocol's friction holds it near the centre, and its D_mean is then a few percent",
    "off the guided oracle even for an exact engine (frictionless, msd rests on the oracle's",
    "free cube within 0.5 %: docs/oracle.md).",
)


def engine_of(rows: Sequence[dict[str, Any]]) -> tuple[str, dict[str, Any]]:
    """The engine and its options that made every row; ParameterError if the rows are
    empty or come from more than one engine run (one report per engine run)."""
    runs = {(r.get("engine"), json.dumps(r.get("engine_options"), sort_keys=True)): r for r in rows}
    if len(runs) != 1:
        from springmesh.reproduce.experiments import engine_label

        names = sorted(
            engine_label(str(e), r.get("engine_options") or {}) for (e, _), r in runs.items()
        )
        raise ParameterError(
            "rows",
            f"{len(runs)} engine runs" + (f" ({'; '.join(names)})" if names else ""),
            "a report covers the case records of exactly one engine and its options",
        )
    (engine, _), row = next(iter(runs.items()))
    if engine is None:
        raise ParameterError("rows", "records without an engine", "rerun the cases")
    return engine, dict(row.get("engine_options") or {})


def lost(row: dict[str, Any]) -> bool:
    """Whether a case's load fell through the mesh."""
    return "fell through" in (row.get("reason") or "")


def index(rows: Sequence[dict[str, Any]]) -> Index:
    """The scale-1 cases by (joint, cells, cube mass, cube edge)."""
    return {
        (r["joint"], r["cells"], r["cube_mass"], r["cube_edge"]): r
        for r in rows
        if r.get("scale", 1.0) == 1.0
    }


def at_load(idx: Index, joint: str, mass: float) -> list[dict[str, Any]]:
    """The cases of one set-up and cube mass that Tables 3 and 5 average (>= 10 cells)."""
    return [r for (j, c, m, _), r in idx.items() if j == joint and m == mass and c >= 10]


def load_means(idx: Index, joint: str, key: str) -> list[tuple[float, float]]:
    """(mass, mean of ``key``) for each cube mass that has a value."""
    means = [
        (m, mean_or_none(r.get(key) for r in at_load(idx, joint, m))) for m in paper.CUBE_MASSES
    ]
    return [(m, v) for m, v in means if v is not None]


# --- formatting ------------------------------------------------------------------------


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


def _lines(*lines: str) -> str:
    return "\n".join(lines)


# --- engine-specific remarks -----------------------------------------------------------


def engine_settings(engine: str, options: Mapping[str, Any]) -> str:
    """What the options mean for the solver, as the engine says it ("" if it does not)."""
    from springmesh.engines import settings

    return settings(engine, options)


# --- sections --------------------------------------------------------------------------


def header(rows: Sequence[dict[str, Any]], engine: str, options: Mapping[str, Any]) -> str:
    """Title, the engine run, the legend of the cells."""
    from springmesh.engines import describe
    from springmesh.reproduce.experiments import engine_label
    from springmesh.scene import DT

    d = describe(engine)
    settings = engine_settings(engine, options)
    return _lines(
        "# Reproduction of Sellart et al. 2026, section 4",
        "",
        f"Generated by `springmesh reproduce`. Engine: {engine_label(engine, options)}, "
        f"{d['package']} {d['package_version'] or 'not installed'}",
        f"({d['summary']}).",
        *([f"Solver: {settings}."] if settings else []),
        f"dt = {DT:g} s.",
        f"Cases run: {len(rows)}, settled: {sum(1 for r in rows if r['settled'])}. "
        "Every case: `cases.csv`.",
        "",
        "Cells read `ours / paper (relative difference)`. `n/s`: the case did not settle or its",
        "load fell through the mesh (the reason is in `cases.csv`); `–`: not in this run",
        "(`--full` runs every case).",
        "",
    )


def differences(engine: str, options: Mapping[str, Any]) -> str:
    """What differs from the paper's runs."""
    from springmesh.engines import describe
    from springmesh.reproduce.experiments import engine_label

    d = describe(engine)
    return _lines(
        "## What differs from the paper's runs",
        "",
        f"- {engine_label(engine, options)}, {d['package']} "
        f"{d['package_version'] or 'not installed'}, instead of Unity 2021.3's PhysX 4.1;"
        " no game engine around it.",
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
    )


def summary(rows: Sequence[dict[str, Any]], label: str) -> str:
    """Data-driven headline numbers, per joint set-up."""
    out = [
        "## Summary",
        "",
        "| set-up | cases | settled | load fell through | median Δ to the "
        f"paper's D_mean | median {label} error against the oracle |",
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
        fell = sum(lost(r) for r in sel)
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
    return _lines(*out)


def side_by_side(rows: Sequence[dict[str, Any]], others: Sequence[dict[str, Any]]) -> str:
    """This run, other engine runs of the same cases, and the oracle: per set-up, the median
    error against the oracle over the cases both settled, and each case where they part."""
    if not others:
        return ""
    from springmesh.reproduce.experiments import engine_label
    from springmesh.reproduce.protocol import CASE_KEY

    def key(r: dict[str, Any]) -> tuple:
        return tuple(r.get(k) for k in CASE_KEY)

    engine, options = engine_of(rows)
    labels = {(engine, engine_label(engine, options))}
    labels |= {(str(r["engine"]), engine_label(str(r["engine"]), r.get("engine_options") or {}))
               for r in others}  # fmt: skip
    engines = [e for e, _ in labels]

    def name(e: str, opts: Mapping[str, Any]) -> str:  # the engine alone where that is enough
        return e if engines.count(e) == 1 else engine_label(e, opts)

    me = name(engine, options)
    runs: dict[str, dict[tuple, dict[str, Any]]] = {}
    for r in others:
        runs.setdefault(name(str(r["engine"]), r.get("engine_options") or {}), {})[key(r)] = r
    mine = {key(r): r for r in rows}
    out = [
        "## Engines side by side",
        "",
        "The same cases run by other engines (their records in `cases/`), against the same",
        "static-equilibrium oracle. Every engine here realises the same force laws",
        "(`springmesh.links`): where one is off the oracle and another is not, the difference is",
        "that engine's (docs/engine.md: PhysX's PGS under-delivers stiff links and does not solve",
        "the coincident anchors under a load; docs/msd.md: msd's own limits).",
        "",
    ]
    for label, theirs in sorted(runs.items()):
        full = {
            engine_label(str(r["engine"]), r.get("engine_options") or {}) for r in theirs.values()
        }
        out += [
            f"### {me} and {label}",
            "",
            f"{label}: {'; '.join(sorted(full))}.",
            "",
            f"| set-up | cases | settled ({me} / {label}) | load fell through | median error "
            f"against the oracle, both settled ({me} / {label}) |",
            "|---|---|---|---|---|",
        ]
        parted = []
        for joint in JOINTS:
            pairs = [(mine[k], theirs[k]) for k in mine if k in theirs and k[0] == joint]
            if not pairs:
                continue
            both = [(a, b) for a, b in pairs if a.get("oracle_rel_err") is not None
                    and b.get("oracle_rel_err") is not None]  # fmt: skip
            med = (
                " / ".join(
                    f"{100 * float(np.median([p[i]['oracle_rel_err'] for p in both])):+.1f} %"
                    for i in (0, 1)
                )
                + f" ({len(both)})"
                if both
                else "–"
            )
            fell = " / ".join(str(sum(lost(p[i]) for p in pairs)) for i in (0, 1))
            settled = " / ".join(str(sum(bool(p[i]["settled"]) for p in pairs)) for i in (0, 1))
            out.append(f"| {LABEL[joint]} | {len(pairs)} | {settled} | {fell} | {med} |")
            for a, b in pairs:
                da, db = a.get("d_mean"), b.get("d_mean")
                if (da is None) != (db is None) or (da and db and abs(da / db - 1) > 0.05):
                    parted.append((joint, a, b))
        out.append("")
        if parted:
            parted.sort(
                key=lambda p: (list(JOINTS).index(p[0]), *(p[1].get(k) for k in CASE_KEY[1:]))
            )
            out += [
                "Cases where the two part (D_mean more than 5 % apart, or one did not settle):",
                "",
                f"| set-up | cells | cube | {me} D_mean | {label} D_mean | oracle "
                "| why not settled |",
                "|---|---|---|---|---|---|---|",
            ]
            for joint, a, b in parted:
                why = "; ".join(
                    f"{n}: {r['reason']}" for n, r in ((me, a), (label, b)) if not r["settled"]
                )
                scale = a.get("scale", 1.0)
                cube = f"{a['cube_mass']:g} kg, {a['cube_edge']:g} m"
                cube += f" (scale {scale:g})" if scale != 1.0 else ""
                out.append(
                    f"| {LABEL[joint]} | {a['cells']}x{a['cells']} | {cube} | "
                    f"{_fmt(a.get('d_mean'))} | {_fmt(b.get('d_mean'))} | "
                    f"{_fmt(a.get('oracle_d_mean'))} | {why or '–'} |"
                )
            out.append("")
    return _lines(*out)


def table1() -> str:
    """Table 1: resources of the grid and the beehive."""
    from springmesh.topology import table1 as resources

    return _lines(
        "## Table 1: resources (grid vs beehive)",
        "",
        "| topology | nodes | links | max connectivity | area [m²] |",
        "|---|---|---|---|---|",
        *(
            f"| {r['label']} | {r['nodes']} | {r['links']} | {r['max_connectivity']} | "
            f"{r['area']:.1f} |"
            for r in resources()
        ),
        "",
        "Paper: grid 6x7 → 56 / 181 / 8, beehive 6x7 → 28 / 63 / 6 (reproduced exactly).",
        "",
    )


def resolution_table(idx: Index, joint: str, key: str, paper_table: dict, digits: int) -> str:
    """cells x cube edge, 10 kg: ``key`` ours / paper."""
    head = "| cells | " + " | ".join(f"cube {e:g} m" for e in paper.CUBE_EDGES) + " |"
    lines = [head, "|---" * (1 + len(paper.CUBE_EDGES)) + "|"]
    for c in paper.RESOLUTIONS:
        cells = [
            _cell(idx.get((joint, c, 10.0, e)), key, paper_table[c][i], digits)
            for i, e in enumerate(paper.CUBE_EDGES)
        ]
        lines.append(f"| {c}x{c} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def oracle_table(idx: Index, joint: str) -> str:
    """cells x cube edge, 10 kg: the oracle's D_mean."""
    return _lines(
        "| cells | " + " | ".join(f"cube {e:g} m" for e in paper.CUBE_EDGES) + " |",
        "|---" * 5 + "|",
        *(
            f"| {c}x{c} | "
            + " | ".join(
                _fmt((idx.get((joint, c, 10.0, e)) or {}).get("oracle_d_mean"))
                for e in paper.CUBE_EDGES
            )
            + " |"
            for c in paper.RESOLUTIONS
        ),
    )


def table2(idx: Index, joint: str) -> str:
    """Table 2 for one Spring Joint set-up: D_mean and K_eq, and the oracle's D_mean."""
    return _lines(
        f"## Table 2: {LABEL[joint]}, 10 kg cube — D_mean [m]",
        "",
        resolution_table(idx, joint, "d_mean", paper.TABLE2_D_MEAN, 3),
        "",
        f"K_eq [N/m] ({LABEL[joint]}):",
        "",
        resolution_table(idx, joint, "k_eq", paper.TABLE2_K_EQ, 1),
        "",
        "Static-equilibrium oracle of the same model, D_mean [m]:",
        "",
        oracle_table(idx, joint),
        "",
    )


def table4(idx: Index) -> str:
    """Table 4: the Configurable Joint's D_mean and K_eq."""
    return _lines(
        "## Table 4: CJ, 10 kg cube — D_mean [m]",
        "",
        resolution_table(idx, "cj", "d_mean", paper.TABLE4_D_MEAN, 3),
        "",
        "K_eq [N/m] (CJ):",
        "",
        resolution_table(idx, "cj", "k_eq", paper.TABLE4_K_EQ, 1),
        "",
        "Static-equilibrium oracle of the same model, D_mean [m]:",
        "",
        oracle_table(idx, "cj"),
        "",
        *CJ_ORACLE_NOTE,
        "",
    )


def load_table(idx: Index, joint: str, paper_table: dict) -> str:
    """Means per cube mass (>= 10 cells) against the paper's Table 3 or 5."""
    head = "| load [kg] | F [N] | D_mean ours / paper | K_mean ours / paper | ΔK ours / paper |"
    head += " K_mean oracle | ΔK oracle |"
    lines = [head, "|---" * 7 + "|"]
    base = base_o = None
    used = 0
    for m in paper.CUBE_MASSES:
        sel = at_load(idx, joint, m)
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
        line += f" {_fmt(ko, 1)} | {_fmt(dko, 0)} % |"
        lines.append(line)
    total = sum(1 for (j, c, _, _) in idx if j == joint and c >= 10)
    lines.append(
        f"\nMeans over the {used} settled of {total} cases with ≥ 10 cells in this run (the"
        " oracle over all of them); the paper averages 10–50 cells and every edge."
    )
    return "\n".join(lines)


def table3(idx: Index, joint: str) -> str:
    """Table 3 for one Spring Joint set-up: load dependence."""
    return _lines(
        f"## Table 3: load dependence, {LABEL[joint]}",
        "",
        load_table(idx, joint, paper.TABLE3),
        "",
    )


def table5(idx: Index) -> str:
    """Table 5: load dependence of the Configurable Joint."""
    return _lines("## Table 5: load dependence, CJ", "", load_table(idx, "cj", paper.TABLE5), "")


def load_law(rows: Sequence[dict[str, Any]], label: str) -> str:
    """The fitted exponent b of D_mean = a·F^b, ours, the oracle's and the paper's."""
    from springmesh.reproduce.experiments import load_law as fit

    fits = {(f["joint"], f["cells"], f["cube_edge"]): f for f in fit(rows)}
    oracle_fits = {
        (f["joint"], f["cells"], f["cube_edge"]): f["b"] for f in fit(rows, "oracle_d_mean")
    }
    md = [
        "## The load–stiffness law: D_mean = a·F^b",
        "",
        "A flat network of axial springs without pretension has no linear stiffness and",
        "stiffens as it deflects (b → 1/3), which makes K_eq = m g / D_mean rise with the",
        "load. A linear spring gives b = 1; Unity's tolerance (a 2.5 cm dead zone per link)",
        "makes the coincident-anchor spring stiffen too.",
        "",
        f"| set-up | cells | cube | loads | b ({label}) | b (oracle) |",
        "|---|---|---|---|---|---|",
    ]
    for key in sorted(set(fits) | set(oracle_fits)):
        f = fits.get(key)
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
    return _lines(*md)


def precision(rows: Sequence[dict[str, Any]], label: str) -> str:
    """Section 5: the error against the oracle at small scale ("" without scaled cases)."""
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
    if not any(r.get("scale", 1.0) != 1.0 for r in scaled):
        return ""
    md = [
        "## Section 5: precision at small scale",
        "",
        "Mesh, cube and load scaled together (10 cells, 10 kg·s cube of edge 4 m·s);",
        f"the relative error of {label} against the oracle of the same model.",
        "",
        f"| set-up | scale | D_mean {label} [m] | D_mean oracle [m] | relative error | note |",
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
    return _lines(*md)


def fig4(f4: dict[str, Any], plot: str = "fig4_tip_sag.png") -> str:
    """Fig. 4: the final tip sag of each engine run, Spring against Configurable Joint."""
    md = [
        "## Fig. 4: a sheet held by one edge",
        "",
        f"{f4['cells']}x{f4['cells']} cells on {f4['size']:g} m (the sheet's length), "
        f"k = {f4['k']:g} N/m, c = {f4['c']:g} N s/m (the original's cloth scene), gravity "
        "on the nodes. Mean tip sag over the last 0.1 s:",
        "",
        "| run | Spring Joint [m] | Configurable Joint [m] |",
        "|---|---|---|",
        *(
            f"| {run['label']} | {_sag(run['spring']['final'])} | "
            f"{_sag(run['configurable']['final'])} |"
            for run in f4["runs"]
        ),
        "",
    ]
    from springmesh.engines import ENGINES, report_note

    for engine in dict.fromkeys(run["engine"] for run in f4["runs"]):  # each engine once
        # a stored result may name an engine this version no longer has: no note for it
        if engine in ENGINES and (note := report_note(engine, "fig4")):
            md += [note, ""]
    md += [f"![tip sag]({plot})", ""]
    return _lines(*md)


def _sag(value: float) -> str:
    return f"{value:.2f}" if math.isfinite(value) else "blew up"


def _value(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _run_label(result: dict[str, Any]) -> str:
    from springmesh.reproduce.experiments import engine_label

    return engine_label(result["engine"], result.get("options") or {})


def fig3_penetration(p: dict[str, Any]) -> str:
    """Fig. 3 / section 2.3: penetration with colliders on every layer or the top only."""
    return _lines(
        "## Fig. 3 / section 2.3: a cube pressed into a multilayer pad",
        "",
        f"{p['layers']} layers of {p['cells']}x{p['cells']} cells, bottom layer frozen, "
        f"{p['mass']:g} kg cube of edge 1 m, Configurable Joints; {_run_label(p)}.",
        "",
        "| colliders | penetration [m] | outcome |",
        "|---|---|---|",
        f"| every layer | {_value(p['all']['penetration'], 3)} | {p['all']['reason']} |",
        f"| top layer only | {_value(p['top']['penetration'], 3)} | {p['top']['reason']} |",
        "",
    )


def fig3_shear(s: dict[str, Any]) -> str:
    """Fig. 3a: shear of a pad with vertical links only or with 4 diagonals too."""
    return _lines(
        "## Fig. 3a: shear of a multilayer pad",
        "",
        f"{s['layers']} layers of {s['cells']}x{s['cells']} cells, bottom frozen, axial "
        f"springs, {s['force_per_node']:g} N sideways on every top-layer node; "
        f"{_run_label(s)}.",
        "",
        "| inter-layer links | mean top-layer shear [m] | outcome |",
        "|---|---|---|",
        f"| vertical only | {_value(s['vertical']['shear'], 4)} | {s['vertical']['reason']} |",
        f"| vertical + 4 diagonals | {_value(s['vertical+4']['shear'], 4)} | "
        f"{s['vertical+4']['reason']} |",
        "",
    )


def figures(names: Sequence[str], skip: Sequence[str] = ()) -> str:
    """The plots section: every PNG not shown elsewhere."""
    return _lines("## Plots", "", *(f"![{f}]({f})" for f in names if f not in skip), "")


# --- several engine variants in one run ------------------------------------------------
Variant = tuple[str, dict[str, Any], Sequence[dict[str, Any]], dict[str, Any]]


def variant_names(variants: Sequence[Variant]) -> list[str]:
    """Each variant's name in a table: the engine alone where that is enough."""
    from springmesh.reproduce.experiments import engine_label

    engines = [e for e, *_ in variants]
    defaults = {e: _default_options(e) for e in engines}
    out = []
    for e, opts, *_ in variants:
        changed = {k: v for k, v in opts.items() if defaults[e].get(k) != v}
        out.append(e if engines.count(e) == 1 or not changed else engine_label(e, changed))
    return out


def _default_options(engine: str) -> dict[str, Any]:
    from springmesh.engines import make_options

    return make_options(engine).to_dict()


def engines_overview(variants: Sequence[Variant], wall_time: float | None = None) -> str:
    """What each engine variant shows, per joint set-up: settled, lost loads, and the median
    error against the oracle; then what it means, in words drawn from the numbers."""
    if not variants:
        return ""
    names = variant_names(variants)
    out = [
        "## What each engine shows",
        "",
        "The same cases on every engine variant of this run, against the paper and the",
        "static-equilibrium oracle (which every engine's force law is; `springmesh.links`).",
        "Each cell: settled / cases, loads lost (fell through the mesh), and the median error",
        "against the oracle over the settled cases.",
        "",
        "| engine | " + " | ".join(LABEL[j] for j in JOINTS) + " |",
        "|---" * (1 + len(JOINTS)) + "|",
    ]
    findings = []
    for name, (_, _, rows, _) in zip(names, variants, strict=True):
        cells = []
        for joint in JOINTS:
            sel = [r for r in rows if r["joint"] == joint and r.get("scale", 1.0) == 1.0]
            if not sel:
                cells.append("–")
                continue
            settled = sum(bool(r["settled"]) for r in sel)
            fell = sum(lost(r) for r in sel)
            errs = [r["oracle_rel_err"] for r in sel if r.get("oracle_rel_err") is not None]
            med = f", {100 * float(np.median(errs)):+.2f} %" if errs else ""
            cells.append(f"{settled}/{len(sel)}, {fell} lost{med}")
            if joint == "cj" and errs:
                findings.append(
                    f"- **{name}** on the CJ: D_mean {100 * float(np.median(errs)):+.2f} % "
                    f"from the guided oracle (median of {len(errs)} settled cases)."
                )
            if joint == "sj-unity":
                if fell:
                    findings.append(
                        f"- **{name}** lost the load in {fell} of {len(sel)} SJ-bed cases, "
                        f"and settled {settled}."
                    )
                elif errs:
                    findings.append(
                        f"- **{name}** held every SJ-bed load; its D_mean is "
                        f"{100 * float(np.median(errs)):+.2f} % from the oracle (median of "
                        f"{len(errs)} settled cases)."
                    )
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += [
        "",
        *findings,
        "",
        "Why PhysX's own construction loses the SJ bed's load: Unity's Spring Joint is a",
        "distance joint with off-centre anchors on nodes whose rotation is locked, which PGS",
        "mis-handles under the cube. The same springs as D6 linear drives",
        "(`spring_joint=d6`) are held under the `accurate` profile. PhysX's iterative solver",
        "still does not deliver stiff links exactly, and the D6 drives have no dead band, so",
        "that D_mean is not the oracle's (docs/engine.md). msd solves the same force laws",
        "implicitly and is exact at rest",
        "(docs/msd.md).",
        *CJ_ORACLE_NOTE,
        "",
    ]
    if wall_time is not None:
        out += [f"This run took {wall_time:.0f} s of wall time, every variant included.", ""]
    return _lines(*out)


def table2_engines(variants: Sequence[Variant], joint: str = "sj-unity") -> str:
    """Table 2 (Table 4 for the CJ): D_mean with a column per engine variant, beside the
    paper's and the oracle's; percentages against the oracle."""
    if not variants:
        return ""
    names = variant_names(variants)
    idxs = [index(rows) for _, _, rows, _ in variants]
    cj = joint == "cj"
    ref_table = paper.TABLE4_D_MEAN if cj else paper.TABLE2_D_MEAN
    number = "4" if cj else "2"
    head = "| cells | cube | paper | oracle | " + " | ".join(names) + " |"
    out = [
        f"## Table {number} across engines: {LABEL[joint]}, 10 kg cube — D_mean [m]",
        "",
        "n/s: not settled in 60 s; lost: the load fell through the mesh.",
        "",
        head,
        "|---" * (4 + len(names)) + "|",
    ]
    for c in paper.RESOLUTIONS:
        for i, e in enumerate(paper.CUBE_EDGES):
            rows = [idx.get((joint, c, 10.0, e)) for idx in idxs]
            if not any(rows):
                continue
            oracle = next((r.get("oracle_d_mean") for r in rows if r), None)
            cells = []
            for r in rows:
                if r is None:
                    cells.append("–")
                elif lost(r):
                    cells.append("lost")
                elif r.get("d_mean") is None:
                    cells.append("n/s")
                else:
                    cells.append(f"{r['d_mean']:.3f}{_rel(r['d_mean'], oracle)}")
            fixed = f"| {c}x{c} | {e:g} m | {ref_table[c][i]:.3f} | {_fmt(oracle)} | "
            out.append(fixed + " | ".join(cells) + " |")
    out += ["", "The percentages are against the oracle.", *(CJ_ORACLE_NOTE if cj else ()), ""]
    return _lines(*out)


def load_engines(variants: Sequence[Variant], joint: str) -> str:
    """Table 3 (Table 5 for the CJ) across engines: the mean K_eq per cube mass (cases of
    at least 10 cells) for each variant, beside the paper's and the oracle's."""
    if not variants:
        return ""
    names = variant_names(variants)
    idxs = [index(rows) for _, _, rows, _ in variants]
    table = paper.TABLE5 if joint == "cj" else paper.TABLE3
    number = "5" if joint == "cj" else "3"
    out = [
        f"## Table {number} across engines: load dependence, {LABEL[joint]} — mean K_eq [N/m]",
        "",
        "| load [kg] | paper | oracle | " + " | ".join(names) + " |",
        "|---" * (3 + len(names)) + "|",
    ]
    for m in paper.CUBE_MASSES:
        means = [mean_or_none(r.get("k_eq") for r in at_load(idx, joint, m)) for idx in idxs]
        line = f"| {m:g} | {table[m][2]:.1f} | "
        oracle = next(
            (o for idx in idxs
             if (o := mean_or_none(r.get("oracle_k_eq") for r in at_load(idx, joint, m)))
             is not None),
            None,
        )  # fmt: skip
        line += f"{_fmt(oracle, 1)} | "
        out.append(line + " | ".join(_fmt(k, 1) for k in means) + " |")
    out += ["", "Means over each variant's settled cases of at least 10 cells in this run.", ""]
    return _lines(*out)
