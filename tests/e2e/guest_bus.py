"""The bus and node health scenarios of tests/e2e (docs/reliability.md), in
the guest: registered into tests/e2e/guest.py by `register(globals())`,
they use its Scenario (candump, hil-sim, servod as processes) and inject
what hil-sim does not with python-can and tc.

  bus-off         python-can writes the kernel's bus-off error frame while
                  servod is active, then (1 s later) the restart; SIGUSR2
                  resets the fault once the bus is on, servod goes active
                  again, SIGTERM.
  error-passive   hil-sim reports error passive (its --error-frame) while
                  servod follows a sine: the loop keeps running.
  heartbeat-loss  servod as NMT master ([canopen] manage = true); the
                  sensor's heartbeats stop (hil-sim --heartbeat-silence).
  babble          a babbling node at 50 % bus load for 1 s (hil-sim
                  --babble) while servod follows a sine.
  enobufs         every transmit on vcan0 refused for 150 ms (tc qdisc pfifo
                  limit 0: the kernel answers ENOBUFS) while servod is active.
  valve-reset     the valve resets itself mid-run (hil-sim --node-reset
                  valve@3.0, a supply dip: boot-up, pre-operational, no NMT
                  frame); servod faults naming it, re-configures it, and
                  goes active only after SIGUSR2.
  rx-overflow     servod stopped (SIGSTOP) while cangen writes 1000 frames of
                  0x2A0 (inside its kernel filter), then continued (SIGCONT):
                  its socket's receive queue overflows (SO_RXQ_OVFL).
"""

import os
import re
import signal
import subprocess
import time

import can

# linux/can.h, linux/can/error.h (the kernel's values, not firmware-model's).
CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, CAN_ERR_CNT = 0x040, 0x100, 0x200
STATE_FAULT = 4
SCENARIOS = ["bus-off", "error-passive", "heartbeat-loss", "babble", "enobufs", "rx-overflow",
             "valve-reset"]
# rx-overflow: frames of an id in servod's filter, as fast as cangen writes them.
FLOOD_ID, FLOOD_FRAMES = "2A0", 1000


def error_frame(classes, data):
    """An error frame as the kernel's CAN device layer writes it (python-can
    sets CAN_ERR_FLAG; classic 11-bit so that no CAN_EFF_FLAG is added)."""
    return can.Message(arbitration_id=classes, is_error_frame=True, is_extended_id=False,
                       data=bytes(data), dlc=8)


def register(g):
    """Adds the scenarios' sc_* functions to tests/e2e/guest.py's globals
    `g`; returns their names."""
    send_only = g["SEND_ONLY"]
    ctrl_status = g["CTRL_STATUS"]

    def wait_state(s, state, timeout_s=20.0):
        """Until a controller_status (0x181) says `state`; False if not."""
        with can.Bus(channel="vcan0", interface="socketcan",
                     can_filters=[{"can_id": ctrl_status, "can_mask": 0x7FF, "extended": False}]) as bus:
            end = time.monotonic() + timeout_s
            while time.monotonic() < end and s.servod.poll() is None:
                m = bus.recv(timeout=0.5)
                if m is not None and m.data[:1] == bytes([state]):
                    return True
        s.ev(f"servod never in state {state}")
        return False

    def inject(s, name, msg):
        with can.Bus(channel="vcan0", interface="socketcan", can_filters=send_only) as bus:
            bus.send(msg)
        s.ev(f"injected {name} {g['frame_text'](msg)}")

    def sc_bus_off(s):
        with s.bus():
            s.active_servod(0.5, "--reference", "hold")
            # can_bus_off: CAN_ERR_BUSOFF with the counters (tx 255, rx 0).
            inject(s, "bus-off", error_frame(CAN_ERR_BUSOFF | CAN_ERR_CNT, [0, 0, 0, 0, 0, 0, 255, 0]))
            time.sleep(1.0)
            # can_restart: CAN_ERR_RESTARTED, no data.
            inject(s, "restarted", error_frame(CAN_ERR_RESTARTED, [0] * 8))
            time.sleep(1.0)
            s.ev("SIGUSR2")
            s.servod.send_signal(signal.SIGUSR2)
            s.wait_active()
            s.ev("active again")
            time.sleep(0.5)
            s.stop_servod()

    def sc_error_passive(s):
        with s.bus("--error-frame", "error-passive@2.5"):
            s.run_servod("--reference", "sine:0.002:2@0.3", "--duration-s", "3.5")

    def sc_heartbeat_loss(s):
        # servod is the NMT master in every scenario (servod-vm.toml); here
        # the sensor's heartbeat consumer time is servod's default, 300 ms
        # (the scenario config allows 1 s for the guest's stalls).
        cfg = s.path("toml")
        with open(g["CFG"]) as f:
            text = f.read()
        text, n = re.subn(r"(\[canopen\.sensor\]\nheartbeat_timeout_ms = )\d+", r"\g<1>300", text)
        if n != 1:
            s.ev("servod-vm.toml has no [canopen.sensor] heartbeat_timeout_ms to replace")
        with open(cfg, "w") as f:
            f.write(text)
        with s.bus("--heartbeat-silence", "sensor@3.0"):
            s.start_servod_with(cfg, "--reference", "hold", "--duration-s", "4.5")
            s.wait_servod()

    def sc_babble(s):
        with s.bus("--babble", "0.5@2.0:1.0"):
            s.run_servod("--reference", "sine:0.002:2@0.3", "--duration-s", "4")

    def sc_enobufs(s):
        with s.bus():
            s.active_servod(0.5, "--reference", "hold")
            tc = ["tc", "qdisc", "replace", "dev", "vcan0", "root", "pfifo", "limit", "0"]
            rc = subprocess.call(tc)
            s.ev(f"tc qdisc pfifo limit 0: rc {rc}")
            time.sleep(0.15)
            rc = subprocess.call(["tc", "qdisc", "del", "dev", "vcan0", "root"])
            s.ev(f"tc qdisc del: rc {rc}")
            wait_state(s, STATE_FAULT, timeout_s=5.0)
            time.sleep(0.5)
            s.stop_servod()

    def sc_rx_overflow(s):
        with s.bus():
            s.active_servod(0.3, "--reference", "hold", "--duration-s", "4")
            s.servod.send_signal(signal.SIGSTOP)
            s.ev("SIGSTOP")
            rc = subprocess.call(["cangen", "vcan0", "-g", "0", "-I", FLOOD_ID, "-L", "8", "-D", "i",
                                  "-n", str(FLOOD_FRAMES)])
            s.ev(f"cangen {FLOOD_FRAMES} frames of {FLOOD_ID}: rc {rc}")
            s.servod.send_signal(signal.SIGCONT)
            s.ev("SIGCONT")
            s.wait_servod()

    def sc_valve_reset(s):
        with s.bus("--node-reset", "valve@3.0", "--record", s.path("sim.csv")):
            s.active_servod(0.0, "--reference", "hold")
            s.ev(f"active wall={time.time():.6f}")
            s.reconfigured_then_reset(20.0)

    def start_servod_with(s, cfg, *opts):
        s.servod = subprocess.Popen(
            [g["SERVOD"], "run", "--iface", "vcan0", "--config", cfg, "--rig", g["RIG"],
             "--record", s.path("csv"), "--summary-json", s.path("json"), *opts],
            stdout=open(s.path("servod.log"), "w"), stderr=subprocess.STDOUT)
        s.ev("servod started --config " + os.path.basename(cfg) + " " + " ".join(opts))

    g["Scenario"].start_servod_with = start_servod_with
    g.update(sc_bus_off=sc_bus_off, sc_error_passive=sc_error_passive,
             sc_heartbeat_loss=sc_heartbeat_loss, sc_babble=sc_babble, sc_enobufs=sc_enobufs,
             sc_rx_overflow=sc_rx_overflow, sc_valve_reset=sc_valve_reset)
    return SCENARIOS
