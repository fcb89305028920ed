"""Generate the C protocol code and the README tables from protocol/schema.toml.

    python -m protocol.gen_c            # write firmware/core/generated/ and the README tables
    python -m protocol.gen_c --check    # exit 1 if anything committed is stale

The output is stamped with the schema's path and hash and nothing else (no
timestamp), so generating twice gives the same bytes. The .c repeats the hash
and refuses to compile against a header from another schema (``#error Regenerate``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol.gen_doc import README_PATH, update_readme
from protocol.schema import SCALARS, SCHEMA_PATH, Field, Message, Schema, Struct, load_schema

ROOT = Path(__file__).resolve().parent.parent
OUT_DIR = ROOT / "firmware" / "core" / "generated"
HEADER = "manduca_proto.h"
SOURCE = "manduca_proto.c"

READERS = {"u8": "rd_u8", "u16": "rd_u16", "u32": "rd_u32", "u64": "rd_u64",
           "i8": "rd_i8", "i16": "rd_i16", "i32": "rd_i32", "f32": "rd_f32"}
WRITERS = {"u8": "wr_u8", "u16": "wr_u16", "u32": "wr_u32", "u64": "wr_u64",
           "i8": "wr_i8", "i16": "wr_i16", "i32": "wr_i32", "f32": "wr_f32"}


def rel(path: Path) -> str:
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return path.name


def comment(text: str) -> str:
    return text.replace("*/", "* /").replace("\n", " ")


def lower(msg: Message) -> str:
    return msg.name.lower()


def c_type(f: Field) -> str:
    if f.struct is not None:
        return f"{f.struct.name}_t"
    if f.kind == "array":
        return SCALARS[f.of or ""].c_type
    assert f.scalar is not None
    return f.scalar.c_type


def member_lines(f: Field) -> list[str]:
    unit = f" [{f.unit}]" if f.unit else ""
    doc = f"  /* {comment(f.doc)}{unit} */" if f.doc or unit else ""
    if f.kind == "scalar":
        return [f"    {c_type(f)} {f.name};{doc}"]
    if f.kind == "str":
        return [f"    char {f.name}[{f.max_len + 1}];{doc}"]
    return [f"    uint8_t {f.name}_count;", f"    {c_type(f)} {f.name}[{f.max_len}];{doc}"]


def c_number(v: int | float, is_float: bool) -> str:
    if is_float:
        return f"{float(v)!r}f"
    return f"{int(v)}" if v >= 0 else f"({int(v)})"


def range_test(f: Field, expr: str) -> str | None:
    """C condition that is true when expr is OUT of the field's schema range."""
    assert f.scalar is not None
    if not f.ranged:
        return None
    if f.scalar.is_float:
        return f"!({expr} >= {c_number(f.lo, True)} && {expr} <= {c_number(f.hi, True)})"  # type: ignore[arg-type]
    parts = []
    if f.lo != f.scalar.lo:
        parts.append(f"{expr} < {c_number(f.lo, False)}")  # type: ignore[arg-type]
    if f.hi != f.scalar.hi:
        parts.append(f"{expr} > {c_number(f.hi, False)}")  # type: ignore[arg-type]
    return " || ".join(parts) if parts else None


# ------------------------------------------------------------------ header


def header_defines(s: Schema) -> list[str]:
    out = [
        f"#define MANDUCA_PROTO_VERSION {s.version}",
        f"#define MANDUCA_SCHEMA_HASH 0x{s.hash:08X}u      /* CRC-32 of the canonical schema */",
        f'#define MANDUCA_SCHEMA_FILE "{rel(s.path)}"',
        f"#define MANDUCA_MAX_PAYLOAD {s.max_payload}",
        f"#define MANDUCA_MAX_MECHANISMS {s.max_mechanisms}",
        f"#define MANDUCA_MAX_GAIT_STATES {s.max_gait_states}",
    ]
    for name, bit in s.flags.items():
        out.append(f"#define MANDUCA_FLAG_{name.upper()} 0x{1 << bit:02X}u")
    out += ["", "/* msg_<name>_check() result when every field is in range */",
            "#define MSG_FIELD_NONE 0xFFu", ""]
    for e in s.enums.values():
        out.append(f"/* enum {e.name}: {comment(e.doc)} */")
        out += [f"#define {e.name.upper()}_{k.upper()} {v}" for k, v in e.values.items()]
        out.append("")
    out.append("/* NACK codes */")
    out += [f"#define ERR_{e.name.upper()} {e.code}  /* {comment(e.text)} */"
            for e in s.errors.values()]
    out += ["", "/* message ids */"]
    for m in s.messages.values():
        reply = f" -> {m.reply}" if m.reply else ""
        out.append(f"#define MSG_{m.name} 0x{m.id:02X}  /* {m.dir}{reply}: {comment(m.doc)} */")
    out += [f"#define MSG_COUNT {len(s.messages)}", "", "/* configuration parameters */"]
    out += [f"#define CFG_{p.name.upper()} {p.id}  /* {p.scope}, {comment(p.unit)} */"
            for p in s.config.values()]
    out.append(f"#define CFG_PARAM_COUNT {len(s.config)}")
    return out


def header_types(s: Schema) -> list[str]:
    out = [
        "",
        "typedef struct { uint8_t id; uint8_t global; uint8_t integer; float min, max, def;"
        " const char *name; } cfg_param_desc_t;",
        "extern const cfg_param_desc_t cfg_params[CFG_PARAM_COUNT];",
        "const cfg_param_desc_t *cfg_param_find(uint8_t id);   /* NULL if unknown */",
        "",
        "/* ---------------------------------------------------------------- structs */",
    ]
    for st in s.structs.values():
        out += ["", f"/* {comment(st.doc)} */", "typedef struct {"]
        for f in st.fields:
            out += member_lines(f)
        out.append(f"}} {st.name}_t;")
    out += ["", "/* ---------------------------------------------------------------- messages",
            " * encode: payload bytes written, -1 if it does not fit (or a count/string is",
            " *         over its max). decode: 0 ok, -1 bad length (wrong size, count > max,",
            " *         string too long or with a NUL); *m is zeroed first.",
            " * check:  MSG_FIELD_NONE if every field is in its schema range, else the index",
            " *         of the first field out of it. */"]
    for m in s.messages.values():
        if not m.fields:
            continue
        n = lower(m)
        out += ["", f"/* {m.name} (0x{m.id:02X}, {m.dir}): {comment(m.doc)} */", "typedef struct {"]
        for f in m.fields:
            out += member_lines(f)
        out += [f"}} msg_{n}_t;",
                f"int msg_{n}_encode(const msg_{n}_t *m, uint8_t *payload, size_t cap);",
                f"int msg_{n}_decode(msg_{n}_t *m, const uint8_t *payload, size_t len);",
                f"uint8_t msg_{n}_check(const msg_{n}_t *m);"]
    return out


def header_tail(s: Schema) -> list[str]:
    members = [f"    msg_{lower(m)}_t {lower(m)};" for m in s.messages.values() if m.fields]
    return [
        "", "/* any message struct, for a dispatcher's buffer */", "typedef union {", *members,
        "} msg_any_t;", "",
        "/* reply_id: id of the answer to an h2d request, 0 if none */",
        "typedef struct { uint8_t id; const char *name; uint8_t h2d; uint8_t reply_id;"
        " uint16_t min_len; uint16_t max_len; } msg_desc_t;",
        "extern const msg_desc_t msg_descs[MSG_COUNT];",
        "const msg_desc_t *msg_desc(uint8_t id);   /* NULL if unknown */",
        "",
        "/* by id; m points to the message's struct (ignored, may be NULL, for a message",
        " * without fields). Unknown id: encode/decode -1, check 0, size 0. */",
        "int msg_encode_any(uint8_t id, const void *m, uint8_t *payload, size_t cap);",
        "int msg_decode_any(uint8_t id, void *m, const uint8_t *payload, size_t len);",
        "uint8_t msg_check_any(uint8_t id, const void *m);",
        "size_t msg_struct_size(uint8_t id);   /* sizeof(msg_<name>_t), 0 without fields */",
    ]


def render_header(s: Schema) -> str:
    lines = [
        f"/* {HEADER} - GENERATED by protocol/gen_c.py from {rel(s.path)},",
        f" * schema hash 0x{s.hash:08X}. Do not edit: change the schema and run `make proto`. */",
        "#ifndef MANDUCA_PROTO_H", "#define MANDUCA_PROTO_H", "",
        "#include <stddef.h>", "#include <stdint.h>", "",
        "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
        *header_defines(s), *header_types(s), *header_tail(s), "",
        "#ifdef __cplusplus", "}", "#endif", "", "#endif /* MANDUCA_PROTO_H */", "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------ source


HELPERS = """\
/* ---------------------------------------------------------------- byte access
 * A reader/writer carries its bound; any access past it clears ok and does nothing. */
typedef struct { const uint8_t *p; size_t len; size_t n; int ok; } rd_t;
typedef struct { uint8_t *p; size_t cap; size_t n; int ok; } wr_t;

static uint32_t rd_bytes(rd_t *r, size_t k)
{
    uint32_t v = 0;
    if (!r->ok || k > r->len - r->n) { r->ok = 0; return 0; }
    for (size_t i = 0; i < k; i++) v |= (uint32_t)r->p[r->n + i] << (8u * i);
    r->n += k;
    return v;
}

static void wr_bytes(wr_t *w, uint32_t v, size_t k)
{
    if (!w->ok || k > w->cap - w->n) { w->ok = 0; return; }
    for (size_t i = 0; i < k; i++) w->p[w->n + i] = (uint8_t)(v >> (8u * i));
    w->n += k;
}
"""

SCALAR_HELPERS = {
    "u8": ["static uint8_t rd_u8(rd_t *r) { return (uint8_t)rd_bytes(r, 1); }",
           "static void wr_u8(wr_t *w, uint8_t v) { wr_bytes(w, v, 1); }"],
    "u16": ["static uint16_t rd_u16(rd_t *r) { return (uint16_t)rd_bytes(r, 2); }",
            "static void wr_u16(wr_t *w, uint16_t v) { wr_bytes(w, v, 2); }"],
    "u32": ["static uint32_t rd_u32(rd_t *r) { return rd_bytes(r, 4); }",
            "static void wr_u32(wr_t *w, uint32_t v) { wr_bytes(w, v, 4); }"],
    "u64": ["static uint64_t rd_u64(rd_t *r)\n{\n    uint64_t lo = rd_bytes(r, 4);\n"
            "    return lo | ((uint64_t)rd_bytes(r, 4) << 32);\n}",
            "static void wr_u64(wr_t *w, uint64_t v)\n{\n    wr_bytes(w, (uint32_t)v, 4);\n"
            "    wr_bytes(w, (uint32_t)(v >> 32), 4);\n}"],
    "i8": ["static int8_t rd_i8(rd_t *r)\n{\n    uint32_t u = rd_bytes(r, 1);\n"
           "    return (int8_t)(u >= 0x80u ? (int32_t)u - 0x100 : (int32_t)u);\n}",
           "static void wr_i8(wr_t *w, int8_t v) { wr_bytes(w, (uint32_t)(uint8_t)v, 1); }"],
    "i16": ["static int16_t rd_i16(rd_t *r)\n{\n    uint32_t u = rd_bytes(r, 2);\n"
            "    return (int16_t)(u >= 0x8000u ? (int32_t)u - 0x10000 : (int32_t)u);\n}",
            "static void wr_i16(wr_t *w, int16_t v) { wr_bytes(w, (uint32_t)(uint16_t)v, 2); }"],
    "i32": ["static int32_t rd_i32(rd_t *r)\n{\n    uint32_t u = rd_bytes(r, 4);\n"
            "    return u >= 0x80000000u ? -(int32_t)(~u) - 1 : (int32_t)u;\n}",
            "static void wr_i32(wr_t *w, int32_t v) { wr_bytes(w, (uint32_t)v, 4); }"],
    "f32": ["static float rd_f32(rd_t *r)\n{\n    uint32_t u = rd_bytes(r, 4);\n    float f;\n"
            "    memcpy(&f, &u, sizeof f);\n    return f;\n}",
            "static void wr_f32(wr_t *w, float f)\n{\n    uint32_t u;\n"
            "    memcpy(&u, &f, sizeof u);\n    wr_bytes(w, u, 4);\n}"],
}

STR_HELPERS = """\
/* a string field: u8 byte count, then the bytes (at most max, no NUL) */
static void rd_str(rd_t *r, char *s, size_t max)
{
    size_t k = rd_bytes(r, 1);
    if (k > max || k > r->len - r->n) { r->ok = 0; return; }
    for (size_t i = 0; i < k; i++) {
        if (r->p[r->n + i] == 0) { r->ok = 0; return; }
        s[i] = (char)r->p[r->n + i];
    }
    s[k] = '\\0';
    r->n += k;
}

static void wr_str(wr_t *w, const char *s, size_t max)
{
    size_t k = 0;
    while (k <= max && s[k] != '\\0') k++;
    if (k > max) { w->ok = 0; return; }
    wr_bytes(w, (uint32_t)k, 1);
    for (size_t i = 0; i < k; i++) wr_bytes(w, (uint8_t)s[i], 1);
}
"""


def used_scalars(s: Schema) -> set[str]:
    used = set()
    groups = [st.fields for st in s.structs.values()] + [m.fields for m in s.messages.values()]
    for fields in groups:
        for f in fields:
            if f.kind == "scalar":
                used.add(f.type_name)
            elif f.kind == "array":
                used.add("u8")
                if f.struct is None:
                    used.add(f.of or "")
            else:
                used.add("u8")
    return used


def read_stmt(f: Field, dst: str) -> list[str]:
    if f.kind == "scalar":
        return [f"    {dst}{f.name} = {READERS[f.type_name]}(&r);"]
    if f.kind == "str":
        return [f"    rd_str(&r, {dst}{f.name}, {f.max_len});"]
    elem = (f"rd_{f.struct.name}(&r, &{dst}{f.name}[i]);" if f.struct
            else f"{dst}{f.name}[i] = {READERS[f.of or '']}(&r);")
    return [f"    {dst}{f.name}_count = rd_u8(&r);",
            f"    if ({dst}{f.name}_count > {f.max_len}) return -1;",
            f"    for (size_t i = 0; i < {dst}{f.name}_count; i++) {elem}"]


def write_stmt(f: Field, src: str) -> list[str]:
    if f.kind == "scalar":
        return [f"    {WRITERS[f.type_name]}(&w, {src}{f.name});"]
    if f.kind == "str":
        return [f"    wr_str(&w, {src}{f.name}, {f.max_len});"]
    elem = (f"wr_{f.struct.name}(&w, &{src}{f.name}[i]);" if f.struct
            else f"{WRITERS[f.of or '']}(&w, {src}{f.name}[i]);")
    return [f"    if ({src}{f.name}_count > {f.max_len}) return -1;",
            f"    wr_u8(&w, {src}{f.name}_count);",
            f"    for (size_t i = 0; i < {src}{f.name}_count; i++) {elem}"]


def struct_helpers(st: Struct) -> list[str]:
    n = st.name
    out = [f"static void rd_{n}(rd_t *rp, {n}_t *e)", "{", "    rd_t r = *rp;"]
    out += [line for f in st.fields for line in read_stmt(f, "e->")]
    out += ["    *rp = r;", "}", "", f"static void wr_{n}(wr_t *wp, const {n}_t *e)", "{",
            "    wr_t w = *wp;"]
    out += [line for f in st.fields for line in write_stmt(f, "e->")]
    out += ["    *wp = w;", "}", "", f"static int {n}_in_range(const {n}_t *e)", "{"]
    tests = [t for f in st.fields if (t := range_test(f, f"e->{f.name}"))]
    out += [f"    if ({t}) return 0;" for t in tests] or ["    (void)e;"]
    out += ["    return 1;", "}", ""]
    return out


def message_functions(m: Message) -> list[str]:
    n = lower(m)
    out = [f"int msg_{n}_encode(const msg_{n}_t *m, uint8_t *payload, size_t cap)", "{",
           "    wr_t w = { payload, cap, 0, 1 };"]
    out += [line for f in m.fields for line in write_stmt(f, "m->")]
    out += ["    return w.ok ? (int)w.n : -1;", "}", "",
            f"int msg_{n}_decode(msg_{n}_t *m, const uint8_t *payload, size_t len)", "{",
            "    rd_t r = { payload, len, 0, 1 };", "    memset(m, 0, sizeof *m);",
            f"    if (len < {m.min_len}u || len > {m.max_len}u) return -1;"]
    out += [line for f in m.fields for line in read_stmt(f, "m->")]
    out += ["    return (r.ok && r.n == len) ? 0 : -1;", "}", "",
            f"uint8_t msg_{n}_check(const msg_{n}_t *m)", "{"]
    checks = []
    for i, f in enumerate(m.fields):
        if f.kind == "scalar" and (t := range_test(f, f"m->{f.name}")):
            checks.append(f"    if ({t}) return {i};")
        elif f.struct is not None and any(g.ranged for g in f.struct.fields):
            checks.append(f"    for (size_t i = 0; i < m->{f.name}_count && i < {f.max_len}; i++)"
                          f" if (!{f.struct.name}_in_range(&m->{f.name}[i])) return {i};")
    out += checks or ["    (void)m;"]
    out += ["    return MSG_FIELD_NONE;", "}", ""]
    return out


def tables(s: Schema) -> list[str]:
    out = ["/* ---------------------------------------------------------------- tables */", "",
           "const cfg_param_desc_t cfg_params[CFG_PARAM_COUNT] = {"]
    for p in sorted(s.config.values(), key=lambda p: p.id):
        out.append(f"    {{ CFG_{p.name.upper()}, {int(p.scope == 'global')}, {int(p.integer)}, "
                   f"{c_number(p.min, True)}, {c_number(p.max, True)}, "
                   f'{c_number(p.default, True)}, "{p.name}" }},')
    out += ["};", "", "const cfg_param_desc_t *cfg_param_find(uint8_t id)", "{",
            "    for (size_t i = 0; i < CFG_PARAM_COUNT; i++)",
            "        if (cfg_params[i].id == id) return &cfg_params[i];", "    return NULL;",
            "}", "", "const msg_desc_t msg_descs[MSG_COUNT] = {"]
    for m in sorted(s.messages.values(), key=lambda m: m.id):
        reply = f"MSG_{m.reply}" if m.reply else "0"
        out.append(f'    {{ MSG_{m.name}, "{m.name}", {int(m.dir == "h2d")}, {reply}, '
                   f"{m.min_len}, {m.max_len} }},")
    out += ["};", "", "const msg_desc_t *msg_desc(uint8_t id)", "{",
            "    for (size_t i = 0; i < MSG_COUNT; i++)",
            "        if (msg_descs[i].id == id) return &msg_descs[i];", "    return NULL;", "}", ""]
    return out


def dispatch(s: Schema) -> list[str]:
    with_fields = [m for m in s.messages.values() if m.fields]
    without = [m for m in s.messages.values() if not m.fields]
    empty_cases = [f"    case MSG_{m.name}:" for m in without]

    def switch(sig: str, body: str, empty: str, default: str) -> list[str]:
        lines = [sig, "{", "    switch (id) {"]
        for m in with_fields:
            lines.append(f"    case MSG_{m.name}: " + body.format(n=lower(m)))
        lines += empty_cases + [f"        {empty}", f"    default: {default}", "    }", "}", ""]
        return lines

    return [
        "/* ---------------------------------------------------------------- by id */", "",
        *switch("int msg_encode_any(uint8_t id, const void *m, uint8_t *payload, size_t cap)",
                "return msg_{n}_encode((const msg_{n}_t *)m, payload, cap);",
                "(void)m; (void)payload; (void)cap; return 0;", "return -1;"),
        *switch("int msg_decode_any(uint8_t id, void *m, const uint8_t *payload, size_t len)",
                "return msg_{n}_decode((msg_{n}_t *)m, payload, len);",
                "(void)m; (void)payload; return len == 0 ? 0 : -1;", "return -1;"),
        *switch("uint8_t msg_check_any(uint8_t id, const void *m)",
                "return msg_{n}_check((const msg_{n}_t *)m);",
                "(void)m; return MSG_FIELD_NONE;", "return 0;"),
        *switch("size_t msg_struct_size(uint8_t id)", "return sizeof(msg_{n}_t);",
                "return 0;", "return 0;"),
    ]


def render_source(s: Schema) -> str:
    used = used_scalars(s)
    lines = [
        f"/* {SOURCE} - GENERATED by protocol/gen_c.py from {rel(s.path)},",
        f" * schema hash 0x{s.hash:08X}. Do not edit: change the schema and run `make proto`. */",
        f'#include "{HEADER}"', "", "#include <string.h>", "",
        f"#define MANDUCA_PROTO_C_SCHEMA_HASH 0x{s.hash:08X}u",
        "#if MANDUCA_SCHEMA_HASH != MANDUCA_PROTO_C_SCHEMA_HASH",
        f'#error "Regenerate: {HEADER} and {SOURCE} come from different schemas; run make proto"',
        "#endif", "",
        '_Static_assert(sizeof(float) == 4, "f32 fields need a 32-bit IEEE-754 float");', "",
        HELPERS,
    ]
    for name in ("u8", "u16", "u32", "u64", "i8", "i16", "i32", "f32"):
        if name in used:
            lines += SCALAR_HELPERS[name] + [""]
    if any(f.kind == "str" for m in s.messages.values() for f in m.fields):
        lines.append(STR_HELPERS)
    for st in s.structs.values():
        lines += struct_helpers(st)
    lines.append("/* ---------------------------------------------------------------- messages */")
    lines.append("")
    for m in s.messages.values():
        if m.fields:
            lines += message_functions(m)
    lines += tables(s) + dispatch(s)
    return "\n".join(lines).rstrip("\n") + "\n"


# ------------------------------------------------------------------ main


def outputs(s: Schema, out_dir: Path = OUT_DIR) -> dict[Path, str]:
    return {out_dir / HEADER: render_header(s), out_dir / SOURCE: render_source(s)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m protocol.gen_c",
                                 description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--schema", type=Path, default=SCHEMA_PATH)
    ap.add_argument("--out", type=Path, default=OUT_DIR, help="directory for the C files")
    ap.add_argument("--readme", type=Path, default=README_PATH)
    ap.add_argument("--check", action="store_true", help="exit 1 if a file is stale, write nothing")
    args = ap.parse_args(argv)
    schema = load_schema(args.schema)
    files = outputs(schema, args.out)
    readme = update_readme(args.readme.read_text(encoding="utf-8"), schema)
    files[args.readme] = readme
    stale = [p for p, text in files.items()
             if not p.exists() or p.read_text(encoding="utf-8") != text]
    if args.check:
        for p in stale:
            print(f"stale: {rel(p)} (run `make proto`)", file=sys.stderr)
        return 1 if stale else 0
    args.out.mkdir(parents=True, exist_ok=True)
    for p in stale:
        p.write_text(files[p], encoding="utf-8")
        print(f"wrote {rel(p)}")
    print(f"schema hash 0x{schema.hash:08X}; {len(stale)} file(s) changed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
