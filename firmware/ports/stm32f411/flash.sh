#!/usr/bin/env bash
# flash.sh PROBE IMAGE_BASE OPENOCD_CFG - write the firmware to a Nucleo-F411RE and verify it.
#   The image is written as the segments IMAGE_BASE.segments lists ("ADDRESS FILE" per line:
#   sector 0 and the rest from sector 2), each a .bin at its own address, so the tool erases
#   only the sectors each segment covers and never sector 1, the stored configuration. (A
#   single .hex or .elf is not safe: st-flash writes a hex as one image from its lowest to
#   its highest address, 0xFF in between, and OpenOCD before 0.11 pads the gap between two
#   sections of a bank and erases it.)
#   PROBE=openocd : OpenOCD over the on-board ST-Link, `program FILE ADDR verify` per segment
#   PROBE=st-flash: stlink-tools, `st-flash write FILE ADDR` per segment (it verifies each)
# Any failure is one line on stderr and a non-zero exit.
set -u
probe="$1"; image="$2"; cfg="$3"
log="$(dirname "$image")/flash.log"
dir="$(dirname "$image")"

fail() { echo "make flash: $1" >&2; exit 1; }

case "$probe" in
  openocd) command -v openocd >/dev/null 2>&1 \
             || fail "openocd is not installed (apt-get install openocd), or use PROBE=st-flash" ;;
  st-flash) command -v st-flash >/dev/null 2>&1 \
             || fail "st-flash is not installed (apt-get install stlink-tools), or use PROBE=openocd" ;;
  *) fail "unknown PROBE=$probe: use PROBE=openocd or PROBE=st-flash" ;;
esac

addrs=(); files=()
[ -r "$image.segments" ] || fail "no $image.segments: run \`make firmware\` first"
while read -r addr file; do
  [ -n "$addr" ] || continue
  [ -r "$dir/$file" ] || fail "segment $file listed in $image.segments is missing: run \`make firmware\`"
  addrs+=("$addr"); files+=("$dir/$file")
done < "$image.segments"
[ "${#files[@]}" -gt 0 ] || fail "$image.segments lists no segment: run \`make firmware\`"
last=$(( ${#files[@]} - 1 ))

case "$probe" in
  openocd)
    args=(-f "$cfg")
    for i in "${!files[@]}"; do
      if [ "$i" = "$last" ]; then
        args+=(-c "program ${files[$i]} ${addrs[$i]} verify reset exit")
      else
        args+=(-c "program ${files[$i]} ${addrs[$i]} verify")
      fi
    done
    if ! openocd "${args[@]}" >"$log" 2>&1; then
      if grep -qiE "open failed|no device found|unable to find|LIBUSB_ERROR|Error: init mode failed" "$log"; then
        fail "no ST-Link probe found by openocd: plug in the Nucleo-F411RE (details: $log)"
      fi
      fail "openocd could not program or verify the image (details: $log)"
    fi ;;
  st-flash)
    : >"$log"
    for i in "${!files[@]}"; do
      reset=(); [ "$i" = "$last" ] && reset=(--reset)
      if ! st-flash "${reset[@]}" write "${files[$i]}" "${addrs[$i]}" >>"$log" 2>&1; then
        if grep -qiE "find any ST-Link|Found 0 stlink|no stlink" "$log"; then
          fail "no ST-Link probe found by st-flash: plug in the Nucleo-F411RE (details: $log)"
        fi
        fail "st-flash could not write or verify ${files[$i]##*/} at ${addrs[$i]} (details: $log)"
      fi
    done ;;
esac
echo "make flash: $image written and verified with $probe (${#files[@]} segments; the configuration sector is kept)"
