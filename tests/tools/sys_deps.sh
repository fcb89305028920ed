#!/usr/bin/env bash
# `make sys-deps`: install the system packages the C targets and tests use.
#
# usage: sys_deps.sh STAMP LOG SPEC...
#   SPEC is a package name, or alternatives "a|b" (the first one apt knows is tried
#   first; any one installed satisfies it). STAMP is written only when every SPEC is
#   installed, so a tree whose install failed tries again next time.
#
# Installs with apt-get when missing and permitted (root or passwordless sudo, and
# MANDUCA_NO_APT unset): first the whole list in one go, then each package still
# missing on its own, alternative by alternative, so one unknown name cannot block
# the rest. A package still missing is a loud NOTICE (the tests that need it skip),
# or, with MANDUCA_REQUIRE_TOOLS=1 (CI), an error naming it, exit 1.
set -u
stamp=$1 log=$2
shift 2

installed() { # installed NAME: dpkg knows it as installed (not just its config files)
  [ "$(dpkg-query -W -f='${Status}' "$1" 2>/dev/null)" = "install ok installed" ]
}
satisfied() { # satisfied SPEC: one of its alternatives is installed
  local alt alts
  IFS='|' read -ra alts <<<"$1"
  for alt in "${alts[@]}"; do installed "$alt" && return 0; done
  return 1
}
still_missing() {
  local spec out=""
  for spec in "$@"; do satisfied "$spec" || out="$out $spec"; done
  echo "${out# }"
}
give_up() { # give_up WHY MISSING...
  local why=$1
  shift
  if [ "${MANDUCA_REQUIRE_TOOLS:-0}" != 0 ]; then
    echo "error: missing system packages: $* ($why); MANDUCA_REQUIRE_TOOLS is set, so this is a failure" >&2
    echo "hint: apt-get install $(echo "$*" | sed 's/|[^ ]*//g')" >&2
    exit 1
  fi
  echo "!!! NOTICE: missing system packages: $* ($why); tests that need them will SKIP"
  exit 0
}

mkdir -p "$(dirname "$stamp")"
read -ra missing <<<"$(still_missing "$@")"
if [ ${#missing[@]} = 0 ]; then touch "$stamp"; exit 0; fi

[ -z "${MANDUCA_NO_APT:-}" ] || give_up "MANDUCA_NO_APT is set" "${missing[@]}"
if [ "$(id -u)" = 0 ]; then sudo=()
elif sudo -n true 2>/dev/null; then sudo=(sudo -n)
else give_up "no root to apt-get them" "${missing[@]}"; fi

apt_install() { DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends "$@"; }
echo "installing system packages: ${missing[*]}"
: >"$log"
"${sudo[@]}" apt-get update -qq >>"$log" 2>&1 || echo "apt-get update failed (see $log)"
firsts=()
for spec in "${missing[@]}"; do firsts+=("${spec%%|*}"); done
if ! apt_install "${firsts[@]}" >>"$log" 2>&1; then
  # one name apt does not know (or cannot install) fails the whole transaction: one by one
  for spec in "${missing[@]}"; do
    satisfied "$spec" && continue
    IFS='|' read -ra alts <<<"$spec"
    for alt in "${alts[@]}"; do
      apt-cache show "$alt" >/dev/null 2>&1 || { echo "apt knows no package $alt" >>"$log"; continue; }
      apt_install "$alt" >>"$log" 2>&1 && break
    done
  done
fi
read -ra missing <<<"$(still_missing "$@")"
[ ${#missing[@]} = 0 ] || give_up "apt-get could not install them, see $log" "${missing[@]}"
touch "$stamp"
