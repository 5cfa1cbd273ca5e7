"""hil-sim's two nodes against an independent CANopen master.

Runs on a real vcan0 (tests/vm/run-on-vcan). hil-sim runs as a process with
`--nmt pre-operational` (the CiA 301 boot, what servod as NMT master
expects); python canopen, which no one here wrote, is the master:

- scan (python canopen's SDO scanner) sees both nodes, 0x10 and 0x20;
- 0x1000 and 0x1018 of both nodes read over SDO equal our EDS files;
- the device name 0x1008 (a segmented upload) equals the EDS;
- pre-operational: heartbeats say so and a SYNC is not answered; after
  NMT start the heartbeats say operational and the SYNC is answered;
- 0x1017 written and read back, and the heartbeats come at the new period;
- NMT reset node: boot-up, then pre-operational heartbeats, 0x1017 back to
  its default; NMT start: operational again;
- an object that does not exist is refused with SDO abort 0x06020000.

Usage: hil_sim.py HIL_SIM VALVE_EDS SENSOR_EDS   (prints "N passed, M failed")
"""
import statistics
import subprocess
import sys
import threading
import time

import can
import canopen

from checks import Checks

HIL_SIM, VALVE_EDS, SENSOR_EDS = sys.argv[1], sys.argv[2], sys.argv[3]
IFACE = "vcan0"
VALVE, SENSOR = 0x10, 0x20
check = Checks()


def wait_for(condition, timeout_s=10.0):
    """Until condition() holds (True) or timeout_s passed (False): the guest
    is emulated and the machine busy, so no fixed sleep decides a check."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not condition():
        time.sleep(0.02)
    return condition()


def settled(states, to):
    """Heartbeat states after an NMT command: at most one heartbeat still
    in the old state (sent before the command was processed), then only
    `to`, at least two of them."""
    k = next((i for i, s in enumerate(states) if s == to), None)
    return k is not None and k <= 1 and states[k:] == [to] * len(states[k:]) and len(states) - k >= 2


class Heartbeats:
    """Every heartbeat frame of one node, with the bus timestamp."""

    def __init__(self, network, node):
        self.lock = threading.Lock()
        self.frames = []
        network.subscribe(0x700 + node, self.on_frame)

    def on_frame(self, can_id, data, timestamp):
        with self.lock:
            self.frames.append((timestamp, data[0] if data else None))

    def since(self, t0):
        with self.lock:
            return [(t, s) for t, s in self.frames if t >= t0]


network = canopen.Network()
network.connect(interface="socketcan", channel=IFACE)
beats = {VALVE: Heartbeats(network, VALVE), SENSOR: Heartbeats(network, SENSOR)}
answers = []
network.subscribe(0x190, lambda i, d, t: answers.append(t))
valve = network.add_node(VALVE, VALVE_EDS)
sensor = network.add_node(SENSOR, SENSOR_EDS)
eds = {VALVE: canopen.import_od(VALVE_EDS, VALVE), SENSOR: canopen.import_od(SENSOR_EDS, SENSOR)}
nodes = {VALVE: valve, SENSOR: sensor}
# Listening before hil-sim starts, so that the boot-up messages are seen.
sim = subprocess.Popen(
    [HIL_SIM, "--iface", IFACE, "--nmt", "pre-operational"],
    stdout=subprocess.DEVNULL, stderr=open("hil-sim.log", "w"))

try:
    # Both nodes boot and report pre-operational (0x7F) in their heartbeats.
    wait_for(lambda: all(0x7F in [s for _, s in beats[n].since(0)] for n in (VALVE, SENSOR)))
    for n in (VALVE, SENSOR):
        states = [s for _, s in beats[n].since(0)]
        check(f"node {n:#x}: boot-up then pre-operational heartbeats",
              states[:1] == [0] and 0x7F in states and 5 not in states, states)

    # Scan: python canopen's scanner uploads 0x1000 from every node id.
    network.scanner.search()
    wait_for(lambda: VALVE in network.scanner.nodes and SENSOR in network.scanner.nodes)
    found = sorted(network.scanner.nodes)
    check("scan sees both nodes", VALVE in found and SENSOR in found, found)

    for n, node in nodes.items():
        od = eds[n]
        check(f"node {n:#x}: 0x1000 as in the EDS",
              node.sdo[0x1000].raw == od[0x1000].default, node.sdo[0x1000].raw)
        identity = [node.sdo[0x1018][s].raw for s in (1, 2, 3, 4)]
        check(f"node {n:#x}: 0x1018 as in the EDS",
              identity == [od[0x1018][s].default for s in (1, 2, 3, 4)], identity)
        name = node.sdo[0x1008].raw
        check(f"node {n:#x}: 0x1008 device name (segmented upload)",
              name == od[0x1008].default, name)

    # No PDOs in pre-operational: a SYNC is not answered.
    # hil-sim's SYNC carries a counter (1 byte); python canopen's has none.
    network.send_message(0x080, bytes([1]))
    time.sleep(0.1)
    check("pre-operational: SYNC not answered", not answers, answers)

    # NMT start: operational heartbeats, the SYNC answered.
    t0 = time.time()
    network.nmt.state = "OPERATIONAL"
    for n in (VALVE, SENSOR):
        wait_for(lambda: settled([s for _, s in beats[n].since(t0)], 5))
        states = [s for _, s in beats[n].since(t0)]
        check(f"node {n:#x}: operational after NMT start", settled(states, 5), states)
    network.send_message(0x080, bytes([2]))
    wait_for(lambda: answers, 3.0)
    check("operational: SYNC answered by valve_status", len(answers) == 1, answers)

    # 0x1017: written, read back, and the heartbeats at the new period.
    valve.sdo[0x1017].raw = 250
    check("0x1017 read back", valve.sdo[0x1017].raw == 250, valve.sdo[0x1017].raw)
    t0 = time.time()
    wait_for(lambda: len(beats[VALVE].since(t0)) >= 6 and len(beats[SENSOR].since(t0)) >= 6)
    times = [t for t, _ in beats[VALVE].since(t0)]
    gaps = [b - a for a, b in zip(times, times[1:])]
    period = statistics.median(gaps) if gaps else None
    check("valve heartbeats at the new 250 ms period",
          period is not None and 0.2 < period < 0.3, gaps)
    sensor_times = [t for t, _ in beats[SENSOR].since(t0)]
    sensor_gaps = [b - a for a, b in zip(sensor_times, sensor_times[1:])]
    check("sensor heartbeats stay at 100 ms",
          sensor_gaps and 0.07 < statistics.median(sensor_gaps) < 0.13, sensor_gaps)

    # NMT reset node: boot-up, pre-operational, the default 0x1017 again.
    t0 = time.time()
    valve.nmt.state = "RESET"
    wait_for(lambda: [s for _, s in beats[VALVE].since(t0)].count(0x7F) >= 2)
    states = [s for _, s in beats[VALVE].since(t0)]
    # (One operational heartbeat may have been on its way.)
    if states[:1] == [5]:
        states = states[1:]
    check("reset node: boot-up, then pre-operational",
          states[:1] == [0] and states[1:] and set(states[1:]) == {0x7F}, states)
    check("reset node: 0x1017 back to 100 ms", valve.sdo[0x1017].raw == 100, valve.sdo[0x1017].raw)
    t0 = time.time()
    valve.nmt.state = "OPERATIONAL"
    wait_for(lambda: settled([s for _, s in beats[VALVE].since(t0)], 5))
    states = [s for _, s in beats[VALVE].since(t0)]
    check("after reset, NMT start: operational", settled(states, 5), states)

    # An object that does not exist.
    try:
        valve.sdo.upload(0x3000, 0)
        check("0x3000 refused with 0x06020000", False, "the upload succeeded")
    except canopen.SdoAbortedError as e:
        check("0x3000 refused with 0x06020000", e.code == 0x06020000, hex(e.code))
finally:
    network.disconnect()
    sim.terminate()
    try:
        sim.wait(timeout=5)
    except subprocess.TimeoutExpired:
        sim.kill()
    check("hil-sim exits cleanly on SIGTERM", sim.returncode == 0, sim.returncode)

check.finish()
