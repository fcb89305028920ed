"""Loading a ``manduca.rewards/1`` file: every bad file is one ``UsageError`` line (exit 2
from the CLI), found before any work that grows with the file's claims."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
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


@given(key=st.sampled_from(["mechanisms", "behaviours", "states", "Tx", "std", "n",
                            "duration_s", "units", "meta", "format"]),
       value=json_values)
def test_any_value_of_any_key_is_accepted_or_one_line(key: str, value: Any) -> None:
    d = with_(**{key: value})
    try:
        from_dict(json.loads(json.dumps(d)))
    except UsageError as e:
        assert "\n" not in e.message and len(e.message) < 300 and e.exit_code == 2


@given(value=json_values)
def test_any_matrix_entry_is_accepted_or_one_line(value: Any) -> None:
    try:
        from_dict(json.loads(json.dumps(entry("Ttheta", 2, 1, value))))
    except UsageError as e:
        assert "\n" not in e.message and len(e.message) < 300 and e.exit_code == 2
