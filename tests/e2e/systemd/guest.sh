#!/bin/sh
# The guest half of tests/e2e/systemd/run (docs/e2e.md "servod under systemd"):
# runs under a real systemd (tests/vm/run-on-vcan --systemd), as root, in the
# guest's writable overlay. Installs servod and hil-sim as README "Install as
# a service" tells a user to, then checks the unit. Every check prints
# "ok NAME" or "FAIL NAME: why"; the exit status is the number of failures.
# Usage: guest.sh REPO
set -u
REPO=$1
FAILS=0
ok() { echo "ok $1"; }
fail() { echo "FAIL $1: $2"; FAILS=$((FAILS + 1)); }
show() { systemctl show -p "$2" --value "$1"; }
# Condition-based wait: until COMMAND succeeds, at most N tries 0.2 s apart.
wait_for() { n=$1; shift; while [ "$n" -gt 0 ]; do "$@" && return 0; n=$((n - 1)); sleep 0.2; done; return 1; }
t0=$(cut -d' ' -f1 /proc/uptime)
el() { awk -v a="$t0" -v b="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN { printf "%.1f", b - a }'; }
finish() {
    journalctl --no-pager -o short-monotonic -u servod -u hil-sim >"$OUT/journal.txt" 2>&1
    echo "checks done in $(el) s, $FAILS failed"
    exit "$FAILS"
}

# --- install, as README "Install as a service" (vcan0 from the harness) ---
install -m 755 "$REPO/target/release/servod" "$REPO/target/release/hil-sim" /usr/local/bin/
useradd --system --no-create-home servod
install -d /etc/servod
install -m 644 "$REPO/tests/e2e/servod-vm.toml" /etc/servod/servod.toml
install -m 644 "$REPO/tests/e2e/rig-vm.toml" /etc/servod/rig-vm.toml
# "set --iface vcan0 in servod's unit" (README: a bench without a rig)
sed 's/--iface can-servo/--iface vcan0/' "$REPO/udev/servod.service" >/etc/systemd/system/servod.service
cp "$REPO/udev/hil-sim.service" /etc/systemd/system/
systemctl daemon-reload
echo "installed in $(el) s"

systemctl start hil-sim || fail hil-sim-start "systemctl start hil-sim"
# hil-sim ready: its filter for valve_command (0x210) is installed.
filter_210() { cat /proc/net/can/rcvlist_sff /proc/net/can/rcvlist_fil | grep -Eq '^ +vcan0 +0*210 '; }
if wait_for 150 filter_210; then ok hil-sim-ready
else fail hil-sim-ready "no filter on 0x210"; cat /proc/net/can/rcvlist_sff /proc/net/can/rcvlist_fil; fi

# --- readiness: Type=notify, start returns after READY=1 ---
ts=$(el)
if systemctl start servod; then
    echo "servod started in $(awk -v a="$ts" -v b="$(el)" 'BEGIN { printf "%.1f", b - a }') s"
else
    fail start "systemctl start servod failed"; systemctl status --no-pager servod; finish
fi
state=$(show servod ActiveState)/$(show servod SubState)
[ "$state" = active/running ] && ok active || fail active "ActiveState/SubState $state"
status_text=$(show servod StatusText)
echo "StatusText: $status_text"
# Ready after the first consistent feedback: the state is past init, in
# the one-line form of `servod ctl status` from READY=1 on.
case $status_text in
    hold\;*|active\;*) ok status-text ;;
    *) fail status-text "StatusText '$status_text' at readiness" ;;
esac
PID=$(show servod MainPID)
echo "MainPID $PID"
servod ctl status >"$OUT/status-root.txt" 2>&1
servod ctl --json status >"$OUT/status-root.json" 2>&1
cat "$OUT/status-root.txt"

# --- User=servod, the loop thread in SCHED_FIFO ---
uid=$(awk '/^Uid:/ { print $2 }' "/proc/$PID/status")
[ "$uid" = "$(id -u servod)" ] && ok user-servod || fail user-servod "uid $uid, servod is $(id -u servod)"
fifo=""
for t in /proc/"$PID"/task/*; do
    line=$(chrt -p "${t##*/}" 2>/dev/null | tr '\n' ' ')
    echo "task ${t##*/} $(cat "$t/comm"): $line"
    case $line in *SCHED_FIFO*) fifo="$fifo ${t##*/}" ;; esac
done
[ -n "$fifo" ] && ok sched-fifo || fail sched-fifo "no task of $PID in SCHED_FIFO"

# --- the control socket: the group servod reaches it, others do not ---
ls -ld /run/servod /run/servod/control.sock
useradd --no-create-home -N -G servod servod-op
if runuser -u servod-op -- servod ctl status >"$OUT/status-operator.txt" 2>&1; then ok socket-group
else fail socket-group "$(cat "$OUT/status-operator.txt")"; fi
if runuser -u nobody -- servod ctl status >"$OUT/status-nobody.txt" 2>&1; then
    fail socket-others "nobody reached the socket"
else echo "nobody: $(cat "$OUT/status-nobody.txt")"; ok socket-others; fi

# --- systemctl reload (SIGHUP) applies a changed config ---
# The gain is bounded by the phase the transport delay may take (K_p 0.10,
# not 1/(4 zeta^2 T_v)): a smaller budget gives a smaller gain.
gain() { servod ctl --json status | grep -o '"gain_a_per_m":[0-9.e+-]*' | cut -d: -f2; }
g0=$(gain)
sed -i 's/^\[control\]$/[control]\ndelay_phase_budget_rad = 0.2/' /etc/servod/servod.toml
systemctl reload servod || fail reload "systemctl reload failed"
if wait_for 100 sh -c 'journalctl -u servod --no-pager | grep -q "reload (SIGHUP)"'; then
    journalctl -u servod --no-pager | grep "reload (SIGHUP)"
    g1=$(gain)
    echo "gain $g0 -> $g1 A/m"
    if [ -n "$g1" ] && [ "$g1" != "$g0" ]; then ok reload; else fail reload "gain $g0 -> '$g1' A/m"; fi
else fail reload "no 'reload (SIGHUP)' in the journal"; fi
[ "$(show servod MainPID)" = "$PID" ] || fail reload-same-pid "MainPID changed on reload"

# --- the watchdog restarts a stopped daemon ---
ts=$(el)
kill -STOP "$PID"
restarted() { p=$(show servod MainPID); [ "$p" != 0 ] && [ "$p" != "$PID" ] && [ "$(show servod ActiveState)" = active ]; }
if wait_for 300 restarted; then
    NEWPID=$(show servod MainPID)
    echo "restarted in $(awk -v a="$ts" -v b="$(el)" 'BEGIN { printf "%.1f", b - a }') s: MainPID $(show servod MainPID), NRestarts $(show servod NRestarts)"
    journalctl -u servod --no-pager | grep -q "Watchdog timeout" && ok watchdog || fail watchdog "restarted, but no 'Watchdog timeout' in the journal"
else NEWPID=none; fail watchdog "no new MainPID: $(show servod MainPID) $(show servod ActiveState)"; fi

# --- systemctl stop: the ramp-down, exit 0 ---
systemctl stop servod
r="$(show servod Result) $(show servod ExecMainCode) $(show servod ExecMainStatus)"
echo "after stop: Result ExecMainCode ExecMainStatus = $r"
# ExecMainCode 1 = CLD_EXITED
[ "$r" = "success 1 0" ] && ok stop || fail stop "$r"
if journalctl -u servod --no-pager | grep -q "servod\[$NEWPID\]: SIGTERM: ramping the current down"; then
    ok stop-ramp-down
else fail stop-ramp-down "no ramp-down of $NEWPID in the journal"; fi
finish
