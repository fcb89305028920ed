"""`make sys-deps` (tests/tools/sys_deps.sh) against a fake dpkg-query / apt-get / apt-cache.

No apt is needed: the fakes on PATH keep an "installed" folder and a list of names the
fake archive knows; apt-get install of a list with one unknown name installs nothing,
as the real one does.
"""

from __future__ import annotations

import os
import re
import stat
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "tools" / "sys_deps.sh"

FAKES = {
    "dpkg-query": """#!/bin/sh
# dpkg-query -W -f=FORMAT NAME
for a; do name=$a; done
[ -e "$FAKE_DB/$name" ] && printf 'install ok installed' && exit 0
echo "dpkg-query: no packages found matching $name" >&2; exit 1
""",
    "apt-get": """#!/bin/sh
echo "apt-get $*" >>"$FAKE_CALLS"
[ "$1" = update ] && exit 0
names=""; for a; do case $a in -*|install) ;; *) names="$names $a";; esac; done
for n in $names; do
  grep -qx "$n" "$FAKE_KNOWN" || { echo "E: Unable to locate package $n"; exit 100; }
done
for n in $names; do touch "$FAKE_DB/$n"; done
""",
    "apt-cache": """#!/bin/sh
# apt-cache show NAME
grep -qx "$2" "$FAKE_KNOWN"
""",
    "id": "#!/bin/sh\necho \"$FAKE_UID\"\n",
    "sudo": "#!/bin/sh\nexit 1\n",  # no passwordless sudo
}


@dataclass
class Fake:
    env: dict[str, str]
    db: Path
    calls: Path
    stamp: Path

    def installed(self) -> set[str]:
        return {p.name for p in self.db.iterdir()}

    def apt_calls(self) -> list[str]:
        return self.calls.read_text().splitlines() if self.calls.exists() else []


def make_fake(tmp_path: Path, installed: list[str], known: list[str], uid: int = 0) -> Fake:
    bin_dir, db = tmp_path / "bin", tmp_path / "db"
    bin_dir.mkdir()
    db.mkdir()
    for name, text in FAKES.items():
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(stat.S_IRWXU)
    for n in installed:
        (db / n).touch()
    (tmp_path / "known").write_text("".join(f"{n}\n" for n in known))
    env = {k: v for k, v in os.environ.items()
           if k not in ("MANDUCA_NO_APT", "MANDUCA_REQUIRE_TOOLS")}
    env.update(PATH=f"{bin_dir}:{env['PATH']}", FAKE_DB=str(db), FAKE_KNOWN=str(tmp_path / "known"),
               FAKE_CALLS=str(tmp_path / "calls"), FAKE_UID=str(uid))
    return Fake(env, db, tmp_path / "calls", tmp_path / "build" / ".sys-deps")


def run(fake: Fake, specs: list[str], **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(SCRIPT), str(fake.stamp), str(fake.stamp.parent / "apt.log"),
                           *specs], env={**fake.env, **env}, capture_output=True, text=True,
                          timeout=60)


def test_all_installed_writes_the_stamp_without_apt(tmp_path: Path) -> None:
    fake = make_fake(tmp_path, installed=["gcc", "clang-rt-9"], known=[])
    r = run(fake, ["gcc", "clang-rt|clang-rt-9"])
    assert r.returncode == 0, r.stderr
    assert fake.stamp.exists()
    assert fake.apt_calls() == []


def test_an_unknown_pinned_name_falls_back_and_blocks_nothing(tmp_path: Path) -> None:
    """The first alternative is unknown: the one-go install fails, then each package is
    installed on its own and the alternative is taken."""
    fake = make_fake(tmp_path, installed=[], known=["arm-gcc", "qemu", "clang-rt-19"])
    r = run(fake, ["arm-gcc", "clang-rt-14|clang-rt-19", "qemu"])
    assert r.returncode == 0, r.stdout + r.stderr
    assert fake.installed() == {"arm-gcc", "clang-rt-19", "qemu"}
    assert fake.stamp.exists()
    assert any("clang-rt-14" in c for c in fake.apt_calls())  # tried first, in the one-go list


@pytest.mark.parametrize("require", ["1", ""])
def test_a_package_apt_cannot_find_is_named_and_no_stamp(tmp_path: Path, require: str) -> None:
    fake = make_fake(tmp_path, installed=[], known=["arm-gcc", "qemu"])
    r = run(fake, ["arm-gcc", "nosuch-pkg", "qemu"], MANDUCA_REQUIRE_TOOLS=require)
    assert fake.installed() == {"arm-gcc", "qemu"}  # the rest still installed
    assert not fake.stamp.exists()
    if require:
        assert r.returncode == 1
        assert "error: missing system packages: nosuch-pkg" in r.stderr
        assert "apt-get install nosuch-pkg" in r.stderr
    else:
        assert r.returncode == 0, r.stderr
        assert "!!! NOTICE: missing system packages: nosuch-pkg" in r.stdout


@pytest.mark.parametrize("require", ["1", ""])
def test_no_root_keeps_the_loud_skip_unless_required(tmp_path: Path, require: str) -> None:
    fake = make_fake(tmp_path, installed=["gcc"], known=["gcc", "valgrind"], uid=1000)
    r = run(fake, ["gcc", "valgrind"], MANDUCA_REQUIRE_TOOLS=require)
    assert fake.apt_calls() == []
    assert not fake.stamp.exists()
    assert "valgrind" in r.stdout + r.stderr and "no root" in r.stdout + r.stderr
    assert r.returncode == (1 if require else 0)


def test_no_apt_switch_never_calls_apt(tmp_path: Path) -> None:
    fake = make_fake(tmp_path, installed=[], known=["gcc"])
    r = run(fake, ["gcc"], MANDUCA_NO_APT="1")
    assert r.returncode == 0 and "MANDUCA_NO_APT" in r.stdout
    assert fake.apt_calls() == [] and not fake.stamp.exists()


def _make(fake: Fake, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["make", "-s", "--no-print-directory", *args], cwd=ROOT,
                          env={**fake.env, **env}, capture_output=True, text=True, timeout=120)


def test_the_makefile_recipe_retries_until_everything_is_there(tmp_path: Path) -> None:
    """Through make: a failed install leaves no stamp (the next make tries again) and
    fails under MANDUCA_REQUIRE_TOOLS; once apt can install it, the stamp is written."""
    fake = make_fake(tmp_path, installed=[], known=["arm-gcc"])
    build = tmp_path / "build"
    args = [f"BUILD={build}", "SYS_PACKAGES=arm-gcc clang-rt-14|clang-rt-19", str(fake.stamp)]
    r = _make(fake, *args, MANDUCA_REQUIRE_TOOLS="1")
    assert r.returncode != 0 and "clang-rt-14|clang-rt-19" in r.stderr
    assert not fake.stamp.exists()
    (tmp_path / "known").write_text("arm-gcc\nclang-rt-19\n")
    r = _make(fake, *args, MANDUCA_REQUIRE_TOOLS="1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert fake.stamp.exists() and "clang-rt-19" in fake.installed()


def test_no_package_in_the_list_is_pinned_without_a_fallback() -> None:
    r = subprocess.run(["make", "-s", "--no-print-directory", "-f", "Makefile", "-f", "-",
                        "print-sys"], input="print-sys:\n\t@echo '$(SYS_PACKAGES)'\n", cwd=ROOT,
                       capture_output=True, text=True, timeout=60, check=True)
    specs = r.stdout.split()
    assert {"gcc-arm-none-eabi", "qemu-system-arm", "valgrind"} <= set(specs)
    for spec in specs:
        alts = spec.split("|")
        pinned = [a for a in alts if re.search(r"-\d+(-|$)", a)]
        assert len(pinned) < len(alts), f"{spec}: a version-pinned name needs an unpinned fallback"


@pytest.mark.parametrize("target", ["fw-cross-skip", "qemu-smoke-skip"])
def test_a_skipped_c_target_fails_when_tools_are_required(tmp_path: Path, target: str) -> None:
    fake = make_fake(tmp_path, installed=[], known=[])
    loud = _make(fake, target)
    assert loud.returncode == 0 and "!!! NOTICE" in loud.stdout and "apt-get install" in loud.stdout
    r = _make(fake, target, MANDUCA_REQUIRE_TOOLS="1")
    assert r.returncode != 0
    assert "0 passed, 1 failed" in r.stdout and "apt-get install" in r.stdout


def test_require_tool_skips_loudly_or_fails_when_required(monkeypatch: pytest.MonkeyPatch,
                                                         tmp_path: Path) -> None:
    from tests.conftest import require_tool

    assert require_tool("sh", "the shell").endswith("/sh")
    monkeypatch.setenv("PATH", str(tmp_path))  # nothing on it: valgrind is missing
    monkeypatch.delenv("MANDUCA_REQUIRE_TOOLS", raising=False)
    with pytest.raises(pytest.skip.Exception, match="SKIPPED LOUDLY.*apt-get install valgrind"):
        require_tool("valgrind", "memcheck")
    monkeypatch.setenv("MANDUCA_REQUIRE_TOOLS", "1")
    with pytest.raises(pytest.fail.Exception, match="memcheck.*apt-get install valgrind"):
        require_tool("valgrind", "memcheck")
