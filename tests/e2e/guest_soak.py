"""The soak on real vcan (docs/reliability.md "Soak"), in the guest:
registered into tests/e2e/guest.py by `register(globals())`, it uses its
Scenario (candump, hil-sim, servod as processes).

  soak   servod (NMT master, `can.recover = "reset"`, `--reference bus`)
         follows a slow sine of absolute position setpoints (0x301, every
         50 ms from this script: 2 mm at 0.5 Hz, so that the faults'
         disturbances do not add up as they would with a reference
         relative to each activation) against hil-sim for SOAK_S seconds
         of episodes (default 45: every kind once) drawn
         from SOAK_SEED (default 7): every 3-4 s one fault of a kind, each
         kind once in a shuffled order first, then drawn with bus off twice
         as likely. hil-sim injects the error frames of every class as the
         kernel reports them (bus off followed by its restart 0.1-1 s later,
         warning and error passive by error active), a node's own reset
         (valve or sensor, a supply dip) and, once in the middle, a babbling
         node at 50 % load; this script blocks the interface's transmit
         queue for 150 ms (tc: ENOBUFS). An operator resets servod
         (SIGUSR2) 50-500 ms (drawn) after each fault it sees on the bus,
         and again every 0.5 s while the fault stays (a reset while the bus
         is off or a node is being re-configured does not clear it).

It writes soak.plan (one line per episode: wall time, kind, detail; the
schedule's seed and length first) and, in soak.events, servod's resident
set after the warm-up and at the end (`rss_kib=`). evaluate_soak.py judges.
"""

import math
import os
import random
import signal
import struct
import subprocess
import time

import can

# The kinds of one episode: the error-frame classes hil-sim injects (but
# those that only follow another), a node's own reset, transmit drops.
ERROR_KINDS = ["warning", "error-passive", "bus-off", "no-ack", "protocol", "lost-arbitration",
               "tx-timeout", "rx-overflow", "tx-overflow"]
KINDS = ERROR_KINDS + ["valve-reset", "sensor-reset", "enobufs"]
FOLLOW = {"bus-off": "restarted", "warning": "error-active", "error-passive": "error-active"}
# Sim (= wall, --clock wall) time of hil-sim at which the first episode
# comes: servod must be active by then (the boot sequence takes 1-3 s in
# the guest).
FIRST_S = 12.0
SPACING_S = (3.0, 4.0)
ENOBUFS_S = 0.15
# The absolute reference: position_setpoint (0x301, int32 LE x 1e-7 m).
SETPOINT, SETPOINT_M, SETPOINT_HZ, SETPOINT_EVERY_S = 0x301, 0.002, 0.5, 0.05
STATE_FAULT = 4


def plan(seed, seconds):
    """The episodes of `seconds`: [(sim_s, kind, follow_s)], and the babble
    (at_s, duration_s) somewhere in the middle."""
    rnd = random.Random(seed)
    first = KINDS[:]
    rnd.shuffle(first)
    drawn = KINDS + ["bus-off"]
    babble_at = FIRST_S + rnd.uniform(0.3, 0.7) * seconds
    babble = (babble_at, rnd.uniform(0.2, 1.0))
    episodes = []
    t = FIRST_S
    while t < FIRST_S + seconds:
        # No episode from 1 s before the babble to 2 s after it.
        if babble[0] - 1.0 <= t < babble[0] + babble[1] + 2.0:
            t = babble[0] + babble[1] + 2.0
            continue
        kind = first.pop() if first else rnd.choice(drawn)
        follow = rnd.uniform(0.1, 1.0) if kind in FOLLOW else None
        episodes.append((t, kind, follow))
        t += rnd.uniform(*SPACING_S)
    return episodes, babble, rnd


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


def register(g):
    """Adds sc_soak to tests/e2e/guest.py's globals `g`; returns its name."""
    ctrl_status = g["CTRL_STATUS"]

    def sc_soak(s):
        seed = int(os.environ.get("SOAK_SEED", "7"))
        seconds = float(os.environ.get("SOAK_S", "45"))
        episodes, babble, rnd = plan(seed, seconds)
        sim_opts = ["--babble", f"0.5@{babble[0]:.3f}:{babble[1]:.3f}"]
        for t, kind, follow in episodes:
            if kind in ERROR_KINDS:
                sim_opts += ["--error-frame", f"{kind}@{t:.3f}"]
                if follow is not None:
                    sim_opts += ["--error-frame", f"{FOLLOW[kind]}@{t + follow:.3f}"]
            elif kind.endswith("-reset"):
                sim_opts += ["--node-reset", f"{kind.removesuffix('-reset')}@{t:.3f}"]
        with s.bus(*sim_opts):
            # hil-sim's clock (--clock wall) starts with its process: the
            # plan's wall times count from just before it was started.
            sim_start = s.sim_started_wall
            with open(s.path("plan"), "w") as f:
                f.write(f"seed {seed} seconds {seconds:.1f} sim_start {sim_start:.6f}\n")
                f.write(f"{sim_start + babble[0]:.6f} babble {babble[1]:.3f}\n")
                for t, kind, follow in episodes:
                    f.write(f"{sim_start + t:.6f} {kind} {'' if follow is None else f'{follow:.3f}'}\n")
            s.start_servod("--reference", "bus")
            s.wait_active()
            if time.time() > sim_start + FIRST_S - 1.0:
                s.ev(f"servod active only {time.time() - sim_start:.1f} s after hil-sim started, "
                     f"later than the first episode at {FIRST_S} s")
            # The warm-up: a few seconds active before the resident set counts.
            time.sleep(max(0.0, sim_start + FIRST_S - 1.0 - time.time()))
            s.ev(f"rss_kib={rss_kib(s.servod.pid)} warm")
            end = sim_start + FIRST_S + seconds + 4.0
            enobufs = [sim_start + t for t, kind, _ in episodes if kind == "enobufs"]
            operate(s, rnd, end, enobufs)
            s.ev(f"rss_kib={rss_kib(s.servod.pid)} end")
            s.stop_servod()

    def operate(s, rnd, end, enobufs):
        """The operator until `end` (wall): a reset 50-500 ms after servod is
        seen in fault, again every 0.5 s while it stays; the transmit
        blocks at their times."""
        watch = [{"can_id": ctrl_status, "can_mask": 0x7FF, "extended": False}]
        fault_since = reset_at = None
        t0, next_setpoint = time.time(), 0.0
        with can.Bus(channel="vcan0", interface="socketcan", can_filters=watch) as bus, \
                can.Bus(channel="vcan0", interface="socketcan", can_filters=g["SEND_ONLY"]) as out:
            while time.time() < end and s.servod.poll() is None:
                if enobufs and time.time() >= enobufs[0]:
                    enobufs.pop(0)
                    block(s)
                if time.time() >= next_setpoint:
                    next_setpoint = time.time() + SETPOINT_EVERY_S
                    counts = round(SETPOINT_M * math.sin(2 * math.pi * SETPOINT_HZ * (time.time() - t0)) / 1e-7)
                    try:
                        out.send(g["std"](SETPOINT, struct.pack("<i", counts)))
                    except can.CanError:
                        pass  # the transmit block: ENOBUFS for this script too
                m = bus.recv(timeout=0.05)
                now = time.time()
                if m is None or m.data[:1] != bytes([STATE_FAULT]):
                    if m is not None:
                        fault_since = reset_at = None
                    continue
                if fault_since is None:
                    fault_since = now
                    reset_at = now + rnd.uniform(0.05, 0.5)
                    s.ev(f"fault {int.from_bytes(m.data[1:3], 'little'):#06x} seen wall={now:.6f}")
                if now >= reset_at:
                    s.servod.send_signal(signal.SIGUSR2)
                    s.ev(f"SIGUSR2 wall={now:.6f}")
                    reset_at = now + 0.5

    def block(s):
        rc = subprocess.call(["tc", "qdisc", "replace", "dev", "vcan0", "root", "pfifo", "limit", "0"])
        s.ev(f"tc qdisc pfifo limit 0: rc {rc} wall={time.time():.6f}")
        time.sleep(ENOBUFS_S)
        rc = subprocess.call(["tc", "qdisc", "del", "dev", "vcan0", "root"])
        s.ev(f"tc qdisc del: rc {rc} wall={time.time():.6f}")

    g.update(sc_soak=sc_soak)
    return ["soak"]
