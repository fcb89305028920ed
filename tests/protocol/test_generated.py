"""The committed generated C code and README tables match the schema; a mismatch fails the build."""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

import protocol
from protocol import gen_c, gen_doc
from protocol.schema import parse_schema
from tests.conftest import require_tool

ROOT = Path(__file__).resolve().parents[2]


def test_committed_c_code_is_not_stale(tmp_path: Path) -> None:
    """Regenerate into a temporary directory and compare byte for byte."""
    for path, text in gen_c.outputs(protocol.SCHEMA, tmp_path).items():
        path.write_text(text, encoding="utf-8")
        committed = gen_c.OUT_DIR / path.name
        assert committed.exists(), f"{committed} missing: run `make proto`"
        assert committed.read_text(encoding="utf-8") == text, (
            f"{committed.relative_to(ROOT)} is stale: run `make proto` and commit it")


def test_committed_readme_tables_are_not_stale() -> None:
    text = gen_doc.README_PATH.read_text(encoding="utf-8")
    assert gen_doc.BEGIN in text and gen_doc.END in text
    assert gen_doc.update_readme(text, protocol.SCHEMA) == text, (
        "protocol/README.md tables are stale: run `make proto` and commit it")


def test_check_mode_reports_stale_files(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(gen_doc.README_PATH.read_text(encoding="utf-8"), encoding="utf-8")
    args = ["--out", str(tmp_path), "--readme", str(readme)]
    assert gen_c.main([*args, "--check"]) == 1  # nothing generated there yet
    assert gen_c.main(args) == 0
    assert gen_c.main([*args, "--check"]) == 0
    (tmp_path / gen_c.HEADER).write_text("/* edited */\n")
    assert gen_c.main([*args, "--check"]) == 1


def test_generated_code_is_stamped_and_has_no_timestamp() -> None:
    h = gen_c.render_header(protocol.SCHEMA)
    c = gen_c.render_source(protocol.SCHEMA)
    stamp = f"0x{protocol.SCHEMA_HASH:08X}"
    assert f"#define MANDUCA_SCHEMA_HASH {stamp}u" in h
    assert "protocol/schema.toml" in h and "protocol/schema.toml" in c
    assert "#error" in c and f"MANDUCA_PROTO_C_SCHEMA_HASH {stamp}u" in c
    assert not re.search(r"20\d\d-\d\d-\d\d|\d\d:\d\d:\d\d", h + c)
    assert gen_c.render_header(protocol.SCHEMA) == h  # deterministic


def test_contract_names_are_present() -> None:
    h = (gen_c.OUT_DIR / gen_c.HEADER).read_text()
    for name in ["MANDUCA_PROTO_VERSION 1", "MANDUCA_MAX_PAYLOAD 240", "MANDUCA_MAX_MECHANISMS 4",
                 "MANDUCA_MAX_GAIT_STATES 16", "MANDUCA_FLAG_RESPONSE 0x01u",
                 "MANDUCA_FLAG_EVENT 0x02u", "MANDUCA_FLAG_ERROR 0x04u",
                 "MECH_TYPE_VIRTUAL_GRIP 0", "MODE_IDLE 0", "RESULT_OK 0", "FAULT_BIT_ESTOP 0",
                 "LOG_LEVEL_INFO 1", "CAPABILITY_ENCODERS 0", "ERR_UNKNOWN_MESSAGE 1",
                 "ERR_CALIBRATION_FAILED 12", "MSG_HELLO 0x01", "MSG_CALIBRATION_DONE 0x65",
                 "CFG_MECH_TYPE 1", "CFG_STALL_MS 34", "CFG_PARAM_COUNT 15",
                 "const cfg_param_desc_t *cfg_param_find(uint8_t id);",
                 "} telemetry_mech_t;", "} msg_hello_t;", "char git_sha[13];", "char board[25];",
                 "uint8_t mech_type_count;", "uint8_t mech_type[4];",
                 "int msg_hello_encode(const msg_hello_t *m, uint8_t *payload, size_t cap);",
                 "int msg_hello_decode(msg_hello_t *m, const uint8_t *payload, size_t len);",
                 "uint8_t msg_hello_check(const msg_hello_t *m);",
                 "const msg_desc_t *msg_desc(uint8_t id);", "#define MSG_FIELD_NONE 0xFFu"]:
        assert name in h, name
    assert "msg_heartbeat_t" not in h  # no struct for a message without fields


def test_source_from_another_schema_refuses_to_compile(tmp_path: Path) -> None:
    """The nanopb-style guard: a .c generated from another schema meets #error Regenerate."""
    cc = require_tool("cc", "the stale-header #error guard")
    raw = tomllib.loads(protocol.SCHEMA_PATH.read_text())
    raw["messages"]["PING"]["fields"][0]["type"] = "u16"
    other = parse_schema(raw)
    assert other.hash != protocol.SCHEMA_HASH
    src = tmp_path / gen_c.SOURCE
    src.write_text(gen_c.render_source(other))
    (tmp_path / gen_c.HEADER).write_text((gen_c.OUT_DIR / gen_c.HEADER).read_text())
    res = subprocess.run([cc, "-std=c11", "-fsyntax-only", str(src)], capture_output=True,
                         text=True)
    assert res.returncode != 0 and "Regenerate" in res.stderr
    src.write_text(gen_c.render_source(protocol.SCHEMA))
    res = subprocess.run([cc, "-std=c11", "-Wall", "-Wextra", "-Werror", "-fsyntax-only",
                          str(src)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
