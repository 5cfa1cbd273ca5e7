"""servod run as NMT master against an independent CANopen stack.

Runs on a real vcan0 (tests/vm/run-on-vcan). The devices are python
canopen's LocalNodes built from our own EDS files (the valve from
firmware-model/protocol/valve.eds at 0x10, the sensor from sensor.eds at
0x20), with python canopen's own SDO server, NMT slave and heartbeat
producer. servod (`[canopen] manage = true`) must:

- wait for their boot-up, read 0x1000/0x1018, write its configuration and
  start them: the LocalNodes' own dictionaries show what it wrote (0x1017,
  the command timeout 0x1400:05, the modes, the PDO mapping, an extra
  write), their NMT states become operational, their heartbeats come at
  the period written;
- watch the heartbeats: the sensor falling silent is a fault naming it,
  and its boot-up makes servod configure it again;
- leave each node in its configured NMT state at shutdown (valve stopped,
  sensor pre-operational);
- refuse to start, naming the node, when the device type is wrong or a
  node never boots (and say what it saw on the bus instead).

Usage: master.py SERVOD VALVE_EDS SENSOR_EDS   (prints "N passed, M failed")
"""
import os
import subprocess
import sys
import tempfile
import time

import canopen

from checks import Checks

SERVOD, VALVE_EDS, SENSOR_EDS = sys.argv[1], sys.argv[2], sys.argv[3]
VALVE, SENSOR = 0x10, 0x20
IFACE = "vcan0"
check = Checks()


# The loop at 100 Hz, not the default 1 kHz: the LocalNodes are Python in
# an emulated guest and see every frame on the bus; at 1 kHz (2000 frames/s
# of SYNC and commands) they fell seconds behind, and servod's SDO requests
# of a re-configuration timed out.
CONFIG = """
[realtime]
priority = 0
lock_memory = false
[control]
loop_hz = 100.0
[control.dither]
frequency_hz = 25.0
[canopen]
manage = true
[canopen.valve]
heartbeat_ms = 70
heartbeat_timeout_ms = 400
command_timeout_ms = 35
boot_timeout_ms = 3000
on_shutdown = "stopped"
writes = { "0x6300:1" = 123 }
[canopen.sensor]
heartbeat_ms = 90
heartbeat_timeout_ms = 400
boot_timeout_ms = 3000
"""


def write_config(text):
    fd, path = tempfile.mkstemp(suffix=".toml")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return path


def servod_run(config_text, duration_s):
    path = write_config(config_text)
    return subprocess.Popen(
        [SERVOD, "run", "--iface", IFACE, "--config", path, "--duration-s", str(duration_s)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


network = canopen.Network()
network.connect(interface="socketcan", channel=IFACE)
valve = canopen.LocalNode(VALVE, VALVE_EDS)
sensor = canopen.LocalNode(SENSOR, SENSOR_EDS)
network.add_node(valve)
network.add_node(sensor)
beats = {VALVE: [], SENSOR: []}


def on_heartbeat(can_id, data, timestamp):
    beats[can_id - 0x700].append((timestamp, bytes(data)))  # the kernel's receive time


network.subscribe(0x700 + VALVE, on_heartbeat)
network.subscribe(0x700 + SENSOR, on_heartbeat)


def boot(node):
    """Power-on as CiA 301 has it: boot-up message, then pre-operational
    with the heartbeat of 0x1017."""
    node.nmt.send_command(0x81)  # -> initialising, sends the boot-up [0]
    node.nmt.send_command(0x80)  # -> pre-operational, heartbeat starts


def wait_for(condition, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not condition():
        time.sleep(0.05)
    return condition()


def raw(node, index, sub=None):
    entry = node.sdo[index] if sub is None else node.sdo[index][sub]
    return entry.raw


# 1. The boot sequence: servod first, then the devices power on.
proc = servod_run(CONFIG, 14)
time.sleep(0.5)
boot(valve)
boot(sensor)
wait_for(lambda: valve.nmt.state == sensor.nmt.state == "OPERATIONAL", 8)
time.sleep(0.5)
check("valve started by servod (NMT start): operational", valve.nmt.state == "OPERATIONAL",
      valve.nmt.state)
check("sensor started by servod: operational", sensor.nmt.state == "OPERATIONAL", sensor.nmt.state)
check("valve 0x1017 = 70 ms written", raw(valve, 0x1017) == 70, raw(valve, 0x1017))
check("sensor 0x1017 = 90 ms written", raw(sensor, 0x1017) == 90, raw(sensor, 0x1017))
check("valve command timeout 0x1400:05 = 35 ms", raw(valve, 0x1400, 5) == 35, raw(valve, 0x1400, 5))
check("valve device mode 0x6042 = 1, control mode 0x6043 = -1",
      (raw(valve, 0x6042), raw(valve, 0x6043)) == (1, -1),
      (raw(valve, 0x6042), raw(valve, 0x6043)))
check("extra write 0x6300:01 = 123", raw(valve, 0x6300, 1) == 123, raw(valve, 0x6300, 1))
check("valve RPDO mapping 0x1600 (control word, current, counter) and COB-ID valid",
      [raw(valve, 0x1600, s) for s in range(4)] == [3, 0x60400010, 0x20000020, 0x20010008]
      and raw(valve, 0x1400, 1) == 0x200 + VALVE,
      ([raw(valve, 0x1600, s) for s in range(4)], hex(raw(valve, 0x1400, 1))))
check("sensor TPDO1 mapping 0x1A00 (position, counter), COB-ID 0x1A0 valid, synchronous",
      [raw(sensor, 0x1A00, s) for s in range(3)] == [2, 0x60040020, 0x20110008]
      and raw(sensor, 0x1800, 1) & 0x8000_07FF == 0x180 + SENSOR
      and raw(sensor, 0x1800, 2) == 1,
      ([raw(sensor, 0x1A00, s) for s in range(3)], hex(raw(sensor, 0x1800, 1))))
recent = [t for t, d in beats[VALVE] if d == b"\x05"]
mean_gap = (recent[-1] - recent[0]) / (len(recent) - 1) if len(recent) > 2 else 0
check("valve heartbeats at the period written (70 ms, not the EDS's 100 ms)",
      0.06 < mean_gap < 0.085, (mean_gap, len(recent)))

# 2. The sensor falls silent: a fault naming it; its boot-up: configured again.
sensor.nmt.stop_heartbeat()
time.sleep(0.8)
sensor.sdo[0x1A00][1].raw = 0  # servod writes the mapping again
boot(sensor)
ok = wait_for(lambda: sensor.nmt.state == "OPERATIONAL" and raw(sensor, 0x1A00, 1) == 0x60040020, 20)
check("sensor re-configured after its boot-up: 0x1A00:01 written again, operational",
      ok and raw(sensor, 0x1A00, 1) == 0x60040020, (hex(raw(sensor, 0x1A00, 1)), sensor.nmt.state))
out, err = proc.communicate(timeout=30)
# servod's last NMT commands may still be on their way to the LocalNodes.
wait_for(lambda: (valve.nmt.state, sensor.nmt.state) == ("STOPPED", "PRE-OPERATIONAL"), 5)
check("servod run exits 0", proc.returncode == 0, err[-2000:])
check("servod logs the sensor's heartbeat loss, naming it", "node 32's heartbeat was lost" in err,
      err[-2000:])
check("servod re-configures the sensor", "re-configuring the sensor" in err, err[-2000:])
check("shutdown: valve stopped, sensor pre-operational (per [canopen])",
      (valve.nmt.state, sensor.nmt.state) == ("STOPPED", "PRE-OPERATIONAL"),
      (valve.nmt.state, sensor.nmt.state))

# 3. A wrong device type: servod refuses to start, naming the node.
proc = servod_run(CONFIG.replace("[canopen.sensor]", "[canopen.sensor]\ndevice_type = 0x00000194"), 5)
time.sleep(0.5)
boot(valve)
boot(sensor)
out, err = proc.communicate(timeout=30)
check("wrong device type: servod exits with an error naming node and 0x1000",
      proc.returncode != 0 and "0x20" in err and "device type 0x1000 is 0x00080196" in err,
      err[-1500:])

# 4. A node that never boots: named, with what was seen instead.
valve.nmt.stop_heartbeat()
proc = servod_run(CONFIG.replace("boot_timeout_ms = 3000", "boot_timeout_ms = 800"), 5)
time.sleep(0.3)
boot(sensor)
out, err = proc.communicate(timeout=30)
check("never booted: error names the valve and the nodes seen",
      proc.returncode != 0 and "node 0x10 sent no boot-up message or heartbeat" in err
      and "0x20" in err, err[-1500:])

sensor.nmt.stop_heartbeat()
network.disconnect()
check.finish()
