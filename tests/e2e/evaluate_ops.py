"""Judges the operator's scenario of tests/e2e (tests/e2e/guest_ops.py,
issue 15), on the host: registered into tests/e2e/evaluate.py by
`register(globals())`. It reads the socket's exchanges (NAME.ctl.jsonl), the
scrape (checked with Prometheus's own `promtool check metrics`), servod's
record and summary, and the bus as candump -L recorded it (decoded with
cantools against the DBC); servod's MCAP record's frame channel, read with
the python `mcap` package, against candump's log."""

import datetime
import json
import math
import re
import subprocess
from collections import Counter

STEP_M = 0.002
EMCY_NODE_EMCY_RECEIVED = 0xFF04
# What each bad request's refusal must say (the message servod gives).
BAD = {
    "bad-not-json": "not a JSON object",
    "bad-unknown-command": "unknown variant `launch`",
    "bad-reference-value": "'abc' is not a number",
    "bad-reference-limit": "position_limit_m",
    "bad-subscribe": "every_cycles = 0",
    "bad-long-line": "longer than 65536 bytes",
}


def register(g):
    """Adds the scenario's check to tests/e2e/evaluate.py's SCENARIOS."""
    Fail, verdict, judged_run, interop_text = g["Fail"], g["verdict"], g["judged_run"], g["interop_text"]
    STATE_ACTIVE, STATE_FAULT = g["STATE_ACTIVE"], g["STATE_FAULT"]
    POSITION, EMCY_CTRL, EMCY_VALVE = g["POSITION"], g["EMCY_CTRL"], g["EMCY_VALVE"]
    read_text = g["read_text"]

    def exchanges(ctx, name):
        path = ctx.path(name, "ctl.jsonl")
        lines = [json.loads(l) for l in read_text(path).splitlines() if l.strip()]
        if not lines:
            raise Fail(f"no control-socket exchanges in {name}.ctl.jsonl")
        by_tag = {}
        for e in lines:
            by_tag.setdefault(e["tag"], []).append(e)
        return by_tag

    def status(by_tag, tag, errs):
        """The status of the last exchange tagged `tag` (None, noted in errs,
        if it failed)."""
        e = (by_tag.get(tag) or [None])[-1]
        r = e and e.get("response")
        if not r or r.get("ok") is not True or "status" not in r:
            errs.append(f"{tag}: no status ({r})")
            return None
        return r["status"]

    def promtool(text):
        try:
            p = subprocess.run(["promtool", "check", "metrics"], input=text, capture_output=True, text=True)
        except OSError as e:
            raise Fail(f"cannot run promtool ({e}): tools/ensure-deps apt prometheus") from e
        return p.returncode, (p.stdout + p.stderr).strip()

    def sample(text, series):
        line = next((l for l in text.splitlines() if l.startswith(series)), None)
        return float(line.rsplit(" ", 1)[1]) if line else None

    def mcap_frames(ctx, name, frames, errs, figs):
        """servod's MCAP record's frame channel (read with the python `mcap`
        package) against candump's log: every frame candump saw between the
        record's first and last frame is in it (same id and data, as often).
        A text for the verdict."""
        try:
            from mcap.reader import make_reader
        except ImportError as e:
            raise Fail(f"no python mcap ({e}): python3 -m pip install mcap") from e
        recorded = []
        with open(ctx.path(name, "mcap"), "rb") as f:
            reader = make_reader(f)
            for _schema, channel, msg in reader.iter_messages(topics=["/servod/can"]):
                d = json.loads(msg.data)
                recorded.append((d["t_ns"], d["id"], d["error_frame"], d["rtr"], bytes.fromhex(d["data"])))
        if not recorded:
            errs.append("the MCAP record has no /servod/can frames")
            return "no frame channel"
        t0, t1 = recorded[0][0] / 1e9, recorded[-1][0] / 1e9
        # candump -L's timestamps are µs: the window widened by one.
        seen = [f for f in frames if t0 - 1e-6 <= f.t <= t1 + 1e-6]
        key = lambda fid, err, rtr, data: (fid, err, rtr, b"" if rtr else data)
        have = Counter(key(*r[1:]) for r in recorded)
        want = Counter(key(f.id, f.err, f.rtr, f.data) for f in seen)
        missing = want - have
        if missing:
            errs.append(f"{sum(missing.values())} of candump's {len(seen)} frames not in the MCAP record, e.g. "
                        f"{[(f'{k[0]:#x}', k[3].hex()) for k in list(missing)[:3]]}")
        # The same kernel receive time as candump's (µs), frame for frame.
        times = Counter((r[0] // 1000, *key(*r[1:])) for r in recorded)
        same_t = sum((Counter((round(f.t * 1e6), *key(f.id, f.err, f.rtr, f.data)) for f in seen) & times).values())
        syncs = sum(1 for r in recorded if r[1] == 0x080 and not r[2])
        figs.update(mcap_frames=len(recorded), mcap_frames_candump=len(seen), mcap_frames_same_time=same_t,
                    mcap_syncs=syncs, mcap_first_frame_s=t0)
        return (f"MCAP frame channel {len(recorded)} frames ({syncs} SYNCs) over {t1 - t0:.2f} s, "
                f"{len(seen) - sum(missing.values())}/{len(seen)} of candump's there, {same_t} at candump's µs")

    def sc_operate(ctx, name, figs):
        frames, s, rows, _ = judged_run(ctx, name, figs, may_fault=True)
        by_tag = exchanges(ctx, name)
        errs = []
        frames_text = mcap_frames(ctx, name, frames, errs, figs)
        first = status(by_tag, "status-first", errs)
        if first:
            missing = [k for k in ("state", "fault", "cycle", "position_m", "reference_m", "current_a", "schedule",
                                   "loop_figures", "counters", "bus") if k not in first]
            if missing:
                errs.append(f"status lacks {missing}")
            if first.get("state") != "active" or first.get("bus", {}).get("iface") != "vcan0":
                errs.append(f"first status: state {first.get('state')}, bus {first.get('bus', {}).get('iface')}")
        # Bad requests: each refused with its reason.
        for tag, needle in BAD.items():
            r = (by_tag.get(tag) or [{}])[-1].get("response") or {}
            if r.get("ok") is not False or needle not in (r.get("error") or ""):
                errs.append(f"{tag}: {r}")
        closed = (by_tag.get("long-line-closed") or [{}])[-1].get("closed")
        if closed is not True:
            errs.append("the connection with the line over 64 KiB was not closed")
        after_bad = status(by_tag, "status-after-bad", errs)
        # The loop stayed active through them (the record between the two statuses).
        bad_span = (first["cycle"], after_bad["cycle"]) if first and after_bad else None
        if bad_span:
            during = [r for r in rows if bad_span[0] <= r["cycle"] <= bad_span[1]]
            not_active = [r["cycle"] for r in during if r["state"] != STATE_ACTIVE]
            if not during or not_active:
                errs.append(f"not active during the bad requests (cycles {not_active[:3]})")
            figs["cycles_during_bad_requests"] = len(during)
        # The step, from the measured position, that the position follows.
        step = (by_tag.get("reference-step") or [{}])[-1].get("response") or {}
        if step.get("ok") is not True or "starting now" not in (step.get("message") or ""):
            errs.append(f"reference step: {step}")
        before = status(by_tag, "status-before-step", errs)
        fault_st = status(by_tag, "status-fault", errs)
        step_text = "no step"
        if before and fault_st:
            c0, c_fault = before["cycle"], fault_st["cycle"]
            seg = [r for r in rows if r["cycle"] > c0 and r["state"] == STATE_ACTIVE and r["cycle"] < c_fault]
            ref0 = before["reference_m"]
            k = next((i for i, r in enumerate(seg) if abs(r["reference_m"] - ref0) > STEP_M / 2), None)
            if k is None:
                errs.append("the reference never stepped in the record")
            else:
                ref = seg[k]["reference_m"]
                # Origin: the measured position the loop took it from, exactly:
                # that cycle's, or the last one measured before it (a cycle
                # whose feedback came late has none).
                at = next(i for i, r in enumerate(rows) if r["cycle"] == seg[k]["cycle"])
                origins = [rows[at]["position_m"]] if not math.isnan(rows[at]["position_m"]) else []
                origins += [next((r["position_m"] for r in reversed(rows[:at]) if not math.isnan(r["position_m"])),
                                 float("nan"))]
                origins = [o for o in origins if not math.isnan(o)]
                off = min((abs(ref - o - STEP_M) for o in origins), default=float("inf"))
                if off > 1e-6:
                    errs.append(f"reference {ref * 1e3:.4f} mm is not 2 mm above the measured position {origins}")
                t_step = seg[k]["time_s"]
                t63 = next((r["time_s"] - t_step for r in seg[k:]
                            if not math.isnan(r["position_m"]) and r["position_m"] - (ref - STEP_M) >= 0.63 * STEP_M), None)
                tail = [r for r in seg[k:] if r["time_s"] >= seg[-1]["time_s"] - 0.5 and not math.isnan(r["position_m"])]
                err_m = sum(r["position_m"] - r["reference_m"] for r in tail) / len(tail) if tail else float("nan")
                # The bus's own positions (cantools) over the same half second.
                t_bus_end = None
                inj = [i for i, f in enumerate(frames) if f.id == EMCY_VALVE and not f.err]
                if inj:
                    t_bus_end = frames[inj[0]].t
                bus_pos = [ctx.dec.decode(f)["position"] for f in frames
                           if f.id == POSITION and not f.err and t_bus_end and t_bus_end - 0.6 <= f.t < t_bus_end - 0.1
                           and ctx.dec.decode(f) is not None]
                bus_err = sum(bus_pos) / len(bus_pos) - ref if bus_pos else float("nan")
                figs.update(step_t63_s=t63, step_mean_error_m=err_m, bus_mean_error_m=bus_err, step_from_m=ref - STEP_M)
                step_text = (f"step 2 mm from {(ref - STEP_M) * 1e3:.3f} mm (origin exact to {off * 1e9:.0f} nm): t63 "
                             f"{'never' if t63 is None else f'{t63 * 1e3:.0f} ms'}, mean error over the last 0.5 s "
                             f"{err_m * 1e6:+.0f} um (record), {bus_err * 1e6:+.0f} um (bus, {len(bus_pos)} positions)")
                if t63 is None or t63 > 1.0:
                    errs.append("the position did not reach 63 % of the step within 1 s")
                # The loop's gain in this configuration is low (100 Hz) and
                # the rig has friction: the position settles some 50 to 150 um
                # short (two runs); it must cover 90 % of the step.
                if not abs(err_m) < 0.1 * STEP_M or not abs(bus_err) < 0.1 * STEP_M:
                    errs.append("the position did not settle within 10 % of the step")
        # servod ctl, the operator's client.
        ctl_rc = ctx.rc(name, "ctl-status.rc")
        ctl_first = read_text(ctx.path(name, "ctl-status.txt")).splitlines()[:1]
        if ctl_rc != 0 or not ctl_first or not ctl_first[0].startswith("active; cycle "):
            errs.append(f"servod ctl status: rc {ctl_rc}, {ctl_first}")
        # /metrics, checked by Prometheus's parser.
        metrics = read_text(ctx.path(name, "metrics.txt"))
        prc, said = promtool(metrics)
        if not metrics or prc != 0 or said:
            errs.append(f"promtool check metrics: exit {prc}: {said[:200]}")
        m_state = sample(metrics, 'servod_state{iface="vcan0"}')
        m_cycles = sample(metrics, 'servod_cycles_total{iface="vcan0"}')
        m_valve = sample(metrics, 'servod_node_info{iface="vcan0",node="16",role="valve"}')
        if m_state != STATE_ACTIVE or not m_cycles or m_valve != 1:
            errs.append(f"metrics: state {m_state}, cycles {m_cycles}, valve node {m_valve}")
        # servod is the NMT master: it hears both nodes' heartbeats (every 100 ms).
        ages = [sample(metrics, f'servod_node_heartbeat_age_seconds{{iface="vcan0",node="{n}",role="{r}"}}')
                for n, r in ((16, "valve"), (32, "sensor"))]
        if any(a is None or not 0 <= a < 1.0 for a in ages):
            errs.append(f"heartbeat ages of valve and sensor: {ages}")
        figs["heartbeat_ages_s"] = ages
        figs.update(metrics_bytes=len(metrics), metrics_series=sum(1 for l in metrics.splitlines() if l and l[0] != "#"))
        # The injected fault and the reset over the socket.
        if fault_st and (fault_st["state"] != "fault" or fault_st["fault"]["code"] != EMCY_NODE_EMCY_RECEIVED):
            errs.append(f"after the valve's EMCY: {fault_st['state']} {fault_st['fault']}")
        reset = (by_tag.get("reset") or [{}])[-1].get("response") or {}
        if reset.get("ok") is not True or "0xff04" not in (reset.get("message") or ""):
            errs.append(f"reset: {reset}")
        again = status(by_tag, "status-active-again", errs)
        if again and again["state"] != "active":
            errs.append(f"not active after the reset: {again['state']}")
        faulted = [r for r in rows if r["state"] == STATE_FAULT]
        active_after = [r for r in rows if faulted and r["cycle"] > faulted[-1]["cycle"] and r["state"] == STATE_ACTIVE]
        if not faulted or not active_after:
            errs.append(f"record: {len(faulted)} fault cycles, {len(active_after)} active after them")
        codes = [ctx.dec.decode(f)["error_code"] for f in frames if f.id == EMCY_CTRL and not f.err and ctx.dec.decode(f)]
        at = codes.index(EMCY_NODE_EMCY_RECEIVED) if EMCY_NODE_EMCY_RECEIVED in codes else None
        if at is None or 0 not in codes[at + 1:]:
            errs.append(f"servod's EMCYs on the bus: {[f'{c:#06x}' for c in codes]} (expected 0xff04, then the reset's 0)")
        figs.update(fault_cycles=len(faulted), active_after_reset=len(active_after))
        if s["fault_code"] != 0:
            errs.append(f"servod ended in fault {s['fault_code']:#06x}")
        text = (f"status, {len(BAD)} bad requests refused with the loop active ({figs.get('cycles_during_bad_requests', 0)} cycles), "
                f"{step_text}; servod ctl status; /metrics {figs['metrics_series']} series, promtool clean, heartbeat ages "
                f"{' '.join('-' if a is None else f'{a * 1e3:.0f}' for a in ages)} ms; valve EMCY -> "
                f"fault 0xff04 for {len(faulted)} cycles, reset over the socket, active again ({len(active_after)} cycles); "
                f"{frames_text}")
        return verdict(text, errs, interop_text(figs))

    def log_times(text, needle):
        """Epoch seconds of servod's log lines that contain `needle`."""
        out = []
        for line in g["strip_ansi"](text).splitlines():
            m = re.match(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d+)Z", line)
            if m and needle in line:
                t = datetime.datetime.fromisoformat(m.group(1)).replace(tzinfo=datetime.timezone.utc)
                out.append(t.timestamp())
        return out

    def sc_model_drift(ctx, name, figs):
        frames, s, rows, _ = judged_run(ctx, name, figs)
        events = read_text(ctx.path(name, "events"))
        log = read_text(ctx.path(name, "servod.log"))
        m = re.search(r"rig change at wall=(\d+\.\d+)", events)
        syncs = [f.t for f in frames if f.id == g["SYNC"] and not f.err]
        if not m or not syncs:
            raise Fail("no rig-change time in the events, or no SYNC on the bus")
        change_wall = float(m.group(1))
        change_s = change_wall - syncs[0]
        errs = []
        kv = [(r["time_s"], r["model_kv_per_s"]) for r in rows if not math.isnan(r.get("model_kv_per_s", math.nan))]
        before = [k for t, k in kv if change_s - 2.0 <= t < change_s]
        after = [k for t, k in kv if t >= rows[-1]["time_s"] - 2.0]
        if not before or not after:
            raise Fail(f"the record has {len(before)} estimates in the 2 s before the change at "
                       f"{change_s:.1f} s and {len(after)} in the last 2 s")
        # Medians over 2 s: the estimate wanders with the guest's timing.
        k0, k1 = g["median"](before), g["median"](after)
        drifts = [t for t in log_times(log, "model drift: the estimate") if t > change_wall]
        reschedules = [t for t in log_times(log, "new gain schedule: model estimate") if t > change_wall]
        figs.update(kv_before=k0, kv_after=k1, drift_after_s=(drifts[0] - change_wall) if drifts else None,
                    reschedules_after=len(reschedules), final_schedule_kv=s["kv_per_s"])
        text = (f"load mass 10 -> 40 kg at {change_s:.1f} s of the loop: estimated K_v {k0:.1f} -> {k1:.1f} 1/s "
                f"(record columns), final schedule K_v {s['kv_per_s']:.1f} 1/s")
        early = [t for t in log_times(log, "model drift: the estimate") if t <= change_wall]
        if early:
            errs.append(f"a drift warning {change_wall - early[0]:.1f} s before the rig changed")
        if not k1 <= 0.8 * k0:
            errs.append(f"the estimate did not fall with 4x the mass ({k0:.1f} -> {k1:.1f} 1/s)")
        if not drifts:
            errs.append("no 'model drift' warning after the change")
        else:
            text += f"; drift warned {drifts[0] - change_wall:.1f} s after the change"
        if not reschedules:
            errs.append("no new schedule from the estimate after the change")
        else:
            text += f", {len(reschedules)} new schedule(s) from the estimate"
        if not (0.5 * k1 <= s["kv_per_s"] <= 2.0 * k1):
            errs.append(f"the last schedule's K_v {s['kv_per_s']:.1f} is not the estimate's {k1:.1f}")
        return verdict(text, errs, g["timing_text"](figs))

    def sc_record_mid(ctx, name, figs):
        frames = ctx.log(name)
        g["summary_figs"](ctx, name, figs)
        by_tag = exchanges(ctx, name)
        errs = []
        start = (by_tag.get("record-start") or [{}])[-1].get("response") or {}
        stop = (by_tag.get("record-stop") or [{}])[-1].get("response") or {}
        if start.get("ok") is not True or not str((start.get("record") or {}).get("path", "")).endswith(".mcap"):
            raise Fail(f"record start: {start}")
        rows = (stop.get("record") or {}).get("rows")
        if stop.get("ok") is not True or not rows:
            errs.append(f"record stop: {stop}")
        if not ctx.exists(name, "mcap"):
            raise Fail(f"no {name}.mcap: the guest found no record file ({start})")
        text = mcap_frames(ctx, name, frames, errs, figs)
        from mcap.reader import make_reader
        with open(ctx.path(name, "mcap"), "rb") as f:
            cycles = [json.loads(msg.data)["cycle"]
                      for _schema, _channel, msg in make_reader(f).iter_messages(topics=["/servod/cycle"])]
        first_frame = figs.get("mcap_first_frame_s")
        # Opened mid-run: the record's frames begin well after the bus's
        # first (servod was active for a second and more before it), and its
        # cycles are a run of the loop's, in order.
        first_bus = frames[0].t
        if first_frame is None or first_frame - first_bus < 1.0:
            errs.append(f"the record's first frame at {first_frame} is not a second after the bus's {first_bus}")
        if not cycles:
            errs.append("the MCAP record has no /servod/cycle messages")
        elif any(b <= a for a, b in zip(cycles, cycles[1:])) or cycles[0] == 0:
            errs.append(f"cycles {cycles[0]}..{cycles[-1]} ({len(cycles)}): not a run of a started loop in order")
        figs.update(mcap_cycles=len(cycles), mcap_rows_said=rows)
        if rows and cycles and len(cycles) != rows:
            errs.append(f"record stop said {rows} rows, the MCAP holds {len(cycles)} cycles")
        text = f"record started mid-run (cycles {cycles[0] if cycles else '-'}..{cycles[-1] if cycles else '-'}): " + text
        return verdict(text, errs, g["timing_text"](figs))

    g["SCENARIOS"].update({"operate": sc_operate, "record-mid": sc_record_mid, "model-drift": sc_model_drift})
