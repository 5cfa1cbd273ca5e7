#!/usr/bin/env bash
# vcan-smoke.sh: hil-sim's SocketCAN shell on a real vcan0.
#
#   hil-sim/tests/vcan-smoke.sh [--keep] [--mode auto|native|vm]
#
# Builds hil-sim (release), then through tests/vm/run-on-vcan (a QEMU guest
# on this machine's root where the host kernel has no CAN) runs
# `hil-sim --iface vcan0 --clock sync`
# with a record file and an error frame scheduled, and plays the controller
# with cansend: 10 SYNCs each followed by a valve_command (ACTIVE, 10 mA),
# malformed frames (wrong length on 0x080 and 0x210, an unknown id),
# 23 more SYNCs without commands (the receive timeout trips on the 31st),
# a reset command. candump -L records the bus (error frames included). The
# host then checks, frame by frame:
#
#   * boot-up messages 0x710#00 and 0x720#00 before anything else;
#   * every SYNC k answered by 0x190 and 0x1A0 carrying k, and 0x290,
#     and nothing answered the malformed frames;
#   * the EMCY 0x8130 at SYNC 31, the EMCY 0x0000 after the reset;
#   * the error frame (or the EMCY that stands in for it, and the log line
#     saying why);
#   * the record file: one row per SYNC at k ms of plant time;
#   * hil-sim's closing counters: 2 wrong-length frames, 0 unknown ids
#     (the kernel filter dropped 0x123).
#
# Prints `N passed, N failed` last; exits 1 on any failure (outputs kept).
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
RUN=$REPO/tests/vm/run-on-vcan
KEEP=0
MODE=auto
while [ $# -gt 0 ]; do
    case $1 in
        --keep) KEEP=1; shift ;;
        --mode) MODE=$2; shift 2 ;;
        *) echo "usage: hil-sim/tests/vcan-smoke.sh [--keep] [--mode auto|native|vm]" >&2; exit 2 ;;
    esac
done
[ -x "$RUN" ] || { echo "vcan-smoke: $RUN is missing" >&2; exit 125; }

TARGET=${CARGO_TARGET_DIR:-$REPO/target}
echo "vcan-smoke: cargo build --release -p hil-sim (target dir $TARGET)"
(cd "$REPO" && cargo build --release -p hil-sim --locked --quiet)
BIN=$TARGET/release/hil-sim
[ -x "$BIN" ] || { echo "vcan-smoke: no binary at $BIN" >&2; exit 125; }

WORK=$(mktemp -d "${TMPDIR:-/tmp}/hil-sim-vcan-smoke.XXXXXX")
cleanup() {
    if [ "$KEEP" = 0 ]; then rm -rf -- "$WORK"; else echo "vcan-smoke: outputs kept in $WORK"; fi
}
trap cleanup EXIT

# The guest sees this machine's root: hil-sim and the replayed controller
# log are read in place ($1, $2).
cat >"$WORK/guest.sh" <<'EOF'
set -u
BIN=$1
CONTROLLER_LOG=$2
# Record everything, error frames too (error mask all ones).
candump -L 'vcan0,0:0,#FFFFFFFF' >$OUT/bus.log 2>$OUT/candump.err &
DUMP=$!
until grep -Eq '^ +vcan0 +[0-9A-Fa-f]+ +[0-9A-Fa-f]+ .* raw$' /proc/net/can/rcvlist_all; do sleep 0.05; done
# --nmt auto-start: cansend plays a controller that is no NMT master.
RUST_LOG=info "$BIN" --iface vcan0 --clock sync --nmt auto-start --record $OUT/record.csv \
    --error-frame-at-s 0.0055 >$OUT/hil-sim.log 2>&1 &
SIM=$!
# hil-sim is listening once its filter for the valve command is installed.
n=0
until grep -Eqs '^ +vcan0 +210 ' /proc/net/can/rcvlist_sff; do
    sleep 0.05
    n=$((n + 1))
    [ $n -lt 200 ] || { echo "hil-sim did not start" >&2; cat $OUT/hil-sim.log >&2; exit 3; }
done
cat /proc/net/can/rcvlist_sff >$OUT/rcvlist_sff.txt
hex() { printf '%02X' "$1"; }
pause() { sleep 0.02; }
k=1
while [ $k -le 10 ]; do
    cansend vcan0 "080#$(hex $k)"; pause
    # ACTIVE (0x0007), 10 mA = 10000 uA = 0x00002710, counter k.
    cansend vcan0 "210#070010270000$(hex $k)"; pause
    k=$((k + 1))
done
cansend vcan0 "080#"; pause            # SYNC with no data: wrong length
cansend vcan0 "210#0700"; pause        # command of 2 bytes: wrong length
cansend vcan0 "123#0102"; pause        # unknown id: dropped by the kernel filter
while [ $k -le 33 ]; do
    cansend vcan0 "080#$(hex $k)"; pause
    k=$((k + 1))
done
# Reset (R rising edge) with DISABLED | R, then SYNC 34.
cansend vcan0 "210#080000000000$(hex 33)"; pause
cansend vcan0 "080#$(hex 34)"; pause
sleep 0.3
kill -TERM $SIM
wait $SIM
echo "hil-sim exit $?" >$OUT/hil-sim.exit
sleep 0.2
kill -TERM $DUMP
wait $DUMP 2>/dev/null

# Phase 2: --clock wall, a 100 Hz controller replayed by canplayer (3 s),
# the sensor falls silent at 1.5 s.
candump -L vcan0 >$OUT/wall-bus.log 2>>$OUT/candump.err &
DUMP=$!
until grep -Eq '^ +vcan0 +[0-9A-Fa-f]+ +[0-9A-Fa-f]+ .* raw$' /proc/net/can/rcvlist_all; do sleep 0.05; done
RUST_LOG=info "$BIN" --iface vcan0 --clock wall --nmt auto-start --record $OUT/wall.csv --duration-s 4.5 \
    --command-timeout-ms 200 --silent-after-s 1.5 --silent-nodes sensor \
    >$OUT/hil-sim-wall.log 2>&1 &
SIM=$!
until grep -Eqs '^ +vcan0 +210 ' /proc/net/can/rcvlist_sff; do sleep 0.05; done
canplayer -I "$CONTROLLER_LOG"
wait $SIM
echo "hil-sim exit $?" >$OUT/hil-sim-wall.exit
sleep 0.2
kill -TERM $DUMP
wait $DUMP 2>/dev/null
exit 0
EOF

# A 100 Hz controller for phase 2 (in the repository's target dir: the
# guest's /tmp is its own): SYNC, then the command 0.2 ms later,
# ACTIVE at +1 mA (a tenth of the rated current) for 1 s, -1 mA for 1 s,
# +1 mA: the piston goes out about 20 mm, back, out.
CONTROLLER_LOG=$TARGET/vcan-smoke-controller-100hz.log
python3 - >"$CONTROLLER_LOG" <<'PY'
for k in range(300):
    t = 0.010 * k
    c = k % 240 + 1
    i = 1000 if (k // 100) % 2 == 0 else -1000
    cur = (i & 0xFFFFFFFF).to_bytes(4, "little").hex().upper()
    print(f"({t:.6f}) vcan0 080#{c:02X}")
    print(f"({t + 0.0002:.6f}) vcan0 210#0700{cur}{c:02X}")
PY

echo "vcan-smoke: running the guest"
# --realtime: the guest emulates real time (hil-sim --clock wall, heartbeats).
"$RUN" --realtime --mode "$MODE" --out "$WORK/out" --timeout-s 180 -- "$WORK/guest.sh" "$BIN" "$CONTROLLER_LOG"
OUT=$WORK/out

PASSED=0
FAILED=0
pass() { PASSED=$((PASSED + 1)); echo "PASS $1"; }
fail() { FAILED=$((FAILED + 1)); KEEP=1; echo "FAIL $1: $2"; }
check() { # NAME CONDITION-COMMAND...
    local name=$1
    shift
    if "$@"; then pass "$name"; else fail "$name" "$*"; fi
}

LOG=$OUT/bus.log
# Frames as "ID#DATA", in order.
awk '{print $3}' "$LOG" >"$WORK/frames.txt"
check "hil-sim exited cleanly" grep -q '^hil-sim exit 0$' "$OUT/hil-sim.exit"
check "boot-up messages first" test "$(head -n 2 "$WORK/frames.txt" | sort | tr '\n' ' ')" = "710#00 720#00 "

# Every SYNC k is followed (before the next SYNC) by 190 and 1A0 with k and
# by 290.
python3 - "$WORK/frames.txt" >"$WORK/sync-check.txt" <<'PY'
import sys
frames = [l.strip() for l in open(sys.argv[1]) if l.strip()]
errors = []
answered = 0
i = 0
while i < len(frames):
    f = frames[i]
    if f.startswith("080#"):
        data = f[4:]
        j = i + 1
        block = []
        while j < len(frames) and not frames[j].startswith("080#"):
            block.append(frames[j])
            j += 1
        ids = [b.split("#")[0] for b in block]
        if len(data) != 2:
            if any(x in ids for x in ("190", "1A0", "290")):
                errors.append(f"malformed SYNC {f!r} was answered: {block}")
        else:
            k = data
            st = [b for b in block if b.startswith("190#")]
            ap = [b for b in block if b.startswith("1A0#")]
            pr = [b for b in block if b.startswith("290#")]
            if len(st) != 1 or len(ap) != 1 or len(pr) != 1:
                errors.append(f"SYNC {k}: answers {block}")
            elif st[0][-2:] != k or ap[0][-2:] != k:
                errors.append(f"SYNC {k}: counters {st[0]} {ap[0]}")
            elif len(st[0]) != 4 + 14 or len(ap[0]) != 4 + 10 or len(pr[0]) != 4 + 12:
                errors.append(f"SYNC {k}: lengths {block}")
            else:
                answered += 1
        i = j
    else:
        i += 1
print(f"answered {answered}")
for e in errors:
    print(e)
PY
check "34 SYNCs answered with their counters" grep -qx 'answered 34' "$WORK/sync-check.txt"
check "no malformed SYNC answered, no counter wrong" test "$(wc -l <"$WORK/sync-check.txt")" -eq 1
# EMCY 0x8130 (30 81), register generic|communication (0x11) in the block of SYNC 31 (0x1F).
check "receive-timeout EMCY at SYNC 31" \
    sh -c "awk '/^080#1F$/{b=1;next} /^080#/{b=0} b' '$WORK/frames.txt' | grep -qx '090#3081110000000000'"
check "exactly one timeout EMCY" test "$(grep -c '^090#3081' "$WORK/frames.txt")" -eq 1
check "EMCY 0x0000 after the reset" grep -qx '090#0000000000000000' "$WORK/frames.txt"
# Status word FAULT (0x0010) from SYNC 31 to 33, then READY (0x0008) after the reset.
check "status FAULT at SYNC 32" grep -Eqx '190#1000.{8}20' <(grep '^190#' "$WORK/frames.txt" | sed -n 32p)
check "status READY after the reset" grep -Eqx '190#0800.{8}22' <(grep '^190#' "$WORK/frames.txt" | sed -n 34p)
check "status ACTIVE while commanded" grep -q '^190#0F00\|^190#2F00' <(grep '^190#' "$WORK/frames.txt" | sed -n 5p)
if grep -Eq '^2000020[4C]#' "$WORK/frames.txt"; then
    pass "error frame on the bus (vcan passes a raw socket's CAN_ERR_FLAG frame)"
    echo "     $(grep -E '^2000020[4C]#' "$WORK/frames.txt" | head -n 1)"
    check "no EMCY stand-in" sh -c "! grep -q 'refused the error frame' '$OUT/hil-sim.log'"
else
    check "EMCY 0x8120 instead of the refused error frame" grep -qx '090#2081110000000000' "$WORK/frames.txt"
    check "the refusal is logged" grep -q 'refused the error frame' "$OUT/hil-sim.log"
fi
check "record file: header + 34 rows" test "$(wc -l <"$OUT/record.csv")" -eq 35
check "record file: plant time 34 ms at SYNC 34" grep -q '^0.034000000,34,' "$OUT/record.csv"
check "record file: ACTIVE at 10 mA" grep -q '^0.005000000,5,1e-2,.*,1,active$' "$OUT/record.csv"
check "counters: 2 wrong-length frames" grep -q 'wrong_length=2' "$OUT/hil-sim.log"
check "counters: no unknown id got past the kernel filter" grep -q 'unknown_id=0' "$OUT/hil-sim.log"
check "counters: one timeout" grep -q 'timeouts=1' "$OUT/hil-sim.log"
check "fault logged when it started" grep -q 'fault: CAN error frame injected' "$OUT/hil-sim.log"
# Heartbeats every 100 ms (wall time, whatever the clock): the mean interval
# of the valve's within 10 %, none beyond 150 ms (the guest is emulated).
python3 - "$LOG" >"$WORK/heartbeats.txt" <<'PY'
import sys
t = [float(l.split()[0].strip("()")) for l in open(sys.argv[1]) if l.split()[2] == "710#05"]
d = [b - a for a, b in zip(t, t[1:])]
print(f"{len(d)} {sum(d) / len(d):.4f} {max(d):.4f}")
PY
read -r n mean worst <"$WORK/heartbeats.txt"
echo "     heartbeats: $n intervals, mean $mean s, longest $worst s"
check "heartbeats every 100 ms" awk -v n="$n" -v m="$mean" -v w="$worst" \
    'BEGIN { exit !(n >= 5 && m > 0.09 && m < 0.11 && w < 0.15) }'

# Phase 2, --clock wall.
WLOG=$OUT/wall-bus.log
check "wall: hil-sim exited cleanly at --duration-s" grep -q '^hil-sim exit 0$' "$OUT/hil-sim-wall.exit"
check "wall: --duration-s logged" grep -q 'duration-s reached' "$OUT/hil-sim-wall.log"
python3 - "$OUT/wall.csv" "$WLOG" >"$WORK/wall-check.txt" <<'PY'
import sys
rows = [l.split(",") for l in open(sys.argv[1]).read().splitlines()[1:]]
t = [float(r[0]) for r in rows]
bus = [l.split() for l in open(sys.argv[2]) if l.strip()]
t0 = float(bus[0][0].strip("()"))          # the boot-up message
syncs = [float(b[0].strip("()")) - t0 for b in bus if b[2].startswith("080#")]
n = min(len(t), len(syncs))
# Plant time at each SYNC against the SYNC's bus time since boot-up: the
# same rate (no drift), and off by the start-up offset plus the guest's
# processing latency only.
d = sorted(a - b for a, b in zip(t[:n], syncs[:n]))
lag = max(abs(x - d[n // 2]) for x in d)
rate = (t[n - 1] - t[0]) / (syncs[n - 1] - syncs[0])
increasing = all(b > a for a, b in zip(t, t[1:])) and abs(rate - 1) < 0.01
sensor = [float(b[0].strip("()")) - t0 for b in bus if b[2].split("#")[0] in ("1A0", "720")]
valve = [float(b[0].strip("()")) - t0 for b in bus if b[2].split("#")[0] == "190"]
print(len(t), f"{lag:.4f}", int(increasing), f"{max(sensor):.3f}", f"{max(valve):.3f}")
PY
read -r rows lag increasing last_sensor last_valve <"$WORK/wall-check.txt"
echo "     wall: $rows SYNCs, plant time at the rate of bus time, within $lag s of its median offset, sensor last heard at $last_sensor s, valve at $last_valve s"
check "wall: every replayed SYNC recorded" test "$rows" -eq 300
check "wall: plant time follows the wall clock" awk -v l="$lag" -v i="$increasing" 'BEGIN { exit !(i == 1 && l < 0.25) }'
check "wall: the sensor falls silent at 1.5 s, the valve goes on" \
    awk -v s="$last_sensor" -v v="$last_valve" 'BEGIN { exit !(s < 1.55 && v > 2.5) }'
# No receive timeout while the 100 Hz commands come (200 ms allowed for the
# emulated guest's jitter); one after the replay ends, on the timer alone.
check "wall: the one receive timeout comes after the replay" python3 -c '
import re, sys
log = open(sys.argv[1]).read()
trips = [float(t) for t in re.findall(r"receive timeout: FAULT.*time_s=([0-9.]+)", log)]
sys.exit(not (len(trips) == 1 and trips[0] > 3.0 and "timeouts=1" in log))' "$OUT/hil-sim-wall.log"
check "wall: the piston moved and came back" python3 -c '
import sys
rows = [l.split(",") for l in open(sys.argv[1]).read().splitlines()[1:]]
x = [float(r[4]) for r in rows]
out = max(x[:100])
sys.exit(not (out > 0.015 and min(x[100:200]) < out - 0.015 and max(x[200:]) > 0.015))' "$OUT/wall.csv"
check "wall: silence logged" grep -q 'fault: nodes fall silent' "$OUT/hil-sim-wall.log"

echo "--- hil-sim.log"
sed 's/^/    /' "$OUT/hil-sim.log"
echo "$PASSED passed, $FAILED failed"
[ "$FAILED" -eq 0 ]
