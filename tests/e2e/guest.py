#!/usr/bin/env python3
"""The end-to-end scenarios on a real vcan0 (docs/e2e.md).

Run by tests/e2e/run through tests/vm/run-on-vcan (a QEMU guest on this
machine's own root, or a private network namespace where the kernel has
CAN): `python3 guest.py REPO TARGET_DIR [SCENARIO]...`. It starts candump, hil-sim and
servod as processes and drives the bus itself with python-can (the foreign
frames, the setpoints, the controller state it waits for). Every judgement
is made afterwards on the host (tests/e2e/evaluate.py) from what this
leaves in $OUT (written to the guest's tmpfs while a scenario runs, where a
write costs less than over 9p, and copied when it ends):

  NAME.log          candump -L of the whole scenario
  NAME.csv          servod --record (one row per cycle)
  NAME.json         servod --summary-json
  NAME.servod.log   servod's output, NAME.servod.rc its exit status
  NAME.sim.log      hil-sim's log (restart also: NAME.sim.csv, its --record)
  NAME.inject.log   foreign: the injected frames, candump -L format
  NAME.events       what the script did when (guest uptime, s; `wall=` the
                    wall time of candump's timestamps where a check needs it)

servod is the NMT master (servod-vm.toml `[canopen] manage = true`) and
hil-sim's nodes boot pre-operational (`--nmt pre-operational`): every
scenario with servod begins with the boot sequence.
"""

import contextlib
import os
import shutil
import signal
import struct
import subprocess
import sys
import time

import can

REPO = sys.argv[1]
OUT = os.environ["OUT"]
WORK = "/tmp/e2e"
E2E = os.path.join(REPO, "tests/e2e")
TARGET = sys.argv[2]
SERVOD = os.path.join(TARGET, "release/servod")
HILSIM = os.path.join(TARGET, "release/hil-sim")
CFG = os.path.join(E2E, "servod-vm.toml")
RIG = os.path.join(E2E, "rig-vm.toml")
# hil-sim's receive timeout: longer than any stall of the loop in the guest
# (servod-vm.toml tolerates 500 ms without feedback). evaluate.py reads it.
SIM_TIMEOUT_MS = 250
ALL = ["step", "sine", "sensor-loss", "foreign", "bus-setpoint", "shutdown", "restart", "replay",
       "node-reset"]
NMT, SYNC, CTRL_STATUS, SETPOINT = 0x000, 0x080, 0x181, 0x301
STATE_ACTIVE, STATE_FAULT = 3, 4
VALVE = 0x10
NMT_START, NMT_RESET_NODE = 0x01, 0x81
# A filter for a bus that only sends: extended id 0, never on the bus (an
# empty list would mean every frame to python-can).
SEND_ONLY = [{"can_id": 0, "can_mask": 0x1FFFFFFF, "extended": True}]


def up():
    with open("/proc/uptime") as f:
        return float(f.read().split()[0])


class Scenario:
    def __init__(self, name):
        self.name = name
        self.events = open(self.path("events"), "w", buffering=1)
        self.dump = self.sim = self.servod = None

    def path(self, ext):
        return os.path.join(WORK, f"{self.name}.{ext}")

    def close(self):
        self.events.close()
        for f in os.listdir(WORK):
            shutil.move(os.path.join(WORK, f), OUT)

    def ev(self, text):
        self.events.write(f"{up():.2f} {text}\n")

    # -- processes -----------------------------------------------------

    def start_dump(self):
        before = raw_receivers()
        # Every frame and every error frame (error mask all classes).
        self.dump = subprocess.Popen(["candump", "-L", "vcan0,0:0,#FFFFFFFF"], stdout=open(self.path("log"), "w"),
                                     stderr=open(self.path("candump.err"), "w"))
        # Record nothing until candump's socket is bound (tests/vm/README.md).
        if not wait_for(lambda: raw_receivers() > before):
            self.ev("candump did not bind")
        self.ev("candump started")

    def stop_dump(self):
        time.sleep(0.2)
        self.dump.terminate()
        self.dump.wait()

    def start_sim(self, *opts, rig=RIG, nmt="pre-operational", clock=("--clock", "wall"),
                  command_id=0x210):
        """hil-sim, ready when its filter for the valve's command
        (`command_id`: valve_command 0x210, valve_command_fd with --fd) is
        installed. It stands for hardware, so it runs at nice -10: on the
        guest's one CPU it must not wait behind this script. Its nodes boot
        pre-operational and wait for servod's NMT start, as CiA 301 devices
        do (unless `nmt` says otherwise)."""
        self.sim_started_wall = time.time()
        self.sim = subprocess.Popen(
            [HILSIM, "--iface", "vcan0", *clock, "--rig", rig, "--nmt", nmt,
             "--command-timeout-ms", str(SIM_TIMEOUT_MS), *opts],
            stdout=open(self.path("sim.log"), "w"), stderr=subprocess.STDOUT)
        os.setpriority(os.PRIO_PROCESS, self.sim.pid, -10)
        if not wait_for(lambda: filter_installed(command_id)):
            self.ev("hil-sim did not install its filter")
        self.ev("hil-sim started " + " ".join(opts))

    def stop_sim(self):
        self.sim.terminate()
        write(self.path("sim.rc"), exit_status(self.sim.wait()))

    @contextlib.contextmanager
    def bus(self, *sim_opts):
        """candump recording and hil-sim (with sim_opts) running."""
        self.start_dump()
        self.start_sim(*sim_opts)
        yield
        self.stop_sim()
        self.stop_dump()

    def start_servod(self, *opts, record=None):
        """record: the --record file (default NAME.csv; False: none)."""
        recording = [] if record is False else ["--record", record or self.path("csv")]
        self.servod = subprocess.Popen(
            [SERVOD, "run", "--iface", "vcan0", "--config", CFG, *recording,
             "--summary-json", self.path("json"), *opts],
            stdout=open(self.path("servod.log"), "w"), stderr=subprocess.STDOUT)
        self.ev("servod started " + " ".join(opts))

    def run_servod(self, *opts):
        """servod with opts (a --duration-s among them), to its exit."""
        self.start_servod(*opts)
        self.wait_servod()

    def active_servod(self, settle_s, *opts):
        """servod with opts, active on the bus, then settle_s more."""
        self.start_servod(*opts)
        self.wait_active()
        time.sleep(settle_s)

    def wait_servod(self):
        rc = exit_status(self.servod.wait())
        write(self.path("servod.rc"), rc)
        self.ev(f"servod exited {rc}")

    def stop_servod(self):
        """SIGTERM (servod ramps the current down), then its exit status."""
        self.ev("SIGTERM")
        self.servod.terminate()
        self.wait_servod()

    def wait_active(self, timeout_s=40.0):
        """Until a controller_status (0x181) on the bus says active."""
        with can.Bus(channel="vcan0", interface="socketcan",
                     can_filters=[{"can_id": CTRL_STATUS, "can_mask": 0x7FF, "extended": False}]) as bus:
            if not self.wait_frame(bus, lambda m: m.data[:1] == bytes([STATE_ACTIVE]), timeout_s):
                self.ev("servod not active")

    def reconfigured_then_reset(self, fault_timeout_s, reset=None):
        """A node reset while servod runs: with the NMT and controller_status
        frames watched (`reset(bus)` first, when the test resets the node
        itself), until servod faults and starts the valve again after
        re-configuring it; then, after 0.6 s still in fault, the operator's
        reset (SIGUSR2), active again, and SIGTERM."""
        watch = [{"can_id": CTRL_STATUS, "can_mask": 0x7FF, "extended": False},
                 {"can_id": NMT, "can_mask": 0x7FF, "extended": False}]
        with can.Bus(channel="vcan0", interface="socketcan", can_filters=watch) as bus:
            if reset is not None:
                reset(bus)
            fault = lambda m: m.arbitration_id == CTRL_STATUS and m.data[:1] == bytes([STATE_FAULT])
            if self.wait_frame(bus, fault, fault_timeout_s):
                self.ev("servod in fault")
            else:
                self.ev("servod did not fault")
            start = bytes([NMT_START, VALVE])
            if self.wait_frame(bus, lambda m: m.arbitration_id == NMT and bytes(m.data) == start, 10.0):
                self.ev(f"NMT start node {VALVE:#04x} (re-configured)")
            else:
                self.ev("no NMT start after the reset")
        # Re-configured, but no operator reset yet: the loop stays in fault.
        time.sleep(0.6)
        self.ev(f"SIGUSR2 wall={time.time():.6f}")
        self.servod.send_signal(signal.SIGUSR2)
        self.wait_active(timeout_s=10.0)
        self.ev("active again")
        time.sleep(0.6)
        self.stop_servod()

    def wait_frame(self, bus, pred, timeout_s):
        """Until a frame on `bus` satisfies pred (False: timeout, or servod
        exited)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and self.servod.poll() is None:
            m = bus.recv(timeout=min(1.0, max(0.01, end - time.monotonic())))
            if m is not None and pred(m):
                return True
        return False


def receivers(path):
    """(can_id, mask) of the raw sockets on vcan0 in /proc/net/can/PATH."""
    with open(f"/proc/net/can/{path}") as f:
        rows = [l.split() for l in f]
    return [(int(r[1], 16), int(r[2], 16)) for r in rows if r[:1] == ["vcan0"] and r[-1] == "raw"]


def raw_receivers():
    """Receivers on vcan0 that take every frame (candump without a filter)."""
    return len(receivers("rcvlist_all"))


def filter_installed(can_id):
    return any(i == can_id for i, _ in receivers("rcvlist_sff") + receivers("rcvlist_fil"))


def wait_for(cond, tries=200):
    for _ in range(tries):
        if cond():
            return True
        time.sleep(0.05)
    return False


def exit_status(rc):
    """As a shell reports it: 128 + N for a death by signal N."""
    return 128 - rc if rc < 0 else rc


def write(path, value):
    with open(path, "w") as f:
        f.write(f"{value}\n")


def latest_sync_counter():
    with can.Bus(channel="vcan0", interface="socketcan",
                 can_filters=[{"can_id": SYNC, "can_mask": 0x7FF, "extended": False}]) as bus:
        m = bus.recv(timeout=2.0)
    return m.data[0] if m is not None and m.data else 0


def frame_text(m):
    ident = f"{m.arbitration_id:08X}" if m.is_extended_id else f"{m.arbitration_id:03X}"
    return f"{ident}#" + ("R" if m.is_remote_frame else m.data.hex().upper())


# -- scenarios ----------------------------------------------------------


def sc_step(s):
    with s.bus():
        s.run_servod("--reference", "step:0.005@0.5", "--duration-s", "2")


def sc_sine(s):
    with s.bus():
        s.run_servod("--reference", "sine:0.002:2@0.5", "--duration-s", "3.5")


def sc_sensor_loss(s):
    # The sensor goes silent 2 s after hil-sim starts (plant time is wall
    # time with --clock wall): servod is active by then.
    with s.bus("--silent-after-s", "2.0", "--silent-nodes", "sensor"):
        s.run_servod("--reference", "hold", "--duration-s", "3.8")


def std(can_id, data):
    return can.Message(arbitration_id=can_id, data=bytes(data), is_extended_id=False)


def position(counts, counter):
    """actuator_position (0x1A0): int32 LE x 1e-7 m, sync counter."""
    return std(0x1A0, struct.pack("<iB", counts, counter))


def sc_foreign(s):
    with s.bus():
        s.start_servod("--reference", "hold", "--duration-s", "4")
        s.wait_active()
        # Stale feedback needs a counter a few cycles old: the latest SYNC's
        # minus 5 (older still when the frames go out, well within the 119
        # cycles that count as stale).
        c = latest_sync_counter()
        old = (c + 240 - 1 - 5) % 240 + 1
        stale_status = std(0x190, [0x0F, 0, 0, 0, 0, 0, old])
        # What each frame is and what servod must count it as (docs/e2e.md).
        frames = [
            # 0x2A0 = 0x280 + sensor: a TPDO2 the protocol does not define,
            # inside servod's kernel filter (unknown_id).
            std(0x2A0, [1, 2, 3, 4, 5]), std(0x2A0, []), std(0x2A0, [0xFF] * 8),
            # Outside the filter: the kernel drops them before servod.
            std(0x123, [0]), std(0x555, [0xDE, 0xAD, 0xBE, 0xEF]), std(0x7FF, [1]),
            # Wrong lengths.
            std(0x1A0, [1, 2]), std(0x190, [1, 2, 3, 4, 5, 6, 7, 8]), std(0x290, [1]),
            # Malformed: reserved status bit 6; sync_counter 0.
            std(0x190, [0x40, 0, 0, 0, 0, 0, 1]), position(0, 0),
            # A 29-bit frame with a valve_status id; a remote frame.
            can.Message(arbitration_id=0x190, is_extended_id=True, data=[0x0F, 0, 0, 0, 0, 0, 1]),
            can.Message(arbitration_id=0x1A0, is_extended_id=False, is_remote_frame=True),
            # Stale counters.
            position(12345, old), position(-12345, old), stale_status, position(0, old), stale_status,
        ]
        s.ev(f"injecting (latest SYNC counter {c}, stale counter {old})")
        with can.Bus(channel="vcan0", interface="socketcan", can_filters=SEND_ONLY) as bus, \
                open(s.path("inject.log"), "w") as log:
            t0 = time.time()
            for k, m in enumerate(frames):
                time.sleep(max(0.0, t0 + 0.020 * k - time.time()))
                bus.send(m)
                log.write(f"({time.time():.6f}) vcan0 {frame_text(m)}\n")
        s.ev(f"injected {len(frames)}")
        s.wait_servod()


def sc_bus_setpoint(s):
    with s.bus():
        # No --duration-s: stopped with SIGTERM after the last setpoint settled.
        s.active_servod(0.3, "--reference", "bus")
        with can.Bus(channel="vcan0", interface="socketcan", can_filters=SEND_ONLY) as bus:
            # position_setpoint (0x301): int32 LE, 1e-7 m per count, absolute.
            for counts, hold_s in ((30000, 1.0), (-20000, 1.0), (5000, 0.8)):
                m = std(SETPOINT, struct.pack("<i", counts))
                bus.send(m)
                s.ev(f"sent {frame_text(m)}")
                time.sleep(hold_s)
        s.stop_servod()


def sc_shutdown(s):
    with s.bus():
        # A sine, so that the law commands a real current when SIGTERM
        # arrives; no --duration-s: only the signal stops it.
        s.active_servod(0.8, "--reference", "sine:0.002:2@0.2")
        s.stop_servod()
        time.sleep(0.5)


def sc_restart(s):
    # hil-sim's default --fault-reset command: the valve latches its timeout
    # fault until a rising edge of the control word's reset bit (CiA 408),
    # which the restarted servod must send.
    with s.bus("--record", s.path("sim.csv")):
        s.active_servod(0.5, "--reference", "hold")
        s.ev("SIGKILL")
        s.servod.send_signal(signal.SIGKILL)
        write(s.path("killed.rc"), exit_status(s.servod.wait()))
        # Longer than hil-sim's receive timeout: the valve falls back to its
        # fail-safe (EMCY 0x8130 on the bus).
        time.sleep(0.8)
        if os.path.exists(s.path("csv")):
            os.rename(s.path("csv"), s.path("first.csv"))
        s.ev("restart")
        s.run_servod("--reference", "hold", "--duration-s", "2.5")


def sc_node_reset(s):
    # The valve reset mid-run by another NMT master (NMT reset node, the
    # frame any master sends): it sends its boot-up and waits
    # pre-operational with its power-on values. servod must fault naming it,
    # boot and configure it again (SDO, read-back, NMT start), and stay in
    # fault until the operator's reset (SIGUSR2); only then go active.
    with s.bus("--record", s.path("sim.csv")):
        s.active_servod(0.5, "--reference", "hold")
        def reset(bus):
            bus.send(std(NMT, [NMT_RESET_NODE, VALVE]))
            s.ev(f"NMT reset node {VALVE:#04x} wall={time.time():.6f}")
        s.reconfigured_then_reset(5.0, reset)


def sc_replay(s):
    # The recorded excerpt in docs/ replayed with the command docs/e2e.md
    # gives; candump records it back.
    s.start_dump()
    rc = subprocess.call(["canplayer", "-I", os.path.join(REPO, "docs/candump-step.log"), "vcan0=vcan0"])
    write(s.path("canplayer.rc"), rc)
    s.ev("canplayer done")
    s.stop_dump()


# The bus and node health scenarios (docs/reliability.md).
sys.path.insert(0, E2E)
import guest_bus  # noqa: E402

ALL += guest_bus.register(globals())
# The operator's scenario: control socket, servod ctl, /metrics (issue 15).
import guest_ops  # noqa: E402

ALL += guest_ops.register(globals())
# The soak on vcan (docs/reliability.md).
import guest_soak  # noqa: E402

ALL += guest_soak.register(globals())
# CAN FD mode (issue 16): vcan0 at MTU 72, hil-sim --fd, servod can.fd.
import guest_fd  # noqa: E402

ALL += guest_fd.register(globals())
# servod identify over vcan0 against hil-sim with another rig (issue 17).
import guest_identify  # noqa: E402

ALL += guest_identify.register(globals())


def main():
    names = sys.argv[3:] or ALL
    with open("/sys/devices/system/clocksource/clocksource0/current_clocksource") as f:
        clock = f.read().strip()
    print(f"e2e guest: python-can {can.__version__} imported at {up():.1f} s; clocksource {clock}, "
          f"{os.cpu_count()} CPU(s)", flush=True)
    os.makedirs(WORK, exist_ok=True)
    for name in names:
        print(f"e2e guest: scenario {name} at {up():.1f} s", flush=True)
        s = Scenario(name)
        s.ev("begin")
        globals()["sc_" + name.replace("-", "_")](s)
        s.ev("end")
        s.close()
    print(f"e2e guest: done at {up():.1f} s", flush=True)


if __name__ == "__main__":
    main()
