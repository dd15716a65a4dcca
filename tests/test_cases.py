"""The one case framework (springmesh.cases): the key, the reuse rule, and the one runner."""

import json

import pytest

from springmesh import cases


def _double(inputs):
    if inputs["x"] < 0:
        raise ValueError("negative")
    return {"y": 2 * inputs["x"]}


def test_a_case_key_hashes_its_kind_version_and_inputs_however_ordered():
    a = cases.Case("sweep", {"x": 1, "y": {"b": 2, "a": 1}}, 1)
    b = cases.Case("sweep", {"y": {"a": 1, "b": 2}, "x": 1}, 1)
    assert a.key == b.key and a.file == a.key
    assert cases.Case("validate", a.inputs, 1).key != a.key
    assert cases.Case("sweep", a.inputs, 2).key != a.key
    assert cases.Case("sweep", {**a.inputs, "x": 2}, 1).key != a.key
    assert cases.Case("sweep", a.inputs, 1, name="readable").file == "readable"


def test_a_record_is_reused_only_with_the_same_kind_version_and_inputs(tmp_path):
    store = cases.Store(tmp_path).prepare()
    case = cases.Case("reproduce", {"cells": 5, "options": {"k": 1.0}}, 3, name="c5")
    assert store.get(case) is None
    store.put(case, {"d_mean": 0.4})
    assert store.get(case) == {"d_mean": 0.4}
    for other in (
        cases.Case("sweep", case.inputs, 3, name="c5"),
        cases.Case("reproduce", case.inputs, 2, name="c5"),
        cases.Case("reproduce", {"cells": 5, "options": {"k": 2.0}}, 3, name="c5"),
    ):
        assert store.get(other) is None
    # a half-written record (a killed driver) is no record; a stray temporary file is litter
    (store.path / "c5.json").write_text('{"kind": "repro')
    (store.path / ".c5.json.tmp").write_text("x")
    assert store.get(case) is None and list(store.records()) == []
    store.prepare()
    assert not list(store.path.glob(".*.tmp"))


def test_run_reuses_what_is_stored_and_stores_what_it_runs(tmp_path):
    store = cases.Store(tmp_path).prepare()
    todo = [cases.Case("test", {"x": x}, 1) for x in (1, 2, 3)]
    store.put(todo[0], {"y": 99})  # stored: reused, not run
    seen = []
    out = cases.run(todo, _double, store, workers=1,
                    on_done=lambda c, r, reused: seen.append((c.inputs["x"], reused)))  # fmt: skip
    assert [out[c.key] for c in todo] == [{"y": 99}, {"y": 4}, {"y": 6}]
    assert sorted(seen) == [(1, True), (2, False), (3, False)]
    assert store.get(todo[2]) == {"y": 6}
    record = json.loads((store.path / f"{todo[2].key}.json").read_text())
    assert record == {"kind": "test", "version": 1, "inputs": {"x": 3}, "key": todo[2].key,
                      "result": {"y": 6}}  # fmt: skip


def test_run_stores_a_failure_only_where_asked(tmp_path):
    store = cases.Store(tmp_path).prepare()
    bad = [cases.Case("test", {"x": -1}, 1)]
    with pytest.raises(RuntimeError, match="negative"):
        cases.run(bad, _double, store, workers=1)
    out = cases.run(bad, _double, store, workers=1, on_error=lambda c, why: {"failed": why})
    assert "negative" in out[bad[0].key]["failed"] and store.get(bad[0]) is None
    cases.run(bad, _double, store, workers=1, on_error=lambda c, why: {"failed": why},
              keep_errors=True)  # fmt: skip
    assert "negative" in store.get(bad[0])["failed"]
    # keep() False: not stored (a sweep's lost worker)
    fresh = [cases.Case("test", {"x": 5}, 1)]
    cases.run(fresh, _double, store, workers=1, keep=lambda r: False)
    assert store.get(fresh[0]) is None
