"""The CANopen side of an e2e candump log, decoded (tests/e2e/evaluate.py).

servod is the NMT master of hil-sim's nodes in the e2e scenarios: each run
begins with the boot sequence of docs/protocol.md, and a node that resets is
booted and configured again. This module finds those sequences in the log
(parsed frames of evaluate.read_log), decodes their SDO transfers by hand
(CiA 301: expedited and segmented, aborts) and checks each against the
node's EDS as python `canopen` reads it (an implementation no one here
wrote): the object exists and is writable, the data has its type's length,
the value read back is the value written, and the PDO configuration written
is the EDS's (so the frames stay those of the DBC).

A boot sequence of node n, as servod sends it (firmware-model
canopen::master):

    [NMT enter pre-operational, if the node was operational or stopped]
    SDO upload 0x1000, 0x1018:01..04 (02..04 may be absent: abort)
    SDO download each write of the configuration
    SDO upload each written object once (read-back)
    NMT start n
"""

import struct

NMT, SYNC = 0x000, 0x080
SDO_TX, SDO_RX, HEARTBEAT = 0x580, 0x600, 0x700
NMT_NAMES = {0x01: "start", 0x02: "stop", 0x80: "enter pre-operational", 0x81: "reset node",
             0x82: "reset communication"}
STATE_NAMES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational", 0x7F: "pre-operational"}
ABSENT = (0x06090011, 0x06020000)  # sub-index / object does not exist


class Problem(Exception):
    """The CANopen part of a log is not what it must be; the text says why."""


class Transfer:
    """One SDO transfer of node `node`: upload or download of index:sub,
    its data, the abort code (or None), the log indices of its first and
    last frame."""

    __slots__ = ("node", "kind", "index", "sub", "data", "abort", "first", "last", "segmented")

    def __init__(self, node, kind, index, sub, first):
        self.node, self.kind, self.index, self.sub, self.first = node, kind, index, sub, first
        self.data, self.abort, self.last, self.segmented = b"", None, None, False

    @property
    def address(self):
        return (self.index, self.sub)

    def text(self):
        a = f"{self.index:#06x}:{self.sub:02x}"
        if self.abort is not None:
            return f"{self.kind} {a} abort {self.abort:#010x}"
        return f"{self.kind} {a} = {self.data.hex() or '-'}"


def _std(f):
    return not (f.eff or f.rtr or f.err)


def sdo_transfers(frames, node):
    """Every SDO transfer of `node` in the log, in order. A request while
    another is open ends the open one unanswered (abort None, last None)."""
    out = []
    cur = None
    seg_data = bytearray()
    for i, f in enumerate(frames):
        if not _std(f) or len(f.data) != 8 or f.id not in (SDO_RX + node, SDO_TX + node):
            continue
        d = f.data
        cmd = d[0] >> 5
        index, sub = struct.unpack_from("<HB", d, 1)
        if f.id == SDO_RX + node:  # request (client -> server)
            if cmd in (1, 2):  # initiate download / upload
                cur = Transfer(node, "download" if cmd == 1 else "upload", index, sub, i)
                out.append(cur)
                seg_data = bytearray()
                if cmd == 1:
                    if d[0] & 0x02:  # expedited
                        n = (d[0] >> 2) & 3 if d[0] & 0x01 else 0
                        cur.data = bytes(d[4:8 - n])
                    else:
                        cur.segmented = True
            elif cmd == 0 and cur is not None and cur.kind == "download":  # download segment
                n = (d[0] >> 1) & 7
                seg_data += d[1:8 - n]
                if d[0] & 0x01:
                    cur.data = bytes(seg_data)
            elif cmd == 4 and cur is not None:  # abort by the client
                cur.abort = struct.unpack_from("<I", d, 4)[0]
                cur.last = i
                cur = None
        elif cur is not None:  # response (server -> client)
            if cmd == 4:
                if (index, sub) == cur.address:
                    cur.abort = struct.unpack_from("<I", d, 4)[0]
                    cur.last = i
                    cur = None
            elif cmd == 2 and cur.kind == "upload" and (index, sub) == cur.address:
                if d[0] & 0x02:  # expedited
                    n = (d[0] >> 2) & 3 if d[0] & 0x01 else 0
                    cur.data = bytes(d[4:8 - n])
                    cur.last = i
                    cur = None
                else:
                    cur.segmented = True
            elif cmd == 3 and cur.kind == "download" and (index, sub) == cur.address:
                if not cur.segmented:
                    cur.last = i
                    cur = None
            elif cmd == 0 and cur.kind == "upload" and cur.segmented:  # upload segment
                n = (d[0] >> 1) & 7
                seg_data += d[1:8 - n]
                if d[0] & 0x01:
                    cur.data = bytes(seg_data)
                    cur.last = i
                    cur = None
            elif cmd == 1 and cur.kind == "download" and cur.segmented and cur.data:
                cur.last = i
                cur = None
    return out


def nmt_frames(frames, node):
    """(log index, command byte) of the NMT commands to `node` or to all."""
    return [(i, f.data[0]) for i, f in enumerate(frames)
            if _std(f) and f.id == NMT and len(f.data) == 2 and f.data[1] in (0, node)]


def heartbeats(frames, node):
    """(log index, state byte) of the node's heartbeats and boot-up."""
    return [(i, f.data[0]) for i, f in enumerate(frames)
            if _std(f) and f.id == HEARTBEAT + node and len(f.data) == 1]


def load_od(eds_path, node):
    try:
        import canopen  # python canopen: the EDS as an independent stack reads it
    except ImportError as e:
        raise Problem(f"python canopen is not installed (tools/ensure-deps python): {e}") from e
    return canopen.import_od(eds_path, node)


class Boot:
    """One boot sequence of a node found in the log."""

    def __init__(self, node, role, start):
        self.node, self.role, self.start = node, role, start
        self.preop = None  # log index of the NMT enter pre-operational sent first
        self.transfers = []
        self.nmt_start = None
        self.device_type = None
        self.identity = {}
        self.writes = []  # Transfer (downloads)
        self.read_backs = []  # Transfer (uploads)
        self.arrival = None  # the node's last heartbeat state before the sequence

    def text(self, long=False):
        ident = ", ".join(f"{k} {v:#010x}" for k, v in self.identity.items())
        pre = "; NMT pre-operational first" if self.preop is not None else ""
        if not long:
            return (f"{self.role} {self.node:#04x} ({self.arrival}{pre}) {len(self.writes)} writes, "
                    f"{len(self.read_backs)} read back")
        return (f"{self.role} {self.node:#04x} ({self.arrival}{pre}): 0x1000 {self.device_type:#010x}, "
                f"0x1018 {ident}, {len(self.writes)} writes, {len(self.read_backs)} read back, NMT start")


def boot_sequences(frames, node, role, od):
    """Every boot sequence of `node` in the log, each checked (Problem
    names the node, the object and what is wrong)."""
    transfers = sdo_transfers(frames, node)
    nmts = nmt_frames(frames, node)
    beats = heartbeats(frames, node)
    starts = [k for k, t in enumerate(transfers) if t.kind == "upload" and t.address == (0x1000, 0)]
    boots = []
    for n, k in enumerate(starts):
        end = starts[n + 1] if n + 1 < len(starts) else len(transfers)
        ts = transfers[k:end]
        b = Boot(node, role, ts[0].first)
        before = [s for i, s in beats if i < b.start]
        b.arrival = STATE_NAMES.get(before[-1], f"state {before[-1]:#04x}") if before else "no heartbeat"
        prev_boot_start = boots[-1].start if boots else -1
        pre = [i for i, c in nmts if prev_boot_start < i < b.start and c == 0x80]
        b.preop = pre[-1] if pre else None
        where = f"{role} {node:#04x}"
        for t in ts:
            if t.last is None:
                raise Problem(f"{where}: SDO {t.text()} was never answered")
        dt = ts[0]
        if dt.abort is not None:
            raise Problem(f"{where}: 0x1000 aborted {dt.abort:#010x}")
        b.device_type = struct.unpack("<I", dt.data.ljust(4, b"\0")[:4])[0]
        if b.device_type != od[0x1000].default:
            raise Problem(f"{where}: 0x1000 reads {b.device_type:#010x}, the EDS says {od[0x1000].default:#010x}")
        ids = ts[1:5]
        if [t.address for t in ids] != [(0x1018, s) for s in (1, 2, 3, 4)]:
            raise Problem(f"{where}: after 0x1000 came {[t.text() for t in ids]}, not 0x1018:01..04")
        names = ("vendor id", "product code", "revision", "serial")
        for t, name in zip(ids, names):
            if t.abort is not None and not (t.sub > 1 and t.abort in ABSENT):
                raise Problem(f"{where}: 0x1018:{t.sub:02x} aborted {t.abort:#010x}")
            if t.abort is None:
                v = struct.unpack("<I", t.data.ljust(4, b"\0")[:4])[0]
                b.identity[name] = v
                want = od[0x1018][t.sub].default
                if want is not None and name != "serial" and v != want:
                    raise Problem(f"{where}: 0x1018:{t.sub:02x} ({name}) reads {v:#010x}, the EDS says {want:#010x}")
        rest = ts[5:]
        b.writes = [t for t in rest if t.kind == "download"]
        nw = len(b.writes)
        if rest[:nw] != b.writes:
            raise Problem(f"{where}: an upload came between the writes: {[t.text() for t in rest[:nw + 1]]}")
        b.read_backs = rest[nw:]
        last_value = {}
        for t in b.writes:
            if t.abort is not None:
                raise Problem(f"{where}: writing {t.index:#06x}:{t.sub:02x} aborted {t.abort:#010x}")
            try:
                var = od[t.index][t.sub] if t.index in od and hasattr(od[t.index], "subindices") else od[t.index]
            except KeyError:
                raise Problem(f"{where}: {t.index:#06x}:{t.sub:02x} was written but is not in the EDS") from None
            if "w" not in var.access_type:
                raise Problem(f"{where}: {var.name} ({t.index:#06x}:{t.sub:02x}) was written, the EDS says {var.access_type}")
            size = len(var.encode_raw(var.default if var.default is not None else 0))
            if len(t.data) != size:
                raise Problem(f"{where}: {var.name}: {len(t.data)} bytes written, its type has {size}")
            last_value[t.address] = (var, t.data)
        want_reads = []
        for t in b.writes:
            if t.address not in want_reads:
                want_reads.append(t.address)
        # Each object once, in the order of its last write.
        want_reads.sort(key=lambda a: max(k for k, t in enumerate(b.writes) if t.address == a))
        got = [t.address for t in b.read_backs]
        if got != want_reads:
            raise Problem(f"{where}: read-backs {got[:4]}... are not the written objects {want_reads[:4]}...")
        for t in b.read_backs:
            var, wrote = last_value[t.address]
            if t.abort is not None or t.data != wrote:
                raise Problem(f"{where}: {var.name} ({t.index:#06x}:{t.sub:02x}) reads back "
                              f"{t.text()} after {wrote.hex()} was written")
        # The PDOs as the EDS describes them (the frames of the DBC).
        # (The event timer of an RPDO, 0x14xx:05, is the valve's receive
        # timeout: configured, checked by the caller.)
        for (index, sub), (var, data) in last_value.items():
            if 0x1400 <= index <= 0x1BFF and var.default is not None and not (index < 0x1600 and sub == 5):
                if var.decode_raw(data) != var.default:
                    raise Problem(f"{where}: {var.name} ({index:#06x}:{sub:02x}) left at "
                                  f"{var.decode_raw(data):#x}, the EDS says {var.default:#x}")
        last = b.read_backs[-1].last if b.read_backs else ts[-1].last
        after = [i for i, c in nmts if i > last and c == 0x01]
        nxt = starts[n + 1] if n + 1 < len(starts) else None
        if not after or (nxt is not None and after[0] > transfers[nxt].first):
            raise Problem(f"{where}: no NMT start after its configuration")
        b.nmt_start = after[0]
        if any(i < b.nmt_start and c == 0x01 for i, c in nmts if i > b.start):
            raise Problem(f"{where}: NMT start before its configuration was read back")
        b.values = {f"{v.name} ({a[0]:#06x}:{a[1]:02x})": v.decode_raw(d) for a, (v, d) in last_value.items()}
        b.value_of = {a: v.decode_raw(d) for a, (v, d) in last_value.items()}
        boots.append(b)
    return boots


def first_boot(frames, nodes, eds):
    """The boot sequence in front of the run: for each (node, role), its
    boot-up in the log, its first boot sequence complete, its heartbeat
    pre-operational before and operational after the NMT start, and no SYNC
    before the last NMT start. Returns (boots by role, all sequences by
    role, figures)."""
    boots, every = {}, {}
    for node, role in nodes:
        od = load_od(eds[role], node)
        seqs = boot_sequences(frames, node, role, od)
        if not seqs:
            raise Problem(f"no boot sequence of the {role} {node:#04x} (no SDO upload of 0x1000)")
        b = seqs[0]
        beats = heartbeats(frames, node)
        if not any(s == 0x00 and i < b.start for i, s in beats):
            raise Problem(f"no boot-up message of the {role} {node:#04x} before servod's first SDO request")
        after = [s for i, s in beats if i > b.nmt_start]
        if not after or after[0] != 0x05:
            raise Problem(f"the {role} {node:#04x}'s first heartbeat after NMT start is "
                          f"{STATE_NAMES.get(after[0], after[0]) if after else 'missing'}, not operational")
        boots[role], every[role] = b, seqs
    start = max(b.nmt_start for b in boots.values())
    syncs = [i for i, f in enumerate(frames) if _std(f) and f.id == SYNC]
    if not syncs:
        raise Problem("no SYNC after the boot sequence")
    if syncs[0] < start:
        raise Problem(f"a SYNC came before the boot sequence ended ({len([i for i in syncs if i < start])} SYNCs)")
    t0 = min(frames[b.start].t for b in boots.values())
    figs = {
        "boot_s": frames[start].t - t0,
        "first_sync_after_start_ms": (frames[syncs[0]].t - frames[start].t) * 1e3,
        "sdo_transfers": sum(len(b.writes) + len(b.read_backs) + 5 for b in boots.values()),
        "nodes": {r: {"writes": len(b.writes), "arrival": b.arrival, "values": b.values} for r, b in boots.items()},
    }
    return boots, every, figs


def boot_text(boots, figs):
    return ("boot in front: " + ", ".join(b.text() for b in boots.values())
            + f" ({figs['sdo_transfers']} SDO transfers in {figs['boot_s'] * 1e3:.0f} ms, EDS-checked by python "
            f"canopen), NMT start, SYNC {figs['first_sync_after_start_ms']:.0f} ms later")


def shutdown_nmt(frames, nodes, command=0x80):
    """servod's NMT commands of its shutdown (`on_shutdown`, default enter
    pre-operational = 0x80): after the last valve_command (`after`, a log
    index) each node gets `command`, and its next heartbeat says the state.
    Returns {role: (log index of the command, the heartbeat state after)}."""
    want = {0x80: 0x7F, 0x02: 0x04}[command]
    out = {}
    for node, role in nodes:
        cmd = [i for i, c in nmt_frames(frames, node) if c == command]
        if not cmd:
            raise Problem(f"no NMT {NMT_NAMES[command]} to the {role} {node:#04x} at the shutdown")
        after = [s for i, s in heartbeats(frames, node) if i > cmd[-1]]
        if not after:
            raise Problem(f"no heartbeat of the {role} {node:#04x} after the shutdown's NMT command")
        if after[-1] != want:
            raise Problem(f"the {role} {node:#04x} ended {STATE_NAMES.get(after[-1], after[-1])}, "
                          f"not {STATE_NAMES[want]}")
        out[role] = (cmd[-1], after[-1])
    return out
