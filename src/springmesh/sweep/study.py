"""A study: a base scene, the parameters to vary, what to measure and when to stop; read from
a small TOML file (docs/sweeps.md), checked whole before anything runs, expanded into cases.

A case is a plain JSON-able dict (its ``inputs``) with every default spelled out, so that its
hash names the same computation however the study was written.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import itertools
import json
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from springmesh import cases
from springmesh.errors import ParameterError, SpringmeshError, check_choice, check_int
from springmesh.sweep.case import named as _named

CASE_FORMAT = 1  # bump when a case's meaning changes: stored records stop matching
MAX_CASES = 1_000_000
SECTIONS = ("study", "topology", "material", "load", "engine", "stop", "vary")
# Distributions that are sampled (``samples`` draws) rather than enumerated.
RANDOM_SPECS = ("uniform", "loguniform", "choice")
GRID_SPECS = ("values", "range", "logrange")


# The version of a study case's inputs and records: a record of another is not reused.
STUDY_VERSION = 2  # 2: records kept by springmesh.cases


@dataclasses.dataclass(frozen=True)
class Case:
    """One computation of a study: ``inputs`` (JSON values) and the varied values."""

    index: int
    inputs: dict[str, Any]
    varied: dict[str, Any]  # dotted key -> value, for the result row

    def stored(self) -> cases.Case:
        """The case as the store keeps it (``cases/<key>.json``)."""
        return cases.Case("sweep", self.inputs, STUDY_VERSION)

    @property
    def id(self) -> str:
        return self.stored().key


@dataclasses.dataclass(frozen=True)
class Study:
    name: str
    base: dict[str, Any]  # topology, material, load, engine, stop: the resolved base scene
    measure: tuple[str, ...]
    vary: dict[str, dict[str, Any]]  # dotted key -> its spec, normalised
    samples: int
    seed: int
    source: str = ""  # the TOML text, kept beside the results

    @property
    def varied_keys(self) -> tuple[str, ...]:
        return tuple(self.vary)

    def n_cases(self) -> int:
        n = 1
        for spec in self.vary.values():
            if "values" in spec:
                n *= len(spec["values"])
        return n * (self.samples if self.random_keys else 1)

    @property
    def random_keys(self) -> tuple[str, ...]:
        return tuple(k for k, s in self.vary.items() if s["kind"] in RANDOM_SPECS)

    def cases(self) -> list[Case]:
        """Every case: the product of the enumerated parameters, times ``samples`` draws of
        the random ones (drawn from ``seed`` in a fixed order, so reruns get the same)."""
        return list(self._cases)

    @functools.cached_property
    def _cases(self) -> tuple[Case, ...]:
        # Expanded once: checking the study and running it both walk every case.
        grid_keys = [k for k in self.vary if k not in self.random_keys]
        grids = [self.vary[k]["values"] for k in grid_keys]
        draws = _draw(self, self.random_keys)
        out = []
        for combo in itertools.product(*grids):
            for sample in draws:
                varied = dict(zip(grid_keys, combo, strict=True)) | sample
                try:
                    inputs = resolve_inputs(self, varied)
                except ParameterError as e:
                    raise annotated(e, varied) from None
                out.append(Case(len(out), inputs, varied))
        return tuple(out)


def _draw(study: Study, keys: Sequence[str]) -> list[dict[str, Any]]:
    if not keys:
        return [{}]
    rng = np.random.default_rng(study.seed)
    columns = {}
    for k in keys:
        spec = study.vary[k]
        if spec["kind"] == "uniform":
            lo, hi = spec["bounds"]
            columns[k] = rng.uniform(lo, hi, study.samples).tolist()
        elif spec["kind"] == "loguniform":
            lo, hi = spec["bounds"]
            columns[k] = np.exp(rng.uniform(math.log(lo), math.log(hi), study.samples)).tolist()
        else:
            picks = rng.integers(0, len(spec["values"]), study.samples)
            columns[k] = [spec["values"][i] for i in picks]
    return [{k: columns[k][i] for k in keys} for i in range(study.samples)]


# -- reading and checking ---------------------------------------------------------------


def load(path: str | os.PathLike) -> Study:
    """Read and check a study file; a ParameterError names the key that is wrong."""
    from springmesh.io import read_text

    p = Path(path)
    text = read_text(p, "study", "UTF-8 TOML")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError("study", str(p), f"is not valid TOML: {e}") from None
    return parse(data, source=text)


def parse(data: Mapping[str, Any], source: str = "") -> Study:
    """A study from its TOML tables (a dict), checked: every case is validated, and the
    topologies built, before the study is returned."""
    if not isinstance(data, Mapping):
        raise ParameterError("study", type(data).__name__, "must be a table")
    for key in data:
        if key not in SECTIONS:
            raise ParameterError(key, "...", "is not a section (sections: " + ", ".join(SECTIONS))
    head = _table(data, "study")
    _known(head, "study", ("name", "measure", "samples", "seed"))
    from springmesh.sweep.case import MEASUREMENTS

    measure = head.get("measure", ["d_mean", "k_eq"])
    if isinstance(measure, str) or not isinstance(measure, list) or not measure:
        raise ParameterError("study.measure", measure, "must be a list of measurement names")
    for m in measure:
        if not isinstance(m, str) or m not in MEASUREMENTS:
            raise ParameterError(
                "study.measure", m, "is not a measurement (" + ", ".join(MEASUREMENTS) + ")"
            )
    name = head.get("name", "study")
    if not isinstance(name, str):
        raise ParameterError("study.name", name, "must be text")
    base = {
        "topology": _table(data, "topology") or {"kind": "grid", "cells": [10, 10]},
        "material": _table(data, "material"),
        "load": _table(data, "load"),
        "engine": _table(data, "engine"),
        "stop": _table(data, "stop"),
    }
    vary = {k: _spec(k, v) for k, v in _flatten(_table(data, "vary")).items()}
    random_keys = [k for k, s in vary.items() if s["kind"] in RANDOM_SPECS]
    if "samples" in head:
        samples = _int("study.samples", head["samples"], 1)
        if not random_keys:
            raise ParameterError(
                "study.samples", samples, "needs a random parameter in [vary] (uniform, ...)"
            )
    elif random_keys:
        raise ParameterError(
            f"vary.{random_keys[0]}", "random", "needs study.samples: how many draws"
        )
    else:
        samples = 1
    seed = _int("study.seed", head.get("seed", 0), 0)
    study = Study(name, base, tuple(measure), vary, samples, seed, source)
    n = study.n_cases()
    if n > MAX_CASES:
        raise ParameterError("vary", f"{n:,} cases", f"must make at most {MAX_CASES:,} cases")
    check(study)
    return study


def _table(data: Mapping[str, Any], key: str) -> dict[str, Any]:
    v = data.get(key, {})
    if not isinstance(v, Mapping):
        raise ParameterError(key, v, "must be a table [" + key + "]")
    return dict(v)


def _known(table: Mapping[str, Any], section: str, keys: Sequence[str]) -> None:
    for k in table:
        if k not in keys:
            raise ParameterError(
                f"{section}.{k}", table[k], "is not a key here (keys: " + ", ".join(keys) + ")"
            )


def _int(name: str, value: Any, minimum: int) -> int:
    return check_int(name, value, minimum)


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``[vary]`` written with dotted keys (nested tables) or quoted ones, to dotted keys. A
    table holding a spec key (range, uniform, ...) is a leaf."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and not set(v) & {*GRID_SPECS, *RANDOM_SPECS}:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _numbers(key: str, v: Any, n: int | None = None) -> list[float]:
    ok = isinstance(v, list) and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v
    )
    if not ok or (n is not None and len(v) != n):
        what = f"{n} finite numbers" if n else "finite numbers"
        raise ParameterError(key, v, f"must be a list of {what}")
    return [float(x) for x in v]


def _spec(key: str, v: Any) -> dict[str, Any]:
    """One varied parameter, normalised to {kind, values} or {kind, bounds}."""
    name = f"vary.{key}"
    section, _, param = key.partition(".")
    if section not in ("topology", "material", "load", "engine", "stop") or not param:
        raise ParameterError(
            name, v, "must be SECTION.KEY with SECTION topology, material, load, engine or stop"
        )
    if isinstance(v, list):
        v = {"values": v}
    elif not isinstance(v, Mapping):
        v = {"values": [v]}
    kinds = [k for k in (*GRID_SPECS, *RANDOM_SPECS) if k in v]
    if len(kinds) != 1:
        raise ParameterError(
            name, v, "must be a list, or a table of one of " + ", ".join(GRID_SPECS + RANDOM_SPECS)
        )
    kind = kinds[0]
    extra = set(v) - {kind, "num"}
    if extra or ("num" in v) != (kind in ("range", "logrange")):
        raise ParameterError(name, v, f"{kind} takes " + ("[lo, hi] and num" if kind in (
            "range", "logrange") else "its list only"))  # fmt: skip
    if kind in ("values", "choice"):
        values = v[kind]
        if not isinstance(values, list) or not values:
            raise ParameterError(name, values, "must be a non-empty list")
        return {"kind": kind, "values": list(values)}
    lo, hi = _numbers(name, v[kind], 2)
    if kind in ("logrange", "loguniform") and not (lo > 0 and hi > 0):
        raise ParameterError(name, v[kind], f"{kind} needs bounds > 0")
    if kind in ("uniform", "loguniform"):
        if not lo < hi:
            raise ParameterError(name, v[kind], "must be [lo, hi] with lo < hi")
        return {"kind": kind, "bounds": [lo, hi]}
    num = _int(f"{name}.num", v["num"], 1)
    if num > MAX_CASES:
        raise ParameterError(f"{name}.num", num, f"must be at most {MAX_CASES:,}")
    values = np.linspace(lo, hi, num) if kind == "range" else np.geomspace(lo, hi, num)
    return {"kind": kind, "values": [float(x) for x in values]}


# -- a case's inputs --------------------------------------------------------------------


def resolve_inputs(study: Study, varied: Mapping[str, Any]) -> dict[str, Any]:
    """The base scene with ``varied`` set, every default spelled out (JSON values)."""
    from springmesh.engines import DEFAULT_ENGINE, ENGINES, check_option_names, make_options

    sections = {s: dict(v) for s, v in study.base.items()}
    sections["engine"].setdefault("name", DEFAULT_ENGINE)
    options = sections["engine"].get("options", {})
    if not isinstance(options, Mapping):
        raise ParameterError("engine.options", options, "must be a table [engine.options]")
    sections["engine"]["options"] = dict(options)
    for key, value in varied.items():
        section, _, param = key.partition(".")
        if section == "engine" and param != "name":
            sections["engine"]["options"][param] = value
        else:
            sections[section][param] = value
    engine = sections["engine"]
    _known(engine, "engine", ("name", "options"))
    if not isinstance(engine["name"], str):
        raise ParameterError("engine.name", engine["name"], "must be one of " + ", ".join(ENGINES))
    check_choice("engine.name", engine["name"], ENGINES)
    check_option_names(engine["name"], engine["options"], "engine.options")
    opts = _named("engine.options", lambda: make_options(engine["name"], engine["options"]))
    from springmesh.material import Material

    mat = _named("material", lambda: Material().replace(**sections["material"]))
    inputs = {
        "format": CASE_FORMAT,
        "topology": _topology(sections["topology"]),
        "material": mat.to_dict(),
        "load": _load(sections["load"]),
        "engine": {"name": engine["name"], "options": opts.to_dict()},
        "stop": _stop(sections["stop"]),
        "measure": list(study.measure),
    }
    bad = _not_plain(inputs)
    if bad is not None:  # what the case's hash and record are made of: finite JSON values
        key, value = bad
        raise ParameterError(key, value, "must be a finite number, text, a list or a table")
    return inputs


def _not_plain(value: Any, key: str = "") -> tuple[str, Any] | None:
    """The first (dotted key, value) in ``value`` that JSON cannot hold exactly: a
    non-finite number, or something that is not a number, text, list or table."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            found = _not_plain(v, f"{key}.{k}" if key else str(k))
            if found:
                return found
        return None
    if isinstance(value, (list, tuple)):
        for v in value:
            found = _not_plain(v, key)
            if found:
                return found
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return key, value
    if value is None or isinstance(value, (str, int, float, bool)):
        return None
    return key, value


def _topology(table: Mapping[str, Any]) -> dict[str, Any]:
    """The topology's parameters with its builder's defaults filled in."""
    from springmesh.topology.lattice import BUILDERS

    kind = table.get("kind", "grid")
    taken = builder_params(kind)
    for key in table:
        if key not in taken:
            raise ParameterError(
                f"topology.{key}", table[key], f"is not a parameter of a {kind} ("
                + ", ".join(taken[1:]) + ")",
            )  # fmt: skip
    defaults = {n: p.default for n, p in inspect.signature(BUILDERS[kind]).parameters.items()}
    return {"kind": kind, **defaults, **{k: v for k, v in table.items() if k != "kind"}}


def _load(table: Mapping[str, Any]) -> dict[str, Any]:
    from springmesh.errors import check_positive

    _known(table, "load", ("mass", "edge"))
    mass = _named("load", lambda: check_positive("mass", table.get("mass", 0.0), allow_zero=True))
    edge = _named("load", lambda: check_positive("edge", table.get("edge", 1.0)))
    return {"mass": mass, "edge": edge}


def _stop(table: Mapping[str, Any]) -> dict[str, Any]:
    from springmesh.rest import RestCriterion

    keys = [f.name for f in dataclasses.fields(RestCriterion)]
    _known(table, "stop", keys)
    crit = _named("stop", lambda: RestCriterion(**table))
    return dataclasses.asdict(crit)


def check(study: Study) -> None:
    """Validate every case without running it: material, load, stop rule and engine options
    are made for each; each distinct topology is built once (its size is capped anyway)."""
    from springmesh.sweep.case import build_scene, build_topology

    topologies: dict[str, Any] = {}
    for case in study.cases():
        key = json.dumps(case.inputs["topology"], sort_keys=True, default=str)
        try:
            if key not in topologies:
                topologies[key] = build_topology(case.inputs["topology"])
            build_scene(case.inputs, topologies[key])
        except ParameterError as e:
            raise annotated(e, case.varied) from None
        except (SpringmeshError, TypeError) as e:
            raise annotated(ParameterError("study", "...", str(e)), case.varied) from None


def annotated(e: ParameterError, varied: Mapping[str, Any]) -> ParameterError:
    """``e`` with the varied values of its section that made the bad case, if any."""
    section = e.name.split(".")[0]
    where = "".join(f" (vary.{k} = {v!r})" for k, v in varied.items() if k.split(".")[0] == section)
    return ParameterError(e.name, e.value, e.allowed + where)


def builder_params(kind: str) -> tuple[str, ...]:
    from springmesh.topology.lattice import BUILDERS

    if not isinstance(kind, str) or kind not in BUILDERS:
        raise ParameterError("topology.kind", kind, "must be one of " + ", ".join(BUILDERS))
    return ("kind", *inspect.signature(BUILDERS[kind]).parameters)
