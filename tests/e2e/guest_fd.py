"""The CAN FD scenario of tests/e2e (docs/e2e.md, issue 16 item 5), in the
guest: registered into tests/e2e/guest.py by `register(globals())`.

  fd    vcan0's MTU set to 72 (CAN FD); hil-sim --fd and servod with
        `can.fd = true`, `can.data_bitrate_bps = 5e6` at LOOP_HZ (the
        config is servod-vm.toml with those keys and the loop rate scaled:
        NAME.toml), a 2 mm step; candump -L logs the FD frames (`##`).
        vcan0 is set back to MTU 16 afterwards.

LOOP_HZ is a rate the emulated guest keeps (docs/e2e.md): 200 Hz (199.7 Hz
measured, 1 overrun); 250 Hz was kept in one run (249.5 Hz) and not in the
next (232 Hz, 68 overruns); at 400 Hz the loop ran at 254 Hz, at 500 Hz it
overran 695 of 1168 cycles and faulted. The 2 kHz the bus budget allows
at 1/5 Mbit/s is beyond what one emulated CPU running servod, hil-sim and
candump keeps in real time; hil-sim/tests/closed_loop_fd.rs runs it at
2 kHz in process.
"""

import re
import subprocess
import time

import can

SCENARIOS = ["fd"]
# The loop rate of the scenario, Hz: a whole multiple of the dither's
# 25 Hz in servod-vm.toml, so that its half period is a whole number of
# cycles.
LOOP_HZ = 200
DATA_BITRATE_BPS = 5_000_000
VALVE_COMMAND_FD = 0x410
CTRL_STATUS = 0x181


def fd_config(cfg_path, rig_path, loop_hz):
    """servod-vm.toml in FD mode at `loop_hz`: the cycle-counted limits
    scaled so that they mean the same time as at its own rate."""
    with open(cfg_path) as f:
        text = f.read()
    base = float(re.search(r"^loop_hz = ([0-9.]+)", text, re.M).group(1))
    scale = loop_hz / base

    def scaled(key, t):
        m = re.search(rf"^{key} = (\d+)", t, re.M)
        return t.replace(m.group(0), f"{key} = {round(int(m.group(1)) * scale)}")

    text = text.replace('rig = "rig-vm.toml"', f'rig = "{rig_path}"')
    text = text.replace('[can]\n', f'[can]\nfd = true\ndata_bitrate_bps = {DATA_BITRATE_BPS}.0\n', 1)
    text = re.sub(r"^loop_hz = [0-9.]+", f"loop_hz = {loop_hz:.1f}", text, flags=re.M)
    for key in ("feedback_timeout_cycles", "overrun_fault_count"):
        text = scaled(key, text)
    return text


def set_mtu(mtu):
    for args in (["down"], ["mtu", str(mtu)], ["up"]):
        subprocess.run(["ip", "link", "set", "vcan0", *args], check=True)


def register(g):
    """Adds the scenario's sc_* function to tests/e2e/guest.py's globals
    `g`; returns its name."""
    rig, cfg = g["RIG"], g["CFG"]

    def wait_active_fd(s, timeout_s=40.0):
        """Until a controller_status (0x181, an FD frame now) says active."""
        with can.Bus(channel="vcan0", interface="socketcan", fd=True,
                     can_filters=[{"can_id": CTRL_STATUS, "can_mask": 0x7FF, "extended": False}]) as bus:
            if s.wait_frame(bus, lambda m: m.data[:1] == bytes([g["STATE_ACTIVE"]]), timeout_s):
                s.ev("active")
                return True
        s.ev("servod never active")
        return False

    def sc_fd(s):
        set_mtu(72)
        s.ev("vcan0 mtu 72")
        path = s.path("toml")
        with open(path, "w") as f:
            f.write(fd_config(cfg, rig, LOOP_HZ))
        try:
            s.start_dump()
            s.start_sim("--fd", command_id=VALVE_COMMAND_FD)
            s.servod = subprocess.Popen(
                [g["SERVOD"], "run", "--iface", "vcan0", "--config", path, "--record", s.path("csv"),
                 "--summary-json", s.path("json"), "--reference", "step:0.002@0.5", "--duration-s", "4"],
                stdout=open(s.path("servod.log"), "w"), stderr=subprocess.STDOUT)
            s.ev(f"servod started at {LOOP_HZ} Hz, CAN FD")
            wait_active_fd(s)
            s.wait_servod()
            s.stop_sim()
            s.stop_dump()
        finally:
            time.sleep(0.1)
            set_mtu(16)
            s.ev("vcan0 mtu 16")

    g["sc_fd"] = sc_fd
    return SCENARIOS
