"""Judges the soak on real vcan (tests/e2e/guest_soak.py, docs/reliability.md
"Soak"), on the host: registered into tests/e2e/evaluate.py by
`register(globals())`. Every episode of soak.plan is judged in its own
window of the candump log (from just before it to just before the next):

  bus-off        the disabled command with zero current within 5 SYNCs of
                 the bus-off frame, EMCY 0x8100, every command disabled and
                 every controller_status fault 0x8100 until the reset (EMCY
                 0x0000) that follows the restart, EMCY 0x8140 within 5
                 SYNCs of the restart, active again before the next episode;
  valve-reset,   the node's boot-up, EMCY 0x8130, the node started again by
  sensor-reset   servod (NMT start) after re-configuring it, never active
                 between the boot-up and that start (a reset meanwhile
                 leaves the loop in init), active again after both;
  enobufs        either no fault, or fault 0x8110 and active again after the
                 reset;
  babble         either no fault, or a clean fault (every command disabled
                 until the reset) and active again;
  any other      its error frame on the bus, no fault in its window.

And over the whole run: servod exited 0 after SIGTERM, no panic in any log,
no record lost (the summary's `records_lost` 0, every cycle in the record),
every injected class classified, the resident set grew by at most 512 KiB
from the warm-up to the end.
"""

import re

CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x040, 0x100
EMCY_BUS_OFF, EMCY_TX_DROPS, EMCY_NODE, EMCY_PASSIVE, EMCY_RECOVERED = 0x8100, 0x8110, 0x8130, 0x8120, 0x8140
# Controller EMCYs that announce without a fault.
ANNOUNCE = {0, EMCY_PASSIVE, EMCY_RECOVERED}
NMT, BABBLE_ID = 0x000, 0x001
NODE = {"valve": 0x10, "sensor": 0x20}
# The error frame's class bits per kind (linux/can/error.h), as hil-sim writes them.
CLASS_BITS = {"warning": 0x004, "error-passive": 0x004, "error-active": 0x004, "no-ack": 0x020,
              "protocol": 0x008, "lost-arbitration": 0x002, "tx-timeout": 0x001,
              "rx-overflow": 0x004, "tx-overflow": 0x004, "bus-off": CAN_ERR_BUSOFF,
              "restarted": CAN_ERR_RESTARTED}
BOUND_SYNCS = 5
RSS_GROWTH_KIB = 512


def read_plan(path):
    """(header dict, [(wall_s, kind, detail)]) of soak.plan."""
    with open(path) as f:
        lines = [l.split() for l in f if l.strip()]
    head = dict(zip(lines[0][0::2], lines[0][1::2]))
    return head, [(float(l[0]), l[1], float(l[2]) if len(l) > 2 else None) for l in lines[1:]]


def register(g):
    """Adds the soak's check to tests/e2e/evaluate.py's SCENARIOS."""
    Fail, verdict, common = g["Fail"], g["verdict"], g["common"]
    SYNC, COMMAND, CTRL_STATUS, EMCY_CTRL = g["SYNC"], g["COMMAND"], g["CTRL_STATUS"], g["EMCY_CTRL"]
    STATE_ACTIVE, STATE_FAULT = g["STATE_ACTIVE"], g["STATE_FAULT"]
    read_text, strip_ansi = g["read_text"], g["strip_ansi"]

    def sc_soak(ctx, name, figs):
        frames = ctx.log(name)
        s, rows = common(ctx, name, figs)
        head, episodes = read_plan(ctx.path(name, "plan"))
        events = read_text(ctx.path(name, "events"))
        ts = [f.t for f in frames]
        dec = [ctx.dec.decode(f) if not f.err else None for f in frames]
        errs = []

        def index_at(t):
            lo, hi = 0, len(ts)
            while lo < hi:
                mid = (lo + hi) // 2
                if ts[mid] < t:
                    lo = mid + 1
                else:
                    hi = mid
            return lo

        def of(fid, a, b):
            return [i for i in range(a, b) if frames[i].id == fid and not frames[i].err and dec[i] is not None]

        def emcys(a, b):
            return [(i, dec[i]["error_code"]) for i in of(EMCY_CTRL, a, b)]

        def disabled(i):
            return dec[i]["control_word"] == 0 and dec[i]["current_setpoint"] == 0.0

        def syncs_until_disabled(a, b):
            n = 0
            for i in range(a, b):
                if frames[i].id == SYNC and not frames[i].err:
                    n += 1
                elif frames[i].id == COMMAND and dec[i] is not None and disabled(i):
                    return n, i
            return n, None

        def active_after(a, b):
            return next((i for i in of(CTRL_STATUS, a, b) if dec[i]["state"] == STATE_ACTIVE), None)

        def error_frame(bits, a, b):
            for i in range(a, b):
                f = frames[i]
                if f.err and f.id & bits == bits:
                    return i
            return None

        bound = {"bus_off_syncs": [], "restart_syncs": [], "recovery_ms": [], "node_fault_ms": []}
        judged = {}
        # In time order (the babble's line, its duration as the detail, comes first in the file).
        marks = sorted(episodes)
        for k, (t, kind, detail) in enumerate(marks):
            nxt = marks[k + 1][0] if k + 1 < len(marks) else ts[-1] + 1.0
            a, b = index_at(t - 0.3), index_at(nxt - 0.3)
            judged[kind] = judged.get(kind, 0) + 1
            where = f"episode {k + 1} ({kind} at {t - float(head['sim_start']):.2f} s)"
            em = emcys(a, b)
            faults = [(i, c) for i, c in em if c not in ANNOUNCE]
            reset = next((i for i, c in em if c == 0), None)
            if kind == "bus-off":
                off = error_frame(CAN_ERR_BUSOFF, a, b)
                on = error_frame(CAN_ERR_RESTARTED, off or a, b)
                if off is None or on is None:
                    errs.append(f"{where}: bus-off {off}, restarted {on} error frames in its window")
                    continue
                n, cut = syncs_until_disabled(off, b)
                bound["bus_off_syncs"].append(n)
                if cut is None or n > BOUND_SYNCS:
                    errs.append(f"{where}: the safe command came {n} SYNCs after the bus off (bound {BOUND_SYNCS})")
                if EMCY_BUS_OFF not in [c for _, c in faults]:
                    errs.append(f"{where}: no EMCY 0x8100")
                rec = next((i for i, c in em if c == EMCY_RECOVERED and i > on), None)
                if rec is None:
                    errs.append(f"{where}: no EMCY 0x8140 after the restart")
                else:
                    syncs = sum(1 for i in range(on, rec) if frames[i].id == SYNC)
                    bound["restart_syncs"].append(syncs)
                    if syncs > BOUND_SYNCS:
                        errs.append(f"{where}: EMCY 0x8140 {syncs} SYNCs after the restart (bound {BOUND_SYNCS})")
                reset = next((i for i, c in em if c == 0 and i > on), None)
                if reset is None:
                    errs.append(f"{where}: no reset (EMCY 0x0000) after the restart")
                    continue
                held = [i for i in of(COMMAND, cut or off, reset) if not disabled(i)]
                stat = [i for i in of(CTRL_STATUS, cut or off, reset)
                        if (dec[i]["state"], dec[i]["fault_code"]) != (STATE_FAULT, EMCY_BUS_OFF)]
                if held or stat:
                    errs.append(f"{where}: {len(held)} commands not disabled, {len(stat)} statuses "
                                f"not fault 0x8100 before the reset")
            elif kind.endswith("-reset"):
                node = NODE[kind.removesuffix("-reset")]
                boot = next((i for i in range(a, b) if frames[i].id == 0x700 + node and not frames[i].err
                             and frames[i].data == b"\x00"), None)
                if boot is None:
                    errs.append(f"{where}: no boot-up of node {node:#04x} in its window")
                    continue
                fault = next((i for i, c in faults if c == EMCY_NODE and i > boot), None)
                start = next((i for i in range(boot, b) if frames[i].id == NMT and not frames[i].err
                              and frames[i].data == bytes([0x01, node])), None)
                if fault is None:
                    errs.append(f"{where}: no EMCY 0x8130 after the boot-up")
                else:
                    bound["node_fault_ms"].append((ts[fault] - ts[boot]) * 1e3)
                if start is None:
                    errs.append(f"{where}: servod did not start node {node:#04x} again (NMT start)")
                    continue
                early = active_after(boot, start)
                if early is not None:
                    errs.append(f"{where}: active {(ts[early] - ts[boot]) * 1e3:.0f} ms after the boot-up, "
                                f"before servod started the node again")
                reset = next((i for i, c in em if c == 0 and i > (fault or boot)), None)
                if reset is None:
                    errs.append(f"{where}: no reset (EMCY 0x0000) after the fault")
                    continue
                # Active again only once both the reset and the start are done.
                reset = max(reset, start)
            elif kind in ("enobufs", "babble"):
                others = [c for _, c in faults if c not in (EMCY_TX_DROPS, g["FEEDBACK_TIMEOUT"])]
                if others:
                    errs.append(f"{where}: faults {[f'{c:#06x}' for c in others]}")
                if kind == "babble" and not [i for i in range(a, b) if frames[i].id == BABBLE_ID]:
                    errs.append(f"{where}: no babbled frame (id 0x001)")
                if not faults:
                    continue
                if reset is None:
                    errs.append(f"{where}: fault {faults[0][1]:#06x} but no reset (EMCY 0x0000) after it")
                    continue
                held = [i for i in of(COMMAND, faults[0][0] + 1, reset) if not disabled(i)]
                if len(held) > 2:
                    errs.append(f"{where}: {len(held)} commands not disabled in fault")
            else:
                if error_frame(CLASS_BITS[kind], a, b) is None:
                    errs.append(f"{where}: no error frame of its class on the bus")
                if faults:
                    errs.append(f"{where}: fault {faults[0][1]:#06x}, the policy makes none")
                continue
            if reset is not None:
                act = active_after(reset, b)
                if act is None:
                    errs.append(f"{where}: not active again after the reset before the next episode")
                else:
                    bound["recovery_ms"].append((ts[act] - ts[reset]) * 1e3)
        # Over the whole run.
        lost = s["loop_figures"]["records_lost"]
        gaps = sum(1 for p, q in zip(rows, rows[1:]) if q["cycle"] != p["cycle"] + 1)
        if lost or gaps:
            errs.append(f"records lost {lost}, {gaps} gaps in the record's cycles")
        for log in ("servod.log", "sim.log"):
            if "panicked" in read_text(ctx.path(name, log)):
                errs.append(f"a panic in {log}")
        rss = [int(x) for x in re.findall(r"rss_kib=(-?\d+)", events)]
        if len(rss) != 2 or min(rss) <= 0:
            errs.append(f"resident set readings {rss}, expected two")
            rss = [0, 0]
        growth = rss[1] - rss[0]
        if growth > RSS_GROWTH_KIB:
            errs.append(f"the resident set grew by {growth} KiB (bound {RSS_GROWTH_KIB})")
        counts = s.get("bus_health", {}).get("counts", {})
        n = lambda *kinds: sum(judged.get(k, 0) for k in kinds)  # noqa: E731
        want = {"bus_off": n("bus-off"), "restarted": n("bus-off"), "error_passive": n("error-passive"),
                "warning": n("warning"), "error_active": n("warning", "error-passive"), "no_ack": n("no-ack"),
                "lost_arbitration": n("lost-arbitration"), "tx_timeout": n("tx-timeout"),
                "controller_overflow": n("rx-overflow", "tx-overflow"),
                "node_boot_up": n("valve-reset", "sensor-reset")}
        wrong = {k: (counts.get(k, 0), v) for k, v in want.items() if counts.get(k, 0) != v}
        # A no-ack frame is a protocol error too (CAN_ERR_ACK comes with CAN_ERR_PROT);
        # an ENOBUFS block is at least tx_drop_fault_count drops.
        if counts.get("protocol", 0) < n("protocol"):
            wrong["protocol"] = (counts.get("protocol", 0), f">= {n('protocol')}")
        if n("enobufs") and counts.get("tx_dropped", 0) < 3 * n("enobufs"):
            wrong["tx_dropped"] = (counts.get("tx_dropped", 0), f">= {3 * n('enobufs')}")
        if wrong:
            errs.append(f"classified (servod, injected): {wrong}")
        figs.update(episodes=len(marks), kinds=judged, rss_kib=rss, counts=counts, **bound)
        span_s = ts[-1] - float(head["sim_start"])
        worst = lambda xs, f="{:.0f}": f.format(max(xs)) if xs else "-"  # noqa: E731
        text = (f"{len(marks)} episodes in {span_s:.0f} s (seed {head['seed']}): "
                + ", ".join(f"{k} {v}" for k, v in sorted(judged.items()))
                + f"; bus off safe within {worst(bound['bus_off_syncs'])} SYNCs, 0x8140 within "
                f"{worst(bound['restart_syncs'])}, node fault within {worst(bound['node_fault_ms'])} ms, "
                f"active again within {worst(bound['recovery_ms'])} ms of each reset; records lost {lost}; "
                f"resident set {rss[0]} -> {rss[1]} KiB ({growth:+d})")
        return verdict(text, errs)

    g["SCENARIOS"]["soak"] = sc_soak
