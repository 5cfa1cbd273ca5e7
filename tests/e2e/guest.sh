#!/bin/sh
# shellcheck disable=SC2317 # functions are called through "sc_$NAME"
# tests/e2e/guest.sh: the end-to-end scenarios, run by tests/e2e/run through
# tests/vm/run-on-vcan on a real vcan0 (a QEMU guest, or a private network
# namespace where the kernel has CAN). Plain POSIX sh (dash in the guest),
# servod, hil-sim and can-utils only; every judgement is made afterwards on
# the host (tests/e2e/evaluate.py) from what this leaves in /out:
#
#   /out/NAME.log          candump -L of the whole scenario
#   /out/NAME.csv          servod --record (one row per cycle)
#   /out/NAME.json         servod --summary-json
#   /out/NAME.servod.log   servod's stderr+stdout, NAME.servod.rc its exit code
#   /out/NAME.sim.log      hil-sim's log (restart also: NAME.sim.csv, its --record)
#   /out/NAME.events       what the script did when (guest uptime, s)
#
# Usage (inside the guest): sh guest.sh [SCENARIO]...   (default: all)
# Files it expects: /etc/e2e/servod.toml, /etc/e2e/rig-vm.toml,
# /etc/e2e/candump-step.log.
set -u

CFG=${E2E_CONFIG:-/etc/e2e/servod.toml}
RIG=/etc/e2e/rig-vm.toml
# hil-sim's receive timeout: longer than any stall of the loop in the guest
# (servod-vm.toml tolerates 200 ms without feedback).
SIM_TIMEOUT_MS=250
ALL="step sine sensor-loss foreign bus-setpoint shutdown restart replay"

up() { cut -d' ' -f1 /proc/uptime; }
ev() { echo "$(up) $*" >>"/out/$NAME.events"; }
note() { echo "e2e guest: $*"; }

# Number of receivers on vcan0 that take every frame (candump without filter).
raw_all() { grep -Ec '^ +vcan0 +[0-9A-Fa-f]+ +[0-9A-Fa-f]+ .* raw$' /proc/net/can/rcvlist_all; }

# wait_for TRIES COMMAND...: polls every 50 ms.
wait_for() {
    n=$1
    shift
    while ! "$@"; do
        n=$((n - 1))
        [ "$n" -gt 0 ] || return 1
        sleep 0.05
    done
}

start_dump() {
    before=$(raw_all)
    candump -L vcan0 >"/out/$NAME.log" 2>"/out/$NAME.candump.err" &
    DUMP=$!
    # Record nothing until candump's socket is bound (tests/vm/README.md).
    wait_for 200 sh -c "[ \$(grep -Ec '^ +vcan0 +[0-9A-Fa-f]+ +[0-9A-Fa-f]+ .* raw\$' /proc/net/can/rcvlist_all) -gt $before ]" \
        || ev "candump did not bind"
    ev "candump started"
}

stop_dump() {
    sleep 0.2
    kill -TERM "$DUMP" 2>/dev/null
    wait "$DUMP" 2>/dev/null
}

# start_sim [HIL-SIM OPTIONS]...: hil-sim in the background, ready when its
# filter for valve_command (0x210) is installed. It stands for hardware, so
# it runs at nice -10 (renice; busybox has no nice): on the guest's one CPU it must not wait behind this
# script's own commands (candump, canplayer, sh).
start_sim() {
    hil-sim --iface vcan0 --clock wall --rig "$RIG" --command-timeout-ms "$SIM_TIMEOUT_MS" \
        "$@" >"/out/$NAME.sim.log" 2>&1 &
    SIM=$!
    renice -n -10 -p "$SIM" >/dev/null 2>&1 || ev "renice failed"
    wait_for 200 grep -Eq '^ +vcan0 +0*210 ' /proc/net/can/rcvlist_sff /proc/net/can/rcvlist_fil \
        || ev "hil-sim did not install its filter"
    ev "hil-sim started $*"
}

stop_sim() {
    kill -TERM "$SIM" 2>/dev/null
    wait "$SIM"
    echo $? >"/out/$NAME.sim.rc"
}

# servod_bg [SERVOD RUN OPTIONS]...: servod in the background (SERVOD=pid).
servod_bg() {
    servod run --iface vcan0 --config "$CFG" --record "/out/$NAME.csv" \
        --summary-json "/out/$NAME.json" "$@" >"/out/$NAME.servod.log" 2>&1 &
    SERVOD=$!
    ev "servod started $*"
}

servod_wait() {
    wait "$SERVOD"
    rc=$?
    echo "$rc" >"/out/$NAME.servod.rc"
    ev "servod exited $rc"
}

# wait_state STATE TRIES: until a controller_status (0x181) on the bus
# carries STATE (2-digit hex: 02 hold, 03 active, 04 fault), while servod runs.
wait_state() {
    n=$2
    while [ "$n" -gt 0 ] && kill -0 "$SERVOD" 2>/dev/null; do
        f=$(timeout 2 candump -L -n 1 vcan0,181:7FF 2>/dev/null | cut -d'#' -f2 | cut -c1-2)
        [ "$f" = "$1" ] && return 0
        n=$((n - 1))
    done
    return 1
}

# The latest SYNC counter on the bus, as a number (0 if none seen).
sync_counter() {
    h=$(timeout 2 candump -L -n 1 vcan0,080:7FF 2>/dev/null | cut -d'#' -f2 | cut -c1-2)
    [ -n "$h" ] || h=00
    printf '%d' "0x$h"
}

hex8() { printf '%02X' "$1"; }
# le32 N: a signed 32-bit integer as 8 hex digits, little-endian.
le32() {
    v=$1
    [ "$v" -lt 0 ] && v=$((v + 4294967296))
    printf '%02X%02X%02X%02X' $((v & 255)) $(((v >> 8) & 255)) $(((v >> 16) & 255)) $(((v >> 24) & 255))
}

send() {
    cansend vcan0 "$1"
    ev "sent $1"
}

# ---------------------------------------------------------------------------
# Scenarios

sc_step() {
    start_dump
    start_sim
    servod_bg --reference step:0.005@0.5 --duration-s 2
    servod_wait
    stop_sim
    stop_dump
}

sc_sine() {
    start_dump
    start_sim
    servod_bg --reference sine:0.002:2@0.5 --duration-s 3.5
    servod_wait
    stop_sim
    stop_dump
}

sc_sensor_loss() {
    start_dump
    # The sensor node goes silent 2 s after hil-sim starts (plant time is
    # wall time with --clock wall): servod is active by then.
    start_sim --silent-after-s 2.0 --silent-nodes sensor
    servod_bg --reference hold --duration-s 3.8
    servod_wait
    stop_sim
    stop_dump
}

sc_foreign() {
    start_dump
    start_sim
    servod_bg --reference hold --duration-s 4
    wait_state 03 40 || ev "servod not active"
    # Stale feedback needs a counter a few cycles old: the latest SYNC's
    # minus 5 (by the time the frames go out it is older still, well within
    # the 119 cycles that count as stale).
    c=$(sync_counter)
    old=$(((c + 240 - 1 - 5) % 240 + 1))
    # One canplayer process sends everything, 20 ms apart: a cansend per
    # frame would cost the guest a fork and exec each.
    t=0
    for f in \
        2A0#0102030405 2A0# 2A0#FFFFFFFFFFFFFFFF \
        123#00 555#DEADBEEF 7FF#01 \
        1A0#0102 190#0102030405060708 290#01 \
        190#40000000000001 1A0#0000000000 \
        00000190#0F00000000000001 1A0#R \
        "1A0#$(le32 12345)$(hex8 $old)" "1A0#$(le32 -12345)$(hex8 $old)" \
        "190#0F0000000000$(hex8 $old)" "1A0#$(le32 0)$(hex8 $old)" \
        "190#0F0000000000$(hex8 $old)"; do
        printf '(%d.%06d) vcan0 %s\n' $((100 + t / 1000000)) $((t % 1000000)) "$f"
        t=$((t + 20000))
    done >"/out/$NAME.inject.log"
    # What each injected frame is, and what servod should count it as (see
    # docs/e2e.md): 2A0 is 0x280 + sensor node, a TPDO2 the protocol does
    # not define, inside servod's kernel filter (unknown_id); 123, 555, 7FF
    # are outside it (the kernel drops them before servod); wrong lengths;
    # reserved status bit 6 and sync_counter 0 (malformed); a 29-bit frame
    # with a valve_status id and a remote frame; stale counters.
    ev "injecting (latest SYNC counter $c, stale counter $old)"
    canplayer -I "/out/$NAME.inject.log"
    ev "injected (canplayer exit $?)"
    servod_wait
    stop_sim
    stop_dump
}

sc_bus_setpoint() {
    start_dump
    start_sim
    # No --duration-s: stopped with SIGTERM after the last setpoint has had
    # time to settle.
    servod_bg --reference bus
    wait_state 03 40 || ev "servod not active"
    sleep 0.3
    # position_setpoint (0x301): int32 LE, 1e-7 m per count, absolute.
    send "301#$(le32 30000)"     # +3.0 mm
    sleep 1.0
    send "301#$(le32 -20000)"    # -2.0 mm
    sleep 1.0
    send "301#$(le32 5000)"      # +0.5 mm
    sleep 0.8
    kill -TERM "$SERVOD"
    servod_wait
    stop_sim
    stop_dump
}

sc_shutdown() {
    start_dump
    start_sim
    # A sine, so that the law commands a real offset current when SIGTERM
    # arrives; no --duration-s: only the signal stops it.
    servod_bg --reference sine:0.002:2@0.2
    wait_state 03 40 || ev "servod not active"
    sleep 0.8
    ev "SIGTERM"
    kill -TERM "$SERVOD"
    servod_wait
    sleep 0.5
    stop_sim
    stop_dump
}

sc_restart() {
    start_dump
    # hil-sim's default --fault-reset command: the valve latches its timeout
    # fault until a rising edge of the control word's reset bit (CiA 408),
    # which the restarted servod must send.
    start_sim --record "/out/$NAME.sim.csv"
    servod_bg --reference hold
    FIRST=$SERVOD
    wait_state 03 40 || ev "servod not active"
    sleep 0.5
    ev "SIGKILL"
    kill -KILL "$FIRST"
    wait "$FIRST" 2>/dev/null
    echo $? >"/out/$NAME.killed.rc"
    # Longer than hil-sim's receive timeout: the valve falls back to its
    # fail-safe (EMCY 0x8130 on the bus).
    sleep 0.8
    mv "/out/$NAME.csv" "/out/$NAME.first.csv" 2>/dev/null
    ev "restart"
    servod_bg --reference hold --duration-s 2.5
    servod_wait
    stop_sim
    stop_dump
}

sc_replay() {
    # The recorded excerpt in docs/ replayed with the command docs/e2e.md
    # gives; candump records it back.
    start_dump
    canplayer -I /etc/e2e/candump-step.log vcan0=vcan0
    echo $? >"/out/$NAME.canplayer.rc"
    ev "canplayer done"
    stop_dump
}

# ---------------------------------------------------------------------------

[ $# -gt 0 ] || set -- $ALL
note "clocksource $(cat /sys/devices/system/clocksource/clocksource0/current_clocksource 2>/dev/null), $(grep -c ^processor /proc/cpuinfo) CPU(s)"
for NAME in "$@"; do
    case " $ALL " in
        *" $NAME "*) ;;
        *) note "unknown scenario $NAME"; exit 2 ;;
    esac
    note "scenario $NAME at $(up) s"
    : >"/out/$NAME.events"
    ev "begin"
    "sc_$(echo "$NAME" | tr - _)"
    ev "end"
done
note "done at $(up) s"
exit 0
