"""The parameter registry, `--set NAME=VALUE` / `--spread`, and presets given as files."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil_sim import params, presets
from hil_sim.capi import SimLib, SimParams
from host.errors import UsageError
from tests.clihelp import assert_one_error, run

FIELDS = {name for name, _ in SimParams._fields_}


def test_every_registry_entry_is_a_physical_field_with_a_range(real_lib: str) -> None:
    struct = SimLib.load().default_params()
    names = [p.name for p in params.REGISTRY]
    assert len(names) == len(set(names))
    for p in params.available():
        assert p.field in FIELDS and p.lo < p.hi and p.source
        assert p.field not in ("mech_type", "preferred_dir", "surface", "apply_factory_defaults")
    # the library's defaults (the table robot) lie inside every range
    for p in params.available():
        if p.field not in presets.SURFACE_KEYS:
            assert p.lo <= p.get({}, struct) <= p.hi, p.name
    table = presets.resolve("midline-s", "table").params
    for name in ("mu_soft", "mu_hard", "mu_roller_free", "mu_roller_locked", "mu_var"):
        assert params.get(name).lo <= params.get(name).get(table, struct) <= params.get(name).hi


def test_names_address_array_entries(real_lib: str) -> None:
    base = presets.resolve("i-shape", "table").params
    out = params.apply_values(base, {"mu_hard": 0.3, "psi_star_deg.2": 30.0})
    assert out["mu"] == [base["mu"][0], 0.3, *base["mu"][2:]]
    assert out["psi_star_deg"][1] == 30.0 and out["psi_star_deg"][0] != 30.0
    both = params.apply_values(base, {"psi_star_deg": 25.0})
    assert both["psi_star_deg"] == [25.0, 25.0]
    assert base["mu"][1] == 0.28  # the preset itself is not changed


def test_sets_are_the_last_layer_and_checked(real_lib: str) -> None:
    r = presets.resolve("i-shape", "carpet", 12.0, {"d_mm": 50.0},
                        sets={"mu_soft": 0.5, "d_mm": 40.0, "supply_v": 13.0})
    assert r.params["mu"][0] == 0.5 and r.params["mu"][1] == 0.55  # over the carpet's mu
    assert r.params["d_mm"] == 40.0 and r.voltage == 13.0 and r.params["supply_v"] == 13.0
    with pytest.raises(UsageError, match="out of range"):
        presets.resolve("i-shape", "table", sets={"mu_soft": 3.0})


def test_a_preset_file_works_where_a_name_does(real_lib: str, tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('kind = "robot"\nsummary = "test"\n[params]\nd_mm = 12.0\n'
                 "[surface_params.table]\nmu = [0.5, 0.2, 0.04, 0.6]\n")
    on_table = presets.resolve(str(f), "table")
    assert on_table.params["d_mm"] == 12.0 and on_table.params["mu"][0] == 0.5
    on_carpet = presets.resolve(str(f), "carpet")  # a table-fitted mu stays on the table
    assert on_carpet.params["mu"][0] == 0.85
    assert presets.label(str(f)) == "mine"
    with pytest.raises(UsageError, match="not a surface"):
        presets.resolve("i-shape", str(f))
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\xff\xfe kind")
    with pytest.raises(UsageError, match="does not parse"):
        presets.load(str(bad), "robot")


@pytest.mark.parametrize("cmd", [["sim", "--duration", "0.1"], ["sim", "sweep", "d=4"],
                                 ["demo", "--rounds", "1"]])
@pytest.mark.parametrize("extra, words", [
    (["--set", "mu_sof=0.5"], ["unknown parameter 'mu_sof'", "mu_soft"]),
    (["--set", "mu_soft=3"], ["mu_soft=3 is out of range", "0.3..1.2"]),
    (["--set", "mu_soft"], ["not NAME=VALUE"]),
    (["--set", "mu_soft=lots"], ["'lots' is not a number"]),
    (["--set", "psi_star_deg.3=20"], ["psi_star_deg.3", "psi_star_deg.2"]),
    (["--spread", "7"], ["--spread"]),
    (["--preset", "/nonexistent/x.toml"], ["does not exist"]),
])
def test_bad_set_is_one_line_on_every_preset_command(cmd: list[str], extra: list[str],
                                                     words: list[str], tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    if extra[0] == "--spread" and "spread" not in params.names():
        words = ["unknown parameter 'spread'"]
    elif extra[0] == "--spread":
        words = ["--spread 7 is out of range", "0..5"]
    argv = [*cmd, *extra] + (["--runs-dir", str(tmp_path)] if cmd[0] == "demo" else [])
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert_one_error(err, *words)
    assert not any(tmp_path.iterdir())  # the demo wrote no run folder


def test_set_reaches_the_plant_in_a_sweep(real_lib: str, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    import json

    base = run(capsys, "sim", "sweep", "d=4", "--cycles", "1", "--workers", "1", "--json",
               "--quiet")
    changed = run(capsys, "sim", "sweep", "d=4", "--cycles", "1", "--workers", "1", "--json",
                  "--quiet", "--set", "psi_star_deg=31")
    assert base[0] == 0 and changed[0] == 0
    a, b = json.loads(base[1])[0], json.loads(changed[1])[0]
    assert a["result"] == b["result"] == "ok"
    assert a["rotation_deg_per_cycle"] != b["rotation_deg_per_cycle"]


def test_params_command_lists_the_registry(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    code, out, _ = run(capsys, "sim", "params", "--json")
    assert code == 0
    rows = {r["name"]: r for r in json.loads(out)}
    assert set(rows) == set(params.names())
    assert rows["body_ei_nmm2"]["uncertain"] and rows["mu_var"]["variation"]
