#!/usr/bin/env python3
"""The python `canopen` package (an SDO implementation this project did not
write) as the peer of the Rust SDO code, over a pipe instead of a CAN bus.

usage: sdo_peer.py client EDS NODE_ID   python RemoteNode → Rust SDO server
       sdo_peer.py server EDS NODE_ID   Rust SDO client → python LocalNode

Frames go one per line, `ID#HEX` (like candump's compact form): the script
writes the frames it sends to stdout and reads the frames it receives from
stdin. In `client` mode it runs a fixed set of uploads and downloads and
checks the answers, printing one line per check to stderr; in `server`
mode it serves its EDS until stdin closes, then prints the values that the
Rust client wrote. Exit 0 when every check passed.
"""
import select
import signal
import sys
import time

import can
import canopen


class PipeBus(can.BusABC):
    """A python-can bus whose wire is this process's stdin and stdout."""

    def __init__(self):
        super().__init__(channel="pipe")
        self.channel_info = "stdin/stdout pipe"
        self.closed = False

    def send(self, msg, timeout=None):
        sys.stdout.write(f"{msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}\n")
        sys.stdout.flush()

    def _recv_internal(self, timeout):
        if self.closed:
            time.sleep(timeout or 0.01)
            return None, False
        ready, _, _ = select.select([sys.stdin], [], [], timeout)
        if not ready:
            return None, False
        line = sys.stdin.readline()
        if not line:
            self.closed = True
            return None, False
        ident, data = line.strip().split("#")
        msg = can.Message(arbitration_id=int(ident, 16), data=bytes.fromhex(data),
                          is_extended_id=False, timestamp=time.time())
        return msg, False

    def shutdown(self):
        super().shutdown()


failures = []


def check(name, got, want):
    ok = got == want
    show = lambda v: f"{v:#010x}" if isinstance(v, int) and v > 0xFFFF else repr(v)
    print(f"{'ok  ' if ok else 'FAIL'} {name}: got {show(got)}, want {show(want)}", file=sys.stderr)
    if not ok:
        failures.append(name)


def abort_code(fn):
    try:
        fn()
    except canopen.SdoAbortedError as e:
        return e.code
    return None


def client(network, node):
    sdo = node.sdo
    # The Rust side answers at once; a loaded machine must not turn into a
    # false SDO timeout (python's default is 0.3 s).
    sdo.RESPONSE_TIMEOUT = 5.0
    check("upload 0x1000 (expedited)", sdo.upload(0x1000, 0), (0x198).to_bytes(4, "little"))
    check("upload 0x1018:02", int.from_bytes(sdo.upload(0x1018, 2), "little"), 1)
    check("upload 0x1008 (segmented)", sdo[0x1008].raw, "servo-can valve (hil-sim)")
    sdo.download(0x1017, 0, (250).to_bytes(2, "little"))
    check("download 0x1017 = 250, read back", sdo[0x1017].raw, 250)
    sdo.download(0x1400, 5, (35).to_bytes(2, "little"), force_segment=True)
    check("segmented download 0x1400:05 = 35, read back", sdo[0x1400][5].raw, 35)
    sdo[0x6043].raw = -1
    check("0x6043 = -1 through the EDS type", sdo[0x6043].raw, -1)
    check("abort: no object 0x1234", abort_code(lambda: sdo.upload(0x1234, 0)), 0x06020000)
    check("abort: no sub-index 0x1018:07", abort_code(lambda: sdo.upload(0x1018, 7)), 0x06090011)
    check("abort: read-only 0x1000",
          abort_code(lambda: sdo.download(0x1000, 0, b"\0\0\0\0")), 0x06010002)
    check("abort: too long for 0x1017",
          abort_code(lambda: sdo.download(0x1017, 0, b"\1\0\0\0")), 0x06070012)
    check("abort: 0x6040 above its limit",
          abort_code(lambda: sdo.download(0x6040, 0, b"\x10\0")), 0x06090031)
    check("abort: 0x2001 below its limit",
          abort_code(lambda: sdo.download(0x2001, 0, b"\0")), 0x06090032)


def server(network, node):
    while not network.bus.closed:
        time.sleep(0.01)
    print(f"0x1017={node.sdo[0x1017].raw}", file=sys.stderr)
    print(f"0x1400:05={node.sdo[0x1400][5].raw}", file=sys.stderr)


def main():
    mode, eds, node_id = sys.argv[1], sys.argv[2], int(sys.argv[3], 0)
    signal.alarm(60)  # never hang a test run
    network = canopen.Network(bus=PipeBus())
    # The node is on the network before the notifier reads the first frame.
    if mode == "client":
        node, run = network.add_node(node_id, eds), client
    else:
        node, run = canopen.LocalNode(node_id, eds), server
        network.add_node(node)
    network.connect()
    try:
        run(network, node)
    finally:
        network.disconnect()
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
