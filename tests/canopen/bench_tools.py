"""servod's CANopen bench tools against an independent CANopen stack.

Runs on a real vcan0 (tests/vm/run-on-vcan). The device is python canopen's
LocalNode built from our own valve EDS (firmware-model/protocol/valve.eds),
with python canopen's own NMT slave and heartbeat producer, so that what
`servod canopen scan|sdo|nmt` prints and changes is checked against code no
one here wrote:

- scan finds the node by its heartbeat and reads 0x1000 (CiA 408 in the
  low 16 bits), 0x1018 and the device name (a segmented upload);
- sdo read of 0x1000 and of the name, typed, matches the EDS;
- sdo write of 0x1017 changes the LocalNode's own dictionary, and its
  heartbeats come at the new period;
- sdo read of an object the EDS lacks is refused with 0x06020000 and its
  CiA 301 meaning;
- nmt start / preop / stop change the state python canopen's NMT slave
  reports, and scan shows them.

Usage: bench_tools.py SERVOD EDS   (prints "N passed, M failed")
"""
import json
import subprocess
import sys
import time

import can
import canopen

from checks import Checks

SERVOD, EDS = sys.argv[1], sys.argv[2]
NODE = 0x10
IFACE = "vcan0"
check = Checks()


def servod(*args):
    out = subprocess.run([SERVOD, "canopen", *args, "--iface", IFACE],
                         capture_output=True, text=True, timeout=60)
    return out.returncode, out.stdout, out.stderr


network = canopen.Network()
network.connect(interface="socketcan", channel=IFACE)
node = canopen.LocalNode(NODE, EDS)
network.add_node(node)
node.nmt.state = "PRE-OPERATIONAL"
node.nmt.start_heartbeat(100)
od = canopen.import_od(EDS, NODE)
time.sleep(0.3)

# scan: the node, its device type, identity and name.
rc, out, err = servod("scan", "--json", "--listen-ms", "800")
nodes = json.loads(out) if rc == 0 else []
found = [n for n in nodes if n["node"] == NODE]
check("scan finds the LocalNode by its heartbeat", rc == 0 and len(found) == 1, out + err)
if found:
    n = found[0]
    check("scan: NMT state from the heartbeat", n["nmt_state"] == "pre-operational", n)
    check("scan: 0x1000 is the EDS's device type (CiA 408)",
          n["device_type"] == od[0x1000].default and n["profile"] == 408, n)
    check("scan: 0x1018 identity as in the EDS",
          [n["vendor_id"], n["product_code"], n["revision"], n["serial"]]
          == [od[0x1018][s].default for s in (1, 2, 3, 4)], n)
    check("scan: device name 0x1008 (segmented upload)", n["name"] == od[0x1008].default, n)
    check("scan: one device per node id", n["duplicate"] is False, n)

# sdo read, typed.
rc, out, err = servod("sdo", "read", hex(NODE), "0x1000", "--type", "u32", "--json")
check("sdo read 0x1000 --type u32", rc == 0 and json.loads(out)["value"] == od[0x1000].default, out + err)
rc, out, err = servod("sdo", "read", hex(NODE), "1008", "--type", "str")
check("sdo read 1008 --type str (segmented)", rc == 0 and od[0x1008].default in out, out + err)

# sdo write 0x1017: the LocalNode's dictionary, then its heartbeat period.
rc, out, err = servod("sdo", "write", hex(NODE), "0x1017", "250", "--type", "u16")
stored = node.sdo[0x1017].raw if rc == 0 else None
check("sdo write 0x1017 250 reaches the LocalNode's dictionary", rc == 0 and stored == 250,
      f"rc={rc} stored={stored} {out}{err}")
bus = can.Bus(interface="socketcan", channel=IFACE,
              can_filters=[{"can_id": 0x700 + NODE, "can_mask": 0x7FF}])
stamps = []
deadline = time.time() + 1.6
while time.time() < deadline:
    msg = bus.recv(timeout=0.2)
    if msg is not None:
        stamps.append(msg.timestamp)
bus.shutdown()
gaps = [b - a for a, b in zip(stamps, stamps[1:])]
median = sorted(gaps)[len(gaps) // 2] if gaps else 0
check("heartbeats at the new 250 ms period", 0.2 < median < 0.3, f"gaps {gaps}")

# An object the EDS does not have: the abort code and its meaning.
rc, out, err = servod("sdo", "read", hex(NODE), "0x2fff:0")
check("sdo read of a missing object: 0x06020000 with its meaning",
      rc == 1 and "0x06020000" in err and "does not exist" in err, out + err)

# A bad value never reaches the bus.
rc, out, err = servod("sdo", "write", hex(NODE), "0x1017", "70000", "--type", "u16")
check("sdo write of 70000 as u16 is refused before the bus", rc == 1 and "does not fit" in err, err)

# NMT: python canopen's slave follows, and servod sees it in the heartbeats.
for cmd, state, hb in (("start", "OPERATIONAL", "operational"),
                       ("stop", "STOPPED", "stopped"),
                       ("preop", "PRE-OPERATIONAL", "pre-operational")):
    rc, out, err = servod("nmt", cmd, hex(NODE), "--wait-ms", "700", "--json")
    report = json.loads(out) if rc == 0 else {"nodes": []}
    seen = [n["state"] for n in report["nodes"] if n["node"] == NODE]
    check(f"nmt {cmd}: the LocalNode is {state} and its heartbeat says {hb}",
          rc == 0 and node.nmt.state == state and seen == [hb],
          f"rc={rc} state={node.nmt.state} seen={seen} {err}")

node.nmt.stop_heartbeat()
network.disconnect()
check.finish()
