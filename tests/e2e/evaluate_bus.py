"""Judges the bus and node health scenarios of tests/e2e (docs/reliability.md,
tests/e2e/guest_bus.py), on the host: registered into tests/e2e/evaluate.py
by `register(globals())`, they use its Ctx, candump-log reader and DBC
decoder. Each check reads the bus as candump -L recorded it (the error
frames included), servod's summary and record."""

# linux/can/error.h classes (the id bits of an error frame).
CAN_ERR_CRTL, CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x004, 0x040, 0x100
CAN_ERR_CRTL_TX_PASSIVE, CAN_ERR_CRTL_RX_PASSIVE = 0x20, 0x10
# CiA 301 codes of servod's EMCY (docs/reliability.md).
EMCY_BUS_OFF, EMCY_OVERRUN, EMCY_PASSIVE, EMCY_HEARTBEAT, EMCY_RECOVERED = 0x8100, 0x8110, 0x8120, 0x8130, 0x8140
SENSOR_HEARTBEAT, BABBLE_ID = 0x720, 0x001
# Wire time of an 8-byte classic frame, worst-case stuffing (bits).
BITS_8_BYTES = 135
# rx-overflow's flood (tests/e2e/guest_bus.py).
FLOOD_FRAMES = 1000


def register(g):
    """Adds the scenarios' checks to tests/e2e/evaluate.py's SCENARIOS."""
    Fail, verdict, common, judged_run, no_fault = g["Fail"], g["verdict"], g["common"], g["judged_run"], g["no_fault"]
    SYNC, COMMAND, CTRL_STATUS, EMCY_CTRL = g["SYNC"], g["COMMAND"], g["CTRL_STATUS"], g["EMCY_CTRL"]
    STATE_ACTIVE, STATE_FAULT = g["STATE_ACTIVE"], g["STATE_FAULT"]
    read_text, strip_ansi = g["read_text"], g["strip_ansi"]

    def decoded(ctx, frames, fid, start=0, end=None):
        """(index, signals) of the frames with `fid` in frames[start:end]."""
        end = len(frames) if end is None else end
        return [(i, ctx.dec.decode(frames[i])) for i in range(start, end)
                if frames[i].id == fid and not frames[i].err and ctx.dec.decode(frames[i]) is not None]

    def disabled(d):
        return d["control_word"] == 0 and d["current_setpoint"] == 0.0

    def emcys(ctx, frames, start=0, end=None):
        return [(i, d["error_code"]) for i, d in decoded(ctx, frames, EMCY_CTRL, start, end)]

    def error_frames(frames, bits):
        return [i for i, f in enumerate(frames) if f.err and f.id & bits == bits]

    def syncs_until_disabled(ctx, frames, start):
        """SYNCs from frames[start] to the first disabled command, and its index."""
        syncs = 0
        for i in range(start, len(frames)):
            f = frames[i]
            if f.id == SYNC and not f.err:
                syncs += 1
            elif f.id == COMMAND and not f.err:
                d = ctx.dec.decode(f)
                if d is not None and disabled(d):
                    return syncs, i
        return syncs, None

    def counts(s):
        return s.get("bus_health", {}).get("counts", {})

    def sc_bus_off(ctx, name, figs):
        frames = ctx.log(name)
        s, rows = common(ctx, name, figs)
        errs = []
        off = error_frames(frames, CAN_ERR_BUSOFF)
        on = error_frames(frames, CAN_ERR_RESTARTED)
        if not off or not on:
            raise Fail(f"the log has {len(off)} bus-off and {len(on)} restarted error frames, expected one each")
        off, on = off[0], on[0]
        cycles, cut = syncs_until_disabled(ctx, frames, off)
        if cut is None:
            raise Fail("servod never commanded zero current with the valve disabled after the bus off")
        # The error reset EMCY (code 0) of the operator reset ends the fault.
        em = emcys(ctx, frames, off)
        reset = next((i for i, c in em if c == 0), None)
        figs.update(cycles_to_safe=cycles, emcys=[f"{c:#06x}" for _, c in em])
        text = f"bus off: disabled, zero current {cycles} SYNC(s) later; EMCYs {' '.join(figs['emcys'])}"
        if cycles > 5:
            errs.append(f"the safe command came {cycles} cycles after the bus off, more than 5")
        codes = [c for _, c in em]
        if EMCY_BUS_OFF not in codes:
            errs.append("no EMCY 0x8100 after the bus off")
        rec = [i for i, c in em if c == EMCY_RECOVERED]
        if not rec or rec[0] < on:
            errs.append("no EMCY 0x8140 after the restart")
        if reset is None:
            raise Fail(verdict(text, errs + ["no error-reset EMCY (code 0) after SIGUSR2"]))
        # From the cut to the reset: every command disabled, every status fault 0x8100.
        cmds = decoded(ctx, frames, COMMAND, cut, reset)
        stats = decoded(ctx, frames, CTRL_STATUS, cut, reset)
        bad = [d for _, d in cmds if not disabled(d)]
        if bad:
            errs.append(f"{len(bad)} commands between the bus off and the reset not disabled")
        not_fault = [d for _, d in stats if d["state"] != STATE_FAULT or d["fault_code"] != EMCY_BUS_OFF]
        if not stats or not_fault:
            errs.append(f"controller_status between the bus off and the reset not fault 0x8100: {not_fault[:1]}")
        held_s = frames[reset].t - frames[on].t
        after = decoded(ctx, frames, CTRL_STATUS, reset)
        active_again = [i for i, d in after if d["state"] == STATE_ACTIVE]
        if not active_again:
            errs.append("never active again after the reset")
        # The restart row: every node through the boot sequence again.
        log = strip_ansi(read_text(ctx.path(name, "servod.log")))
        rebooted = [r for r in ("valve", "sensor") if f"re-configuring the {r}" in log]
        if "the NMT master re-boots the nodes" not in log or len(rebooted) != 2:
            errs.append(f"the NMT master re-booted {rebooted} after the restart, expected valve and sensor")
        figs["rebooted"] = rebooted
        c = counts(s)
        if (c.get("bus_off"), c.get("restarted")) != (1, 1):
            errs.append(f"summary counts bus_off {c.get('bus_off')}, restarted {c.get('restarted')}")
        if s["fault_code"] != 0:
            errs.append(f"servod ended in fault {s['fault_code']:#06x}")
        figs.update(fault_after_restart_s=held_s, statuses_in_fault=len(stats))
        text += f"; valve and sensor re-booted by the NMT master" if len(rebooted) == 2 else ""
        text += (f"; in fault {held_s:.2f} s past the restart until SIGUSR2 ({len(stats)} statuses fault 0x8100), "
                 f"active again {(frames[active_again[0]].t - frames[reset].t) * 1e3:.0f} ms after the reset"
                 if active_again else "")
        return verdict(text, errs)

    def sc_error_passive(ctx, name, figs):
        frames, s, rows, _ = judged_run(ctx, name, figs)
        errs = []
        ep = [i for i in error_frames(frames, CAN_ERR_CRTL)
              if frames[i].data[1:2] and frames[i].data[1] & (CAN_ERR_CRTL_TX_PASSIVE | CAN_ERR_CRTL_RX_PASSIVE)]
        if not ep:
            raise Fail("no error-passive error frame in the log")
        em = [(i, c) for i, c in emcys(ctx, frames) if c == EMCY_PASSIVE]
        syncs_after = sum(1 for f in frames[ep[0]:] if f.id == SYNC and not f.err)
        span = frames[-1].t - frames[ep[0]].t
        active_after = sum(1 for r in rows if r["state"] == STATE_ACTIVE and r["time_s"] >= rows[-1]["time_s"] - span + 0.3)
        figs.update(passive_emcys=len(em), syncs_after=syncs_after)
        text = (f"error passive: {len(em)} EMCY 0x8120, no fault, {syncs_after} SYNCs in the {span:.2f} s after it, "
                f"bus state {s['bus_health']['state']} at the end")
        if len(em) != 1:
            errs.append(f"{len(em)} EMCY 0x8120, expected exactly 1")
        elif em[0][0] < ep[0]:
            errs.append("EMCY 0x8120 before the error frame")
        if syncs_after < 0.8 * span * ctx.loop_hz:
            errs.append(f"the loop slowed after the error frame: {syncs_after} SYNCs in {span:.2f} s")
        if active_after < 10:
            errs.append("not active after the error frame")
        if counts(s).get("error_passive") != 1 or s["bus_health"]["state"] != "error_passive":
            errs.append(f"summary: {s.get('bus_health')}")
        # The interface as rtnetlink describes it: vcan, said once.
        log = strip_ansi(read_text(ctx.path(name, "servod.log")))
        said = log.count("CAN interface vcan0 is a vcan interface: no controller")
        kind = (s["bus_health"].get("interface") or {}).get("kind")
        if said != 1 or kind != "vcan":
            errs.append(f"servod said {said} times that vcan0 has no controller; summary interface kind {kind}")
        text += f"; link kind {kind} (no controller: said once)"
        return verdict(text, errs, g["timing_text"](figs))

    def sc_heartbeat_loss(ctx, name, figs):
        frames = ctx.log(name)
        s, rows = common(ctx, name, figs)
        log = strip_ansi(read_text(ctx.path(name, "servod.log")))
        errs = []
        hb = [i for i, f in enumerate(frames) if f.id == SENSOR_HEARTBEAT and not f.err]
        if not hb:
            raise Fail("no sensor heartbeat (0x720) on the bus at all")
        last = hb[-1]
        cycles, cut = syncs_until_disabled(ctx, frames, last)
        if cut is None:
            raise Fail("servod never commanded zero current with the valve disabled after the heartbeats stopped")
        gap_ms = (frames[cut].t - frames[last].t) * 1e3
        em = [c for _, c in emcys(ctx, frames, cut)]
        figs.update(silence_to_safe_ms=gap_ms)
        text = f"sensor heartbeat silent: disabled, zero current {gap_ms:.0f} ms after its last heartbeat"
        if gap_ms > 300 + 200:
            errs.append(f"{gap_ms:.0f} ms after the last heartbeat, more than the consumer time 300 ms + 200 ms")
        if EMCY_HEARTBEAT not in em:
            errs.append("no EMCY 0x8130 after the loss")
        if "node 32's heartbeat was lost" not in log:
            errs.append("servod's log does not name node 32")
        if s["fault_code"] != EMCY_HEARTBEAT:
            errs.append(f"summary fault {s['fault_code']:#06x}, expected 0x8130")
        if counts(s).get("heartbeat_lost") != 1:
            errs.append(f"summary counts heartbeat_lost {counts(s).get('heartbeat_lost')}, expected 1")
        act = [r for r in rows if r["state"] == STATE_ACTIVE]
        fault = [r["cycle"] for r in rows if r["state"] == STATE_FAULT]
        if len(act) < 50 or not fault or any(r["cycle"] > fault[0] for r in act):
            errs.append(f"{len(act)} active cycles, fault from {fault[:1]}: not active then fault for good")
        return verdict(text + ", EMCY 0x8130, 'node 32's heartbeat was lost'", errs)

    def sc_babble(ctx, name, figs):
        frames = ctx.log(name)
        s, rows = common(ctx, name, figs)
        errs = []
        b = [i for i, f in enumerate(frames) if f.id == BABBLE_ID and not f.err and not f.eff]
        if not b:
            raise Fail("no babbled frames (id 0x001) in the log")
        t0, t1 = frames[b[0]].t, frames[b[-1]].t
        span = max(t1 - t0, 1e-3)
        load = len(b) * BITS_8_BYTES / span / 1e6
        syncs = sum(1 for f in frames[b[0]:b[-1] + 1] if f.id == SYNC and not f.err)
        rate = syncs / span
        figs.update(babbled=len(b), load=load, loop_hz_during=rate)
        text = f"{len(b)} babbled frames in {span:.2f} s ({load * 100:.0f} % of 1 Mbit/s), loop at {rate:.0f} Hz meanwhile"
        if load < 0.3:
            errs.append(f"the babbler reached {load * 100:.0f} % load only")
        if s["fault_code"] == 0:
            no_fault(s, rows)
            if rate < 0.9 * ctx.loop_hz:
                errs.append(f"no fault, but the loop ran at {rate:.0f} Hz, under 90 % of {ctx.loop_hz:.0f} Hz")
            text += ", no fault"
        else:
            # A fault must be a clean one: disabled from then on.
            first = next((i for i, d in decoded(ctx, frames, CTRL_STATUS) if d["state"] == STATE_FAULT), None)
            later = decoded(ctx, frames, COMMAND, first + 1) if first is not None else []
            if first is None or any(not disabled(d) for _, d in later[2:]):
                errs.append(f"fault {s['fault_code']:#06x} but not disabled after it")
            text += f", fault {s['fault_code']:#06x} (clean: disabled after it)"
        return verdict(text, errs, g["timing_text"](figs))

    def sc_enobufs(ctx, name, figs):
        frames = ctx.log(name)
        s, rows = common(ctx, name, figs)
        events = read_text(ctx.path(name, "events"))
        errs = []
        if "pfifo limit 0: rc 0" not in events or "qdisc del: rc 0" not in events:
            raise Fail(f"tc did not block/unblock the interface: {events.strip().splitlines()[-4:]}")
        gaps = [(frames[i + 1].t - frames[i].t, i) for i in range(len(frames) - 1)]
        gap_s, gi = max(gaps)
        after = decoded(ctx, frames, CTRL_STATUS, gi + 1)
        cmds = decoded(ctx, frames, COMMAND, gi + 1)
        c = s["counters"]
        figs.update(gap_ms=gap_s * 1e3, tx_dropped=c["tx_dropped"])
        text = (f"transmit blocked: {gap_s * 1e3:.0f} ms with nothing on the bus, servod counted "
                f"{c['tx_dropped']} drops, fault {s['fault_code']:#06x} ({s['bus_health'].get('fault')})")
        if gap_s < 0.1:
            errs.append(f"the longest silence on the bus is {gap_s * 1e3:.0f} ms, the block lasted 150 ms")
        if c["tx_dropped"] < 3:
            errs.append("fewer than 3 drops counted")
        if s["fault_code"] != EMCY_OVERRUN:
            errs.append(f"summary fault {s['fault_code']:#06x}, expected 0x8110")
        if not after or after[0][1]["state"] != STATE_FAULT or after[0][1]["fault_code"] != EMCY_OVERRUN:
            errs.append(f"the first controller_status after the block is {after[:1]}, not fault 0x8110")
        if any(not disabled(d) for _, d in cmds):
            errs.append("a command after the block was not disabled")
        if counts(s).get("tx_dropped", 0) < 3:
            errs.append(f"bus_health counts tx_dropped {counts(s).get('tx_dropped')}")
        return verdict(text, errs)

    def sc_rx_overflow(ctx, name, figs):
        frames = ctx.log(name)
        s, rows = common(ctx, name, figs)
        events = read_text(ctx.path(name, "events"))
        log = strip_ansi(read_text(ctx.path(name, "servod.log")))
        errs = []
        if f"cangen {FLOOD_FRAMES} frames of 2A0: rc 0" not in events:
            raise Fail(f"cangen did not write the flood: {events.strip().splitlines()[-4:]}")
        c = s["counters"]
        dropped, unknown = c["rx_overflow"], c["unknown_id"]
        classified = counts(s).get("rx_overflow", 0)
        figs.update(rx_overflow=dropped, unknown_id=unknown)
        text = (f"{FLOOD_FRAMES} frames of 0x2A0 while servod was stopped: the kernel dropped {dropped} "
                f"from its full receive queue (SO_RXQ_OVFL), {unknown} read (unknown_id); "
                f"final state {s['final_state']}, fault {s['fault_code']:#06x}")
        if dropped == 0:
            errs.append("no drop counted (SO_RXQ_OVFL)")
        if classified != dropped:
            errs.append(f"bus_health counts rx_overflow {classified}, counters {dropped}")
        # Every flooded frame was either read or dropped (a few of hil-sim's
        # heartbeats are dropped with them).
        if not (FLOOD_FRAMES <= dropped + unknown <= FLOOD_FRAMES + 50):
            errs.append(f"read {unknown} + dropped {dropped} is not the {FLOOD_FRAMES} sent")
        if "the kernel dropped frames from servod's full receive queue" not in log:
            errs.append("servod did not log the drops")
        return verdict(text, errs)

    g["SCENARIOS"].update({
        "bus-off": sc_bus_off,
        "error-passive": sc_error_passive,
        "heartbeat-loss": sc_heartbeat_loss,
        "babble": sc_babble,
        "enobufs": sc_enobufs,
        "rx-overflow": sc_rx_overflow,
        # The valve resets itself (hil-sim --node-reset): node-reset's checks
        # with its own boot-up in place of the NMT reset.
        "valve-reset": lambda ctx, name, figs: g["sc_node_reset"](ctx, name, figs, self_reset=True),
    })
