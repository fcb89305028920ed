"""Loading a ``manduca.rewards/1`` file: every bad file is one ``UsageError`` line (exit 2
from the CLI), found before any work that grows with the file's claims."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from host.errors import UsageError
from host.rewards import MAX_MECHANISMS, MAX_STATES, from_dict, load
from host.synthetic import paper_rewards
from tests.clihelp import assert_one_error, run


def good() -> dict[str, Any]:
    return paper_rewards("i-shape").to_dict()


def with_(**changes: Any) -> dict[str, Any]:
    d = good()
    d.update(changes)
    return d


def entry(axis: str, i: int, j: int, value: Any) -> dict[str, Any]:
    d = good()
    d[axis][i][j] = value
    return d


@pytest.mark.timeout(30)  # P^M was computed before M was bounded: 19 s, or no end at all
@pytest.mark.parametrize("doc, words", [
    (entry("Tx", 1, 2, 10**400), ("Tx[1][2]", "not a finite number", "401 characters")),
    (entry("Ty", 0, 3, -(10**309)), ("Ty[0][3]", "not a finite number")),
    (entry("Tx", 0, 1, "x" * 5000), ("Tx[0][1]", "not a number", "5002 characters")),
    (with_(mechanisms=10**9), ("mechanisms is 1000000000", f"1..{MAX_MECHANISMS}",
                               f"{MAX_STATES} states")),
    (with_(mechanisms=10**12), ("mechanisms is 1000000000000", f"1..{MAX_MECHANISMS}")),
    (with_(mechanisms=10**4000), ("mechanisms is 1000", "characters", f"1..{MAX_MECHANISMS}")),
    (with_(mechanisms=8, behaviours=3), ("3^8 = 6561 states", f"({MAX_STATES})")),
    (with_(behaviours=10**9), ("behaviours is 1000000000", "2..10")),
    (with_(units={"x": 5}), ("units.x is 5",)),
    (with_(units={"x": "mm", "theta": None}), ("units.theta is None",)),
    (with_(units={"z": "mm"}), ("units.z",)),
    (with_(format="v" * 1000), ("format is 'vvv", "characters")),
])
def test_bad_values_are_one_short_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       doc: dict[str, Any], words: tuple[str, ...]) -> None:
    f = tmp_path / "r.json"
    f.write_text(json.dumps(doc))
    with pytest.raises(UsageError) as e:
        load(f)
    assert e.value.exit_code == 2 and len(e.value.message) < len(str(f)) + 160
    code, out, err = run(capsys, "optimize", str(f))
    assert code == 2 and out == ""
    assert_one_error(err, *words)


@pytest.mark.parametrize("data, words", [
    (b"\xff\xfe garbage\n", ("not a UTF-8 JSON rewards file", "byte 0")),
    ('{"format": "manduca.rewards/1", "meta": {"note": "caf\u00e9"}}'.encode("latin-1"),
     ("not a UTF-8 JSON rewards file",)),
    (b"[" * 100_000, ("not valid JSON", "nested too deeply")),
])
def test_undecodable_files(tmp_path: Path, capsys: pytest.CaptureFixture[str], data: bytes,
                           words: tuple[str, ...]) -> None:
    f = tmp_path / "r.json"
    f.write_bytes(data)
    code, out, err = run(capsys, "optimize", str(f))
    assert code == 2 and out == ""
    assert_one_error(err, *words)


def test_the_state_limit_is_checked_before_the_matrices() -> None:
    """M = 12, P = 2 is K = 4096, the most this tool takes: the limits let it through."""
    with pytest.raises(UsageError, match=f"Tx must be a {MAX_STATES}x{MAX_STATES} matrix"):
        from_dict({"format": "manduca.rewards/1", "mechanisms": MAX_MECHANISMS,
                   "behaviours": 2, "Tx": []})


def test_what_is_accepted_as_written() -> None:
    """DESIGN.md leaves the diagonal (standing still) open and the solvers ignore it; a
    transition never tried has n = 0; units name x, y and theta in any words."""
    d = good()
    for a in ("Tx", "Ty", "Ttheta"):
        for i in range(4):
            d[a][i][i] = 5.0
    d["n"] = [[0] * 4 for _ in range(4)]
    d["units"] = {"x": "cm", "theta": "rad"}
    r = from_dict(d)
    assert r.T["Tx"][1][1] == 5.0 and r.n is not None and not r.n.any()
    assert r.units == {"x": "cm", "theta": "rad"}


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
    | st.text(max_size=60),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                max_size=4),
    max_leaves=12)


def _is_number(x: Any, nonneg: bool = False) -> bool:
    """A JSON number that is a finite float (an integer beyond 1.8e308 is not)."""
    if not isinstance(x, int | float) or isinstance(x, bool):
        return False
    return abs(x) <= sys.float_info.max and math.isfinite(x) and (x >= 0 or not nonneg)


def _is_matrix(v: Any, nonneg: bool = False, whole: bool = False) -> bool:
    return (isinstance(v, list) and len(v) == 4
            and all(isinstance(row, list) and len(row) == 4
                    and all(_is_number(x, nonneg) and (not whole or x == round(x)) for x in row)
                    for row in v))


def _valid(key: str, value: Any) -> bool:
    """Whether the i-shape file with `key` set to `value` is a good file (DESIGN.md's format,
    written out independently of host.rewards)."""
    if key in ("mechanisms", "behaviours"):
        return isinstance(value, int) and not isinstance(value, bool) and value == 2
    if key == "states":
        return isinstance(value, list) and [str(s) for s in value] == ["00", "01", "10", "11"]
    if key == "Tx":
        return _is_matrix(value)
    if key == "std":
        return value is None or (isinstance(value, dict)
                                 and all(_is_matrix(value.get(a), nonneg=True)
                                         for a in ("Tx", "Ty", "Ttheta")))
    if key in ("n", "duration_s"):
        return value is None or _is_matrix(value, nonneg=True, whole=key == "n")
    if key == "units":  # empty: the default units
        return not value or (isinstance(value, dict) and all(
            k in ("x", "y", "theta") and isinstance(u, str) for k, u in value.items()))
    if key == "meta":
        return not value or isinstance(value, dict)
    assert key == "format"
    return value == "manduca.rewards/1"


KEYS = ["mechanisms", "behaviours", "states", "Tx", "std", "n", "duration_s", "units", "meta",
        "format"]


@given(key=st.sampled_from(KEYS), value=json_values)
@example(key="mechanisms", value=2).via("accepted")
@example(key="units", value={"x": "cm"}).via("accepted")
@example(key="meta", value={"note": [1, None]}).via("accepted")
@example(key="std", value=None).via("accepted")
@example(key="n", value=[[1, 2, 3, 4]] * 4).via("accepted")
@example(key="n", value=[[1, 2.5, 3, 4]] * 4).via("refused: not whole")
@example(key="units", value={"x": 5}).via("refused")
def test_any_value_of_any_key_is_accepted_or_one_line(key: str, value: Any) -> None:
    """A good file loads, and what it says is what was loaded; a bad one is one short line."""
    d = json.loads(json.dumps(with_(**{key: value})))
    if _valid(key, value):
        r = from_dict(d)
        again = r.to_dict()
        assert from_dict(again).to_dict() == again
        if key == "Tx":
            assert np.array_equal(r.T["Tx"], np.array(value, dtype=float))
        if key == "units" and value:
            assert r.units == value
    else:
        with pytest.raises(UsageError) as e:
            from_dict(d)
        assert "\n" not in e.value.message and len(e.value.message) < 300
        assert e.value.exit_code == 2


@given(value=json_values)
@example(value=-2.5).via("accepted")
@example(value=10**400).via("refused: beyond the float range")
def test_any_matrix_entry_is_accepted_or_one_line(value: Any) -> None:
    d = json.loads(json.dumps(entry("Ttheta", 2, 1, value)))
    if _is_number(value):
        assert from_dict(d).T["Ttheta"][2, 1] == value
    else:
        with pytest.raises(UsageError) as e:
            from_dict(d)
        assert "Ttheta[2][1]" in e.value.message and "\n" not in e.value.message
        assert len(e.value.message) < 300 and e.value.exit_code == 2
