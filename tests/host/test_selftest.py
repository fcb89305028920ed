"""``manduca selftest`` against the emulator: a healthy robot passes, each wiring fault
is named with its fix and exit code 1, bad options are one error line and exit 2.

The CLI runs in-process over the emulator's pty (the real firmware behind it). Every
wait inside is on device time (JOG_DONE, STATUS): nothing here times the wall clock.
"""

from __future__ import annotations

import re

import pytest

from hil_sim import Emulator
from tests.clihelp import assert_one_error, run


@pytest.fixture
def emu(real_lib: str):
    with Emulator(speed=20, library=real_lib) as e:
        yield e


@pytest.fixture(scope="session")
def real_lib() -> str:
    from tests.hil_sim.conftest import REAL_LIB

    if not REAL_LIB.exists():
        pytest.fail(f"{REAL_LIB} is not built: run `make sim` (make test does)")
    return str(REAL_LIB)


def _rows(out: str) -> dict[str, tuple[str, str]]:
    """check -> (pass/FAIL, rest of the line) from the printed table."""
    rows = {}
    for line in out.splitlines():
        m = re.match(r"\s*((?:mech \d: [a-z ]+?)|link watchdog)\s+(pass|FAIL)\s+(.*)$", line)
        if m:
            rows[m.group(1).strip()] = (m.group(2), m.group(3))
    return rows


def test_selftest_passes_on_a_healthy_emulator(emu: Emulator, capsys) -> None:
    code, out, err = run(capsys, "selftest", "--port", emu.serial_url)
    rows = _rows(out)
    assert code == 0, out + err
    assert set(rows) == {"mech 1: accelerometer", "mech 2: accelerometer",
                         "mech 1: encoder counts", "mech 1: contact angle",
                         "mech 2: encoder counts", "mech 2: contact angle", "link watchdog"}
    assert all(r[0] == "pass" for r in rows.values()), out
    assert "all checks passed" in out
    assert emu.truth()["duty"] == [0.0, 0.0]


@pytest.mark.parametrize("mech", [1, 2])
def test_selftest_names_a_reversed_encoder_and_its_fix(emu: Emulator, capsys, mech: int
                                                       ) -> None:
    emu.inject("encoder_reversed", mech=mech)
    code, out, _ = run(capsys, "selftest", "--port", emu.serial_url)
    rows = _rows(out)
    assert code == 1
    status, text = rows[f"mech {mech}: encoder counts"]
    assert status == "FAIL" and "encoder counts backwards" in text
    assert f"manduca config set mech{mech}.encoder_sign=-1" in text
    other = 3 - mech
    assert rows[f"mech {other}: encoder counts"][0] == "pass"
    assert max(emu.truth()["pull_mm"]) < 8.0 + 1.0  # the runaway fault stopped it


@pytest.mark.parametrize("mech", [1, 2])
def test_selftest_names_swapped_motor_leads_and_its_fix(emu: Emulator, capsys, mech: int
                                                        ) -> None:
    emu.inject("motor_reversed", mech=mech)
    code, out, _ = run(capsys, "selftest", "--port", emu.serial_url)
    rows = _rows(out)
    assert code == 1
    status, text = rows[f"mech {mech}: encoder counts"]
    assert status == "FAIL" and "motor turns backwards" in text
    assert f"manduca config set mech{mech}.motor_polarity=-1" in text
    assert "encoder_sign" not in text


def test_selftest_names_a_missing_accelerometer(emu: Emulator, capsys) -> None:
    emu.inject("accel_nack", mech=2)
    code, out, _ = run(capsys, "selftest", "--port", emu.serial_url)
    rows = _rows(out)
    assert code == 1
    status, text = rows["mech 2: accelerometer"]
    assert status == "FAIL" and "0x19" in text and "SA0" in text
    assert rows["mech 1: accelerometer"][0] == "pass"
    assert emu.truth()["pull_mm"] == [0.0, 0.0]  # nothing moved with a sensor down


def test_the_printed_fix_makes_selftest_pass(emu: Emulator, capsys) -> None:
    emu.inject("encoder_reversed", mech=1)
    code, _, _ = run(capsys, "selftest", "--port", emu.serial_url)
    assert code == 1
    code, _, err = run(capsys, "config", "set", "mech1.encoder_sign=-1", "--port",
                       emu.serial_url)
    assert code == 0, err
    code, out, err = run(capsys, "selftest", "--port", emu.serial_url)
    assert code == 0, out + err


@pytest.mark.parametrize(("args", "words"), [
    (["--jog-mm", "0.1"], ["--jog-mm", "0.5..10"]),
    (["--jog-mm", "11"], ["--jog-mm"]),
    (["--psi-per-mm", "5"], ["--psi-per-mm", "LO,HI"]),
    (["--psi-per-mm", "x,y"], ["--psi-per-mm"]),
    (["--psi-per-mm", "9,2"], ["LO < HI"]),
])
def test_selftest_bad_options(capsys, args: list[str], words: list[str]) -> None:
    code, _, err = run(capsys, "selftest", "--port", "loop://", *args)
    assert code == 2
    assert_one_error(err, *words)


@pytest.mark.parametrize(("setting", "words"), [
    ("mech1.encoder_sign=0", ["encoder_sign", "-1 or +1"]),
    ("mech2.motor_polarity=0", ["motor_polarity", "-1 or +1"]),
    ("mech1.encoder_sign=-2", ["encoder_sign", "out of range"]),
    ("mech1.motor_polarity=0.5", ["motor_polarity", "whole number"]),
])
def test_wiring_signs_refuse_bad_values(capsys, setting: str, words: list[str]) -> None:
    code, _, err = run(capsys, "config", "set", setting, "--port", "loop://")
    assert code == 2
    assert_one_error(err, *words)


def test_status_explains_a_runaway(emu: Emulator, capsys) -> None:
    from host.device import Device

    emu.inject("motor_reversed", mech=1)
    with Device.open(emu.serial_url) as dev:
        assert dev.jog(1, 2.0).result == "runaway"
    code, out, _ = run(capsys, "status", "--port", emu.serial_url)
    assert code == 0
    assert "runaway" in out and "mechN.motor_polarity=-1" in out


def test_selftest_help_has_an_example(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        run(capsys, "selftest", "--help")
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "Example:" in out and "manduca selftest" in out and "encoder_sign=-1" in out
