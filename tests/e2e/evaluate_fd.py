"""The CAN FD scenario's check (tests/e2e/guest_fd.py), on the host:
registered into tests/e2e/evaluate.py by `register(globals())`.

  fd    servod exited 0 and was active without a fault at the scenario's
        loop rate, kept (measured within 2 %, at most 2 % of the cycles
        without their feedback); on the bus (candump -L, decoded with cantools against
        servo.dbc, which marks valve_command_fd and valve_feedback_fd as
        CAN FD): every SYNC, valve_command_fd, valve_feedback_fd,
        actuator_position and controller_status is an FD frame with
        bit-rate switching (`##1`), heartbeats and SDO classic, no classic
        valve_command, valve_status or valve_pressures once the loop runs;
        one valve_command_fd per record row with the row's current (one
        LSB) and, while active, the dither's part at +-amplitude with the
        half period servod's config gives.
"""

import os

import cantools

COMMAND_FD, FEEDBACK_FD = 0x410, 0x390
CURRENT_LSB_A = 1e-6


def register(g):
    """Adds the scenario's check to tests/e2e/evaluate.py's SCENARIOS."""
    Fail, verdict, common, no_fault = g["Fail"], g["verdict"], g["common"], g["no_fault"]
    read_log, merged_config, median = g["read_log"], g["merged_config"], g["median"]
    SYNC, POSITION, CTRL_STATUS = g["SYNC"], g["POSITION"], g["CTRL_STATUS"]
    COMMAND, VALVE_STATUS, PRESSURES = g["COMMAND"], g["VALVE_STATUS"], g["PRESSURES"]
    STATE_ACTIVE = g["STATE_ACTIVE"]
    loop_rate = g["loop_rate"]

    def is_fd(fr):
        return "##" in fr.text

    def brs(fr):
        return is_fd(fr) and int(fr.text.split("##", 1)[1][0], 16) & 1 == 1

    def sc_fd(ctx, name, figs):
        cfg = merged_config(ctx.repo, ctx.path(name, "toml"))
        loop_hz = float(cfg["control"]["loop_hz"])
        amplitude = float(cfg["control"]["dither"]["amplitude_a"])
        half_period = round(loop_hz / (2 * float(cfg["control"]["dither"]["frequency_hz"])))
        if not cfg["can"].get("fd"):
            raise Fail(f"{name}.toml does not set can.fd")
        frames = read_log(ctx.path(name, "log"))
        if not frames:
            raise Fail(f"{name}.log is empty")
        s, rows = common(ctx, name, figs)
        no_fault(s, rows)
        errs = []
        db = cantools.database.load_file(os.path.join(ctx.repo, "firmware-model/protocol/servo.dbc"))
        for fid in (COMMAND_FD, FEEDBACK_FD):
            if not db.get_message_by_frame_id(fid).is_fd:
                errs.append(f"cantools does not read {fid:#x} as CAN FD")
        first_sync = next((i for i, f in enumerate(frames) if f.id == SYNC and not f.eff), None)
        if first_sync is None:
            raise Fail("no SYNC on the bus")
        cycle = frames[first_sync:]
        # Formats: the cycle's frames FD with BRS, CANopen management classic.
        fd_ids = {SYNC: "sync", COMMAND_FD: "valve_command_fd", FEEDBACK_FD: "valve_feedback_fd",
                  POSITION: "actuator_position", CTRL_STATUS: "controller_status"}
        counts = {n: 0 for n in fd_ids.values()}
        decoded = {COMMAND_FD: [], FEEDBACK_FD: []}
        for i, f in enumerate(cycle):
            if f.eff or f.err or f.rtr:
                continue
            if f.id in fd_ids:
                counts[fd_ids[f.id]] += 1
                if not brs(f):
                    errs.append(f"{fd_ids[f.id]} not an FD frame with BRS: {f.text}")
                    break
                sig = ctx.dec.decode(f)
                if sig is None:
                    errs.append(f"cantools cannot decode {f.text}")
                    break
                if f.id in decoded:
                    decoded[f.id].append((i, f, sig))
            elif f.id in (COMMAND, VALVE_STATUS, PRESSURES):
                errs.append(f"a classic {f.id:#x} in FD mode: {f.text}")
                break
            elif (f.id & 0x780) in (0x700, 0x580, 0x600) and is_fd(f):
                errs.append(f"a CANopen management frame as FD: {f.text}")
                break
        figs.update({"loop_hz": loop_hz, "frames": counts})
        rate, span = loop_rate(ctx, rows, s)
        figs["measured_loop_hz"] = rate
        # The guest keeps the rate: the record's cycles at the configured
        # rate within 2 %, at most 2 % of them without their feedback.
        if rate < 0.98 * loop_hz:
            errs.append(f"the loop ran at {rate:.1f} Hz, not the configured {loop_hz:.0f} Hz "
                        f"({s['loop_figures']['overruns']} overruns): the guest does not keep this rate")
        if s["counters"]["missing_feedback"] > 0.02 * len(rows):
            errs.append(f"{s['counters']['missing_feedback']} of {len(rows)} cycles without their feedback")
        # The record against the bus: row k's command is the k-th
        # valve_command_fd after the first SYNC, with the row's counter.
        cmds = decoded[COMMAND_FD]
        matched = bad_current = bad_dither = 0
        p = 0
        for r in rows:
            found = None
            for q in range(p, min(p + 12, len(cmds))):
                if cmds[q][2]["sync_counter"] == r["sync_counter"]:
                    found = q
                    break
            if found is None:
                continue
            p = found + 1
            matched += 1
            sig = cmds[found][2]
            if abs(sig["current_setpoint"] - r["current_a"]) > CURRENT_LSB_A * 1.01:
                bad_current += 1
            if r["state"] == STATE_ACTIVE and amplitude > 0:
                d = abs(sig["dither_current"])
                if abs(d - amplitude) > CURRENT_LSB_A * 1.01 and d != 0.0:
                    bad_dither += 1
                if d != 0.0 and int(sig["dither_half_period"]) != half_period:
                    bad_dither += 1
        figs.update({"rows": len(rows), "commands_matched": matched, "current_mismatches": bad_current,
                     "dither_mismatches": bad_dither})
        if matched < 0.95 * len(rows):
            errs.append(f"only {matched} of {len(rows)} record rows have their valve_command_fd on the bus")
        if bad_current:
            errs.append(f"{bad_current} valve_command_fd currents differ from servod's record")
        if bad_dither:
            errs.append(f"{bad_dither} valve_command_fd dither fields differ from the config "
                        f"(+-{amplitude} A, half period {half_period})")
        active = [r for r in rows if r["state"] == STATE_ACTIVE]
        figs["active_rows"] = len(active)
        if not active:
            errs.append("servod never became active")
        lat = []
        last_sync_t = None
        for f in cycle:
            if f.id == SYNC:
                last_sync_t = f.t
            elif f.id == COMMAND_FD and last_sync_t is not None:
                lat.append(f.t - last_sync_t)
                last_sync_t = None
        figs["sync_to_command_p50_us"] = median(lat) * 1e6 if lat else None
        figs["missing_feedback"] = s["counters"]["missing_feedback"]
        figs["overruns"] = s["loop_figures"]["overruns"]
        return verdict(
            f"CAN FD at {loop_hz:.0f} Hz (vcan0 MTU 72): {len(rows)} cycles in {span:.1f} s "
            f"({rate:.1f} Hz measured), {len(active)} active",
            errs,
            f"on the bus {counts['sync']} SYNC, {counts['valve_command_fd']} valve_command_fd, "
            f"{counts['valve_feedback_fd']} valve_feedback_fd, {counts['actuator_position']} actuator_position, "
            f"{counts['controller_status']} controller_status, all FD with BRS and decoded by cantools",
            f"{matched} commands matched to the record (current and dither within 1 LSB)",
            f"SYNC to valve_command_fd p50 {figs['sync_to_command_p50_us']:.0f} us" if lat else "no command timing",
            f"missing feedback {figs['missing_feedback']}, overruns {figs['overruns']}",
        )

    g["SCENARIOS"]["fd"] = sc_fd
