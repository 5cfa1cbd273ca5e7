#!/usr/bin/env python3
"""Judges the end-to-end scenarios on the host (tests/e2e/run, docs/e2e.md).

Reads what tests/e2e/guest.py left in $OUT: the candump -L log of each
scenario (decoded with cantools against firmware-model/protocol/servo.dbc),
servod's --record CSV and --summary-json, hil-sim's --record CSV and log, and
`servod check-config --json` of the same configuration (the prediction).
Prints `PASS name: figures` or `FAIL name: reasons` per scenario, then
`N passed, N failed`; exit status 1 if any failed. Writes the figures to
OUT/results.json.
"""

import argparse
import cmath
import csv
import json
import math
import os
import re
import sys
import tomllib

import cantools

import canopen_log

# Frame ids of the default node ids (docs/protocol.md).
SYNC, EMCY_CTRL, EMCY_VALVE, CTRL_STATUS = 0x080, 0x081, 0x090, 0x181
VALVE_STATUS, POSITION, COMMAND, PRESSURES, SETPOINT = 0x190, 0x1A0, 0x210, 0x290, 0x301
FEEDBACK_TIMEOUT = 0x8130
STATE_INIT, STATE_DISABLED, STATE_HOLD, STATE_ACTIVE, STATE_FAULT = 0, 1, 2, 3, 4
CURRENT_LSB_A = 1e-6
POSITION_LSB_M = 1e-7


class Fail(Exception):
    """A scenario's check failed; the message says why."""


# ---------------------------------------------------------------------------
# Inputs


def parse_toml(path):
    with open(path, "rb") as f:
        return tomllib.load(f)


def merged_config(repo, config_path):
    """servod.example.toml (every key with its default) overlaid by the
    scenario config."""
    base = parse_toml(os.path.join(repo, "servod.example.toml"))
    over = parse_toml(config_path)

    def merge(a, b):
        for k, v in b.items():
            if isinstance(v, dict) and isinstance(a.get(k), dict):
                merge(a[k], v)
            else:
                a[k] = v
        return a

    return merge(base, over)


class Frame:
    __slots__ = ("t", "id", "data", "eff", "rtr", "err", "text")

    def __init__(self, t, fid, data, eff, rtr, err, text):
        self.t, self.id, self.data = t, fid, data
        self.eff, self.rtr, self.err, self.text = eff, rtr, err, text


# ID#DATA, or ID##FDATA for a CAN FD frame (F: its flags nibble, 1 = BRS).
LOG_LINE = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]+)#(#[0-9A-Fa-f])?(R\d?|[0-9A-Fa-f]*)$")


def read_log(path):
    """candump -L lines, parsed by hand: (timestamp) iface ID#DATA (or
    ID##FDATA, an FD frame: its text keeps the `##F`)."""
    frames = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            m = LOG_LINE.match(line)
            if not m:
                raise Fail(f"{os.path.basename(path)}:{n}: not a candump -L line: {line!r}")
            t, _, ident, fd, payload = m.groups()
            eff = len(ident) == 8
            fid = int(ident, 16)
            err = eff and bool(fid & 0x20000000)
            rtr = payload.startswith("R")
            data = b"" if rtr else bytes.fromhex(payload)
            frames.append(Frame(float(t), fid & 0x1FFFFFFF, data, eff, rtr, err, f"{ident}#{fd or ''}{payload}"))
    return frames


def num(text):
    try:
        return float(text)
    except ValueError:
        return float("nan")


def read_record(path):
    """servod --record: one dict per cycle, numbers as float (NaN kept)."""
    rows = []
    with open(path) as f:
        for r in csv.DictReader(f):
            rows.append({k: num(v) for k, v in r.items()})
    for r in rows:
        for k in ("cycle", "sync_counter", "state"):
            r[k] = int(r[k])
    return rows


def read_sim_record(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def read_text(path, default=""):
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return default


def strip_ansi(text):
    return re.sub(r"\x1b\[[0-9;]*m", "", text)


def sim_counters(log_text):
    """hil-sim's closing counters (key=value in its last log line)."""
    line = [l for l in strip_ansi(log_text).splitlines() if "hil-sim stopped" in l]
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", line[-1])} if line else {}


# ---------------------------------------------------------------------------
# Decoding and matching


class Decoder:
    def __init__(self, dbc_path):
        self.db = cantools.database.load_file(dbc_path)
        self.ids = {m.frame_id for m in self.db.messages}
        self.decoded = 0

    def decode(self, fr):
        """The frame's signals in SI units (cantools), or None for frames the
        DBC does not define."""
        if fr.eff or fr.rtr or fr.err or fr.id not in self.ids:
            return None
        msg = self.db.get_message_by_frame_id(fr.id)
        if len(fr.data) != msg.length:
            return None
        self.decoded += 1
        return msg.decode(fr.data, decode_choices=False, scaling=True)


def interop(rows, frames, dec):
    """Matches servod's record with the decoded bus, cycle by cycle, by
    sync_counter in sequence: each record row's SYNC on the bus, the
    valve_command between it and the next SYNC (its current_setpoint must be
    the row's current_a within one LSB), and the actuator_position with the
    same counter that servod used (before the command; its position must be
    the row's position_m within one LSB). Returns the figures and, per
    record row, the log index of its SYNC (or None)."""
    sync_idx = [i for i, f in enumerate(frames) if f.id == SYNC and not f.eff and len(f.data) == 1]
    pos_of_sync = {i: k for k, i in enumerate(sync_idx)}
    p = 0
    matched = cmd_bad = pos_bad = pos_used = late = 0
    max_di = max_dx = 0.0
    row_sync = []
    problems = []
    for r in rows:
        c = r["sync_counter"]
        found = None
        for q in range(p, min(p + 12, len(sync_idx))):
            if frames[sync_idx[q]].data[0] == c:
                found = q
                break
        if found is None:
            row_sync.append(None)
            continue
        p = found + 1
        si = sync_idx[found]
        row_sync.append(si)
        end = sync_idx[found + 1] if found + 1 < len(sync_idx) else len(frames)
        cmd_i = None
        for i in range(si + 1, end):
            f = frames[i]
            if f.id == COMMAND and not f.eff and len(f.data) == 7 and f.data[6] == c:
                cmd_i = i
                break
        if cmd_i is None:
            row_sync[-1] = None
            continue
        matched += 1
        cmd = dec.decode(frames[cmd_i])
        di = abs(cmd["current_setpoint"] - r["current_a"])
        max_di = max(max_di, di)
        if di > CURRENT_LSB_A * (1 + 1e-6):
            cmd_bad += 1
            if len(problems) < 3:
                problems.append(f"cycle {r['cycle']}: bus {cmd['current_setpoint']:.6f} A, record {r['current_a']:.9f} A")
        pos_frame = None
        for i in range(si + 1, cmd_i):
            f = frames[i]
            if f.id == POSITION and not f.eff and len(f.data) == 5 and f.data[4] == c:
                pos_frame = f
        if math.isnan(r["position_m"]):
            if pos_frame is not None:
                late += 1  # on the bus before the command, read after the window
            continue
        if pos_frame is None:
            pos_bad += 1
            if len(problems) < 3:
                problems.append(f"cycle {r['cycle']}: no actuator_position with counter {c} before its command")
            continue
        pos_used += 1
        dx = abs(dec.decode(pos_frame)["position"] - r["position_m"])
        max_dx = max(max_dx, dx)
        if dx > POSITION_LSB_M * (1 + 1e-6):
            pos_bad += 1
            if len(problems) < 3:
                problems.append(f"cycle {r['cycle']}: bus position differs by {dx:.3e} m")
    return {
        "rows": len(rows),
        "matched": matched,
        "command_mismatches": cmd_bad,
        "positions_compared": pos_used,
        "position_mismatches": pos_bad,
        "max_current_diff_a": max_di,
        "max_position_diff_m": max_dx,
        "late_positions": late,
        "problems": problems,
    }, row_sync


def check_interop(name, rows, frames, dec, figs):
    res, row_sync = interop(rows, frames, dec)
    figs["interop"] = res
    if not rows:
        raise Fail("servod's record is empty")
    if res["matched"] < 0.95 * len(rows):
        raise Fail(f"only {res['matched']} of {len(rows)} recorded cycles found on the bus (SYNC + valve_command)")
    if res["command_mismatches"] or res["position_mismatches"]:
        raise Fail(
            f"bus and record disagree: {res['command_mismatches']} currents, "
            f"{res['position_mismatches']} positions ({'; '.join(res['problems'])})"
        )
    return row_sync


def interop_text(figs):
    r = figs["interop"]
    return (
        f"bus=record in {r['matched']}/{r['rows']} cycles "
        f"(current max diff {r['max_current_diff_a'] * 1e6:.2f} uA, "
        f"{r['positions_compared']} positions max diff {r['max_position_diff_m'] * 1e7:.2f} x 0.1 um)"
    )


# ---------------------------------------------------------------------------
# Figures


def active_rows(rows):
    return [r for r in rows if r["state"] == STATE_ACTIVE]


def dither_average(pts, n):
    """(t, x, r) samples averaged over n consecutive cycles (one dither
    period): the dither moves the piston back and forth at its own
    frequency, and what the equivalent transfer function of Eq. 49 (and so
    the schedule) describes is the motion averaged over a dither period.
    Each average is placed at the mean time of its samples; windows with a
    missing position are dropped."""
    if n <= 1:
        return pts
    out = []
    for i in range(len(pts) - n + 1):
        w = pts[i:i + n]
        out.append((sum(p[0] for p in w) / n, sum(p[1] for p in w) / n, w[-1][2]))
    return out


def fit_sine(ts, ys, omega):
    """Least squares y = a + b sin(wt) + c cos(wt): the phasor b + j c is
    returned as the complex amplitude of sin (so arg is the phase)."""
    s = [[0.0] * 3 for _ in range(3)]
    v = [0.0] * 3
    for t, y in zip(ts, ys):
        basis = (1.0, math.sin(omega * t), math.cos(omega * t))
        for i in range(3):
            v[i] += basis[i] * y
            for j in range(3):
                s[i][j] += basis[i] * basis[j]
    # Gaussian elimination (3x3).
    for i in range(3):
        piv = s[i][i]
        for j in range(i + 1, 3):
            f = s[j][i] / piv
            for k in range(3):
                s[j][k] -= f * s[i][k]
            v[j] -= f * v[i]
    x = [0.0] * 3
    for i in (2, 1, 0):
        x[i] = (v[i] - sum(s[i][k] * x[k] for k in range(i + 1, 3))) / s[i][i]
    return complex(x[1], x[2])


def predicted_step(p, step_m, loop_hz, delay_cycles, duration_s=1.0, band=0.01):
    """The scheduled model of firmware-model's control::model::predict_step,
    with the linear valve map v = K_v y_d (clamped at the spool limit) and the
    constant lag T_v: y_d = clamp(K_p e), transport delay (delay_cycles - 0.5)
    periods, zero-order hold, integrated exactly. Returns (t63, settling)."""
    kv, tv, kp, lim = p["kv_per_s"], p["tv_s"], p["kp_m_per_m"], p["spool_limit_m"]
    period = 1.0 / loop_hz
    transport = max(delay_cycles - 0.5, 0.0) * period
    x = v = 0.0
    applied = 0.0
    queue = []
    t63 = None
    last_outside = 0.0
    last = (0.0, 0.0)
    n = int(math.ceil(duration_s * loop_hz))

    def advance(x, v, y, dt):
        target = kv * y
        decay = math.exp(-dt / tv)
        return x + target * dt + (v - target) * tv * (1 - decay), target + (v - target) * decay

    for k in range(n + 1):
        t = k * period
        frac = x / step_m
        if t63 is None and frac >= 1 - math.exp(-1):
            lt, lf = last
            t63 = lt + (t - lt) * ((1 - math.exp(-1)) - lf) / (frac - lf) if frac > lf else t
        if abs(frac - 1) > band:
            last_outside = t
        last = (t, frac)
        queue.append((t + transport, max(-lim, min(lim, kp * (step_m - x)))))
        now, end = t, t + period
        while queue and queue[0][0] < end:
            at, y = queue.pop(0)
            if at > now:
                x, v = advance(x, v, applied, at - now)
                now = at
            applied = y
        x, v = advance(x, v, applied, end - now)
    return t63, last_outside


def closed_loop(p, omega, loop_hz, delay_cycles):
    """Position/reference of the scheduled linear model at omega: valve
    K_v/(1 + T_v s), piston 1/s, law y_d = K_p e + v_r/K_v (the velocity
    feed-forward servod's law adds), delay T_d = delay_cycles periods (the
    model's transport delay of delay_cycles - 1/2 periods plus the half
    period of the zero-order hold):
    x/r = e^{-s T_d} (K + s) / (T_v s^2 + s + K e^{-s T_d}), K = K_p K_v."""
    s = 1j * omega
    k = p["kp_m_per_m"] * p["kv_per_s"]
    d = cmath.exp(-s * delay_cycles / loop_hz)
    h = d * (k + s) / (p["tv_s"] * s * s + s + k * d)
    h_no_ff = d * k / (p["tv_s"] * s * s + s + k * d)
    return h, h_no_ff


# ---------------------------------------------------------------------------
# Scenarios


class Ctx:
    def __init__(self, args):
        self.out = args.out
        self.repo = args.repo
        self.dec = Decoder(os.path.join(args.repo, "firmware-model/protocol/servo.dbc"))
        with open(args.predict) as f:
            self.pred = json.load(f)
        self.cfg = merged_config(args.repo, args.config or os.path.join(args.repo, "tests/e2e/servod-vm.toml"))
        c = self.cfg["control"]
        self.loop_hz = float(c["loop_hz"])
        self.timeout_cycles = int(c["feedback_timeout_cycles"])
        self.ramp_s = float(c["ramp_down_s"])
        self.delay_cycles = float(c["delay_cycles"])
        self.dither_a = float(c["dither"]["amplitude_a"])
        self.dither_hz = float(c["dither"]["frequency_hz"])
        self.dither_cycles = int(round(self.loop_hz / self.dither_hz)) if self.dither_a > 0 else 1
        self.sim_timeout_s = sim_timeout_ms(os.path.join(args.repo, "tests/e2e/guest.py")) / 1000.0

    def path(self, name, ext):
        return os.path.join(self.out, f"{name}.{ext}")

    def exists(self, name, ext):
        return os.path.exists(self.path(name, ext))

    def log(self, name):
        if not self.exists(name, "log"):
            raise Fail(f"no candump log {name}.log (the guest did not run this scenario)")
        frames = read_log(self.path(name, "log"))
        if not frames:
            raise Fail(f"{name}.log is empty")
        for fr in frames:
            self.dec.decode(fr)
        return frames

    def record(self, name, ext="csv"):
        if not self.exists(name, ext):
            raise Fail(f"servod wrote no record {name}.{ext}; servod said: {self.servod_tail(name)}")
        return read_record(self.path(name, ext))

    def summary(self, name):
        if not self.exists(name, "json"):
            raise Fail(f"servod wrote no summary {name}.json; servod said: {self.servod_tail(name)}")
        with open(self.path(name, "json")) as f:
            s = json.load(f)
        s["counters"] = dict(s["counters"])
        return s

    def servod_tail(self, name):
        lines = strip_ansi(read_text(self.path(name, "servod.log"))).strip().splitlines()
        return " | ".join(lines[-3:]) if lines else "(no log)"

    def rc(self, name, what="servod.rc"):
        t = read_text(self.path(name, what)).strip()
        return int(t) if t else None


def sim_timeout_ms(guest_py):
    m = re.search(r"^SIM_TIMEOUT_MS = (\d+)", read_text(guest_py), re.M)
    if not m:
        raise Fail(f"no SIM_TIMEOUT_MS in {guest_py}")
    return float(m.group(1))


def verdict(text, errs, *figures):
    """A scenario's line: its text and figures, or Fail with what went wrong."""
    if errs:
        raise Fail(text + ": " + "; ".join(errs))
    return "; ".join((text, *figures))


def judged_run(ctx, name, figs, may_fault=False):
    """The common part of a scenario with servod: its exit status, summary
    and record, no fault (unless may_fault), and the bus matched against
    the record. Returns (frames, summary, rows, row_sync)."""
    frames = ctx.log(name)
    s, rows = common(ctx, name, figs)
    if not may_fault:
        no_fault(s, rows)
    return frames, s, rows, check_interop(name, rows, frames, ctx.dec, figs)


def no_fault(s, rows):
    if s["fault_code"] != 0:
        raise Fail(f"servod ended in fault {s['fault_code']:#06x}")
    faults = [r["cycle"] for r in rows if r["state"] == STATE_FAULT]
    if faults:
        raise Fail(f"servod was in fault from cycle {faults[0]}")


def loop_rate(ctx, rows, s):
    span = rows[-1]["time_s"] - rows[0]["time_s"]
    rate = (len(rows) - 1) / span if span > 0 else 0.0
    return rate, span


def common(ctx, name, figs, expect_rc=0):
    s = summary_figs(ctx, name, figs, expect_rc)
    return s, ctx.record(name)


def summary_figs(ctx, name, figs, expect_rc=0):
    """servod's exit status (expect_rc) and summary; its loop figures into
    figs. The summary."""
    rc = ctx.rc(name)
    if rc != expect_rc:
        raise Fail(f"servod exited {rc}, expected {expect_rc}: {ctx.servod_tail(name)}")
    s = ctx.summary(name)
    lf = s["loop_figures"]
    figs["cycles"] = lf["cycles"]
    figs["overruns"] = lf["overruns"]
    figs["wakeup_p99_us"] = lf["wakeup_latency_us"]["p99"]
    figs["receive_p50_us"] = lf["receive_latency_us"]["p50"]
    figs["missing_feedback"] = s["counters"]["missing_feedback"]
    return s


def feedback_lateness(frames, loop_hz):
    """How late hil-sim's valve_status answered each SYNC on the bus: (p99,
    max) in s and how many answers came more than one period late."""
    sent = {}
    lat = []
    for f in frames:
        if f.id == SYNC and len(f.data) == 1:
            sent[f.data[0]] = f.t
        elif f.id == VALVE_STATUS and len(f.data) == 7 and f.data[6] in sent:
            lat.append(f.t - sent.pop(f.data[6]))
    lat.sort()
    if not lat:
        return 0.0, 0.0, 0
    return lat[min(len(lat) - 1, int(0.99 * len(lat)))], lat[-1], sum(1 for x in lat if x > 1.0 / loop_hz)


def timing_text(figs):
    return (
        f"{figs['cycles']} cycles, {figs['overruns']} overruns, {figs['missing_feedback']} incomplete, "
        f"wake-up p99 {figs['wakeup_p99_us']:.0f} us, feedback p50 {figs['receive_p50_us']:.0f} us"
    )


def median(values):
    v = sorted(values)
    n = len(v)
    return 0.0 if n == 0 else (v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2]))


def step_metrics(raw, x0, step, n_avg, hold_s=0.1, tail_s=0.5, judge_s=None):
    """t63, 2 % settling, final error and the ripple of a step response.
    raw: (t since the step, x, r) per cycle. t63 and settling use the
    position averaged over the dither period (dither_average); settling =
    entered the +-2 % band and stayed in it for hold_s; the final error is
    the median of the averaged error over the last tail_s (robust to the
    odd late sample of the guest); in band = the fraction of the averaged
    samples inside the 2 % band from judge_s on (default: from settling)."""
    pts = dither_average(raw, n_avg)
    target = x0 + (1 - math.exp(-1)) * step
    t63 = None
    for (ta, xa, _), (tb, xb, _) in zip(pts, pts[1:]):
        if (xb - target) * math.copysign(1, step) >= 0:
            t63 = ta + (tb - ta) * (target - xa) / (xb - xa) if xb != xa else tb
            break
    band = 0.02 * abs(step)
    err = [(t, r - x) for t, x, r in pts]
    settle = None
    for i, (t, _) in enumerate(err):
        window = [e for tt, e in err[i:] if tt <= t + hold_s]
        if err[-1][0] >= t + hold_s and all(abs(e) <= band for e in window):
            settle = t
            break
    end_t = err[-1][0] if err else 0.0
    tail = [e for t, e in err if t >= end_t - tail_s]
    final = median(tail)
    rms = math.sqrt(sum(e * e for e in tail) / len(tail)) if tail else float("nan")
    start = judge_s if judge_s is not None else settle
    after = [e for t, e in err if start is not None and t >= start]
    inside = sum(1 for e in after if abs(e) <= band) / len(after) if after else 0.0
    worst = max((abs(e) for e in after), default=float("nan"))
    ripple = max((abs(x - a) for (t, x, _), (_, a, _) in zip(raw[n_avg // 2:], pts) if t >= end_t - tail_s), default=0.0)
    peak = max(((x - x0) / step for _, x, _ in pts), default=0.0)
    return {
        "t63_s": t63, "settling_2pct_s": settle, "final_error_m": final, "tail_rms_error_m": rms, "band_m": band,
        "fraction_in_band": inside, "in_band_from_s": start, "max_error_in_band_window_m": worst,
        "dither_ripple_m": ripple, "overshoot": max(peak - 1, 0.0), "end_s": end_t,
    }


def sc_step(ctx, name, figs):
    frames, s, rows, _ = judged_run(ctx, name, figs)
    act = active_rows(rows)
    if len(act) < 50:
        raise Fail(f"only {len(act)} active cycles")
    ref0 = act[0]["reference_m"]
    k = next((i for i, r in enumerate(act) if abs(r["reference_m"] - ref0) > 1e-6), None)
    if k is None:
        raise Fail("the reference never stepped")
    step = act[k]["reference_m"] - ref0
    t_step = act[k]["time_s"]
    before = [r["position_m"] for r in act[max(0, k - 4 * ctx.dither_cycles):k] if not math.isnan(r["position_m"])]
    x0 = sum(before) / len(before) if before else ref0
    raw = [(r["time_s"] - t_step, r["position_m"], r["reference_m"]) for r in act[k:] if not math.isnan(r["position_m"])]
    p63, psettle = predicted_step(ctx.pred, step, ctx.loop_hz, ctx.delay_cycles, band=0.02)
    # Judged from twice the predicted settling time (+ one dither period) on.
    judge = 2.0 * psettle + ctx.dither_cycles / ctx.loop_hz
    m = step_metrics(raw, x0, step, ctx.dither_cycles, hold_s=ctx.dither_cycles / ctx.loop_hz, judge_s=judge)
    p63_1mm, _ = predicted_step(ctx.pred, 1e-3, ctx.loop_hz, ctx.delay_cycles)
    cc = ctx.pred["predicted_1mm_step_t63_s"]
    figs.update(m)
    figs.update(step_m=step, predicted_t63_s=p63, predicted_settling_2pct_s=psettle,
                model_1mm_t63_s=p63_1mm, check_config_1mm_t63_s=cc)
    # The model here must reproduce servod's own prediction (same model), so
    # that the prediction printed is the analysis'.
    if abs(p63_1mm - cc) > 0.15 * cc:
        raise Fail(f"the model here gives a 1 mm t63 of {p63_1mm * 1e3:.1f} ms, servod check-config {cc * 1e3:.1f} ms")
    t63, settle, final = m["t63_s"], m["settling_2pct_s"], m["final_error_m"]
    fmt = lambda v, k=1e3, f=".1f": "never" if v is None else format(v * k, f)  # noqa: E731
    text = (
        f"{step * 1e3:.1f} mm step: t63 {fmt(t63)} ms (predicted {p63 * 1e3:.1f} ms; check-config "
        f"1 mm {cc * 1e3:.1f} ms), 2 % settling {fmt(settle, f='.0f')} ms (predicted {psettle * 1e3:.0f} ms), "
        f"final error {final * 1e6:+.1f} um (rms {m['tail_rms_error_m'] * 1e6:.0f} um over the last 0.5 s), overshoot {m['overshoot'] * 100:.1f} %, "
        f"{m['fraction_in_band'] * 100:.0f} % in the 2 % band from {judge * 1e3:.0f} ms on, worst "
        f"{m['max_error_in_band_window_m'] * 1e6:.0f} um (position averaged over the {ctx.dither_cycles}-cycle dither period; ripple +-{m['dither_ripple_m'] * 1e6:.0f} um)"
    )
    errs = []
    if t63 is None or not (0.75 * p63 <= t63 <= 1.3 * p63):
        errs.append("t63 outside 0.75..1.3 x predicted")
    if settle is None or settle > judge:
        errs.append("did not enter the 2 % band within 2 x the predicted settling time (+ one dither period)")
    if abs(final) > 0.01 * abs(step):
        errs.append(f"final error beyond 1 % of the step ({0.01 * abs(step) * 1e6:.0f} um)")
    # Late answers of the guest's hil-sim sample the dither ripple (+-0.3 mm)
    # at the wrong moment now and then, so single excursions out of the band
    # happen; what must not happen is a loop that does not stay there.
    if m["fraction_in_band"] < 0.6:
        errs.append("less than 60 % of the time in the 2 % band from then on")
    if not m["tail_rms_error_m"] <= m["band_m"]:
        errs.append("rms error over the last 0.5 s beyond the 2 % band")
    return verdict(text, errs, interop_text(figs), timing_text(figs))


def sc_sine(ctx, name, figs):
    frames, s, rows, _ = judged_run(ctx, name, figs)
    act = active_rows(rows)
    m = re.search(r"sine:([0-9.e-]+):([0-9.e-]+)@([0-9.e-]+)", read_text(ctx.path(name, "events")))
    amp, freq, at = (float(g) for g in m.groups()) if m else (0.002, 2.0, 0.5)
    omega = 2 * math.pi * freq
    # The reference program's own time is the cycle count (a slot skipped
    # after an overrun delays the trajectory), so both are fitted against it.
    c0 = act[0]["cycle"]
    tc = lambda r: (r["cycle"] - c0) / ctx.loop_hz  # noqa: E731
    t_start = at + 0.5  # half a second (> 10 closed-loop time constants) to settle
    periods = int((tc(act[-1]) - t_start) * freq)
    if periods < 2:
        raise Fail(f"only {periods} whole periods recorded")
    t_end = t_start + periods / freq
    win = [r for r in act if t_start <= tc(r) < t_end and not math.isnan(r["position_m"])]
    ts = [tc(r) for r in win]
    skipped = round((win[-1]["time_s"] - win[0]["time_s"]) * ctx.loop_hz) - (win[-1]["cycle"] - win[0]["cycle"])
    pr = fit_sine(ts, [r["reference_m"] for r in win], omega)
    px = fit_sine(ts, [r["position_m"] for r in win], omega)
    h = px / pr
    gain, phase = abs(h), math.degrees(cmath.phase(h))
    hm, hm_noff = closed_loop(ctx.pred, omega, ctx.loop_hz, ctx.delay_cycles)
    mg, mp = abs(hm), math.degrees(cmath.phase(hm))
    # The dither: a square wave of 2 x loop_hz / frequency_hz cycles.
    signs = [r["dither_sign"] for r in act]
    flips = sum(1 for a, b in zip(signs, signs[1:]) if a * b < 0)
    expect_flips = (len(signs) - 1) * 2 * float(ctx.cfg["control"]["dither"]["frequency_hz"]) / ctx.loop_hz
    resid = [r["position_m"] - (px * cmath.exp(1j * omega * t)).imag for r, t in zip(win, ts)]
    mean = sum(resid) / len(resid)
    rms = math.sqrt(sum((e - mean) ** 2 for e in resid) / len(resid))
    figs.update(
        amplitude_m=abs(pr), frequency_hz=freq, periods=periods, gain=gain, phase_deg=phase,
        model_gain=mg, model_phase_deg=mp, model_gain_without_feed_forward=abs(hm_noff),
        model_phase_without_feed_forward_deg=math.degrees(cmath.phase(hm_noff)),
        dither_flips=flips, residual_rms_m=rms, skipped_slots=skipped,
    )
    text = (
        f"{abs(pr) * 1e3:.2f} mm at {freq:g} Hz over {periods} periods: gain {gain:.3f} "
        f"(model {mg:.3f}), phase {phase:+.1f} deg (model {mp:+.1f} deg; without the "
        f"feed-forward {abs(hm_noff):.3f}, {math.degrees(cmath.phase(hm_noff)):+.1f} deg), "
        f"residual (dither ripple, noise) {rms * 1e6:.0f} um rms, dither {flips} sign changes, "
        f"{skipped} slots skipped"
    )
    errs = []
    if abs(gain - mg) > 0.08:
        errs.append("gain more than 0.08 from the model")
    if abs(phase - mp) > 8.0:
        errs.append("phase more than 8 deg from the model")
    if flips < 0.9 * expect_flips:
        errs.append(f"dither: {flips} sign changes, expected about {expect_flips:.0f}")
    return verdict(text, errs, interop_text(figs), timing_text(figs))


def sc_sensor_loss(ctx, name, figs):
    frames, s, rows, _ = judged_run(ctx, name, figs, may_fault=True)
    n = ctx.timeout_cycles
    pos = [i for i, f in enumerate(frames) if f.id == POSITION and len(f.data) == 5]
    if not pos:
        raise Fail("no actuator_position on the bus at all")
    last = pos[-1]
    c_last = frames[last].data[4]
    # The SYNC that last position answered, then count the SYNCs up to the
    # first disabled command (control word 0, current 0).
    sync_last = max(i for i in range(last) if frames[i].id == SYNC and frames[i].data[:1] == bytes([c_last]))
    syncs = 0
    cut = None
    for i in range(sync_last + 1, len(frames)):
        f = frames[i]
        if f.id == SYNC:
            syncs += 1
        elif f.id == COMMAND and len(f.data) == 7:
            d = ctx.dec.decode(f)
            if d["control_word"] == 0 and d["current_setpoint"] == 0.0:
                cut = i
                break
    if cut is None:
        raise Fail("servod never commanded zero current with the valve disabled after the sensor fell silent")
    after = frames[cut:]
    emcy = [(i, ctx.dec.decode(f)) for i, f in enumerate(after) if f.id == EMCY_CTRL]
    status = [ctx.dec.decode(f) for f in after if f.id == CTRL_STATUS]
    later_cmds = [ctx.dec.decode(f) for f in after if f.id == COMMAND and len(f.data) == 7]
    silent_ms = (frames[cut].t - frames[last].t) * 1e3
    figs.update(cycles_to_cut=syncs, configured_cycles=n, silent_to_cut_ms=silent_ms)
    text = (
        f"sensor silent after SYNC {c_last}: zero current + disable {syncs} cycles later "
        f"(configured {n}), {silent_ms:.0f} ms after its last frame"
    )
    errs = []
    if syncs > n:
        errs.append(f"took {syncs} cycles, more than the configured {n}")
    if not emcy:
        errs.append("no EMCY 0x081")
    else:
        code = emcy[0][1]["error_code"]
        figs["emcy_code"] = code
        text += f", EMCY 0x081 code {code:#06x} register {emcy[0][1]['error_register']:#04x}"
        if code != FEEDBACK_TIMEOUT:
            errs.append(f"EMCY code {code:#06x}, expected 0x8130")
        if emcy[0][0] > 3:
            errs.append("EMCY not right after the disabling command")
    if not status or status[0]["state"] != STATE_FAULT or status[0]["fault_code"] != FEEDBACK_TIMEOUT:
        errs.append(f"controller_status after the cut: {status[:1]}")
    else:
        text += f", controller_status state {status[0]['state']} fault {status[0]['fault_code']:#06x}"
    bad = [d for d in later_cmds if d["control_word"] != 0 or d["current_setpoint"] != 0.0]
    if bad:
        errs.append(f"{len(bad)} later commands not disabled/zero")
    if s["fault_code"] != FEEDBACK_TIMEOUT:
        errs.append(f"summary fault code {s['fault_code']:#06x}")
    faulted = [r for r in rows if r["state"] == STATE_FAULT]
    if not faulted:
        errs.append("the record shows no fault state")
    act_before = [r for r in rows if r["state"] == STATE_ACTIVE]
    if len(act_before) < 50:
        errs.append(f"only {len(act_before)} active cycles before the loss")
    return verdict(text + f", {len(later_cmds)} disabled commands after", errs, interop_text(figs))


def sc_foreign(ctx, name, figs):
    frames, s, rows, _ = judged_run(ctx, name, figs)
    injected = read_log(ctx.path(name, "inject.log"))
    # What servod should do with each (docs/e2e.md): its kernel filter passes
    # 0x190, 0x290, 0x090, 0x710, 0x1A0, 0x2A0, 0x0A0, 0x720, 0x301, 0x080
    # (mask 0x7FF, so 29-bit and remote frames with those ids too).
    passing = {0x190, 0x290, 0x090, 0x710, 0x1A0, 0x2A0, 0x0A0, 0x720, 0x301, 0x080}
    want = {"unknown": 0, "filtered": 0, "wrong_length": 0, "malformed": 0, "eff_rtr": 0, "stale": 0}
    lengths = {VALVE_STATUS: 7, POSITION: 5, PRESSURES: 6}
    for f in injected:
        if f.id not in passing:
            want["filtered"] += 1
        elif f.eff or f.rtr:
            want["eff_rtr"] += 1
        elif f.id not in ctx.dec.ids:
            want["unknown"] += 1
        elif len(f.data) != lengths.get(f.id, len(f.data)):
            want["wrong_length"] += 1
        elif f.id == VALVE_STATUS and (f.data[0] & 0xC0 or f.data[1]):
            want["malformed"] += 1
        elif f.data[-1] == 0:
            want["malformed"] += 1
        else:
            want["stale"] += 1
    on_bus = {fr.text.upper() for fr in frames}
    missing = [f.text for f in injected if f.text.upper() not in on_bus]
    c = s["counters"]
    rate, span = loop_rate(ctx, rows, s)
    stale_positions = {round(ctx.dec.db.get_message_by_frame_id(POSITION).decode(f.data)["position"], 7)
                       for f in injected if f.id == POSITION and not f.eff and not f.rtr and len(f.data) == 5 and f.data[4]}
    stale_positions.discard(0.0)
    used_stale = [r["cycle"] for r in rows if round(r["position_m"], 7) in stale_positions]
    sim = sim_counters(read_text(ctx.path(name, "sim.log")))
    figs.update(injected=len(injected), expected=want, counters={k: c[k] for k in
                ("unknown_id", "wrong_length", "malformed", "stale", "future", "repeated", "ignored")},
                loop_rate_hz=rate, hil_sim=sim)
    text = (
        f"{len(injected)} injected: unknown_id {c['unknown_id']} (expected {want['unknown']}), "
        f"wrong_length {c['wrong_length']} ({want['wrong_length']}), malformed {c['malformed']} "
        f"({want['malformed']} + {want['eff_rtr']} 29-bit/remote), stale {c['stale']} (>= {want['stale']}), "
        f"{want['filtered']} outside the kernel filter not seen; loop {rate:.1f} Hz over {span:.2f} s, no fault, "
        f"no stale position used"
    )
    errs = []
    if missing:
        errs.append(f"not on the bus: {missing}")
    if c["wrong_length"] != want["wrong_length"]:
        errs.append("wrong_length count")
    # A 29-bit or remote frame is refused by the codec and counted as
    # malformed (Counters::malformed: "RTR or extended ids").
    if c["unknown_id"] != want["unknown"]:
        errs.append("unknown_id count")
    if c["malformed"] != want["malformed"] + want["eff_rtr"]:
        errs.append("malformed count")
    if c["stale"] < want["stale"]:
        errs.append("stale count")
    if used_stale:
        errs.append(f"a stale position was used in cycles {used_stale[:5]}")
    if rate < 0.95 * ctx.loop_hz or len(rows) < 0.9 * span * ctx.loop_hz:
        errs.append(f"loop rate {rate:.1f} Hz")
    if sim.get("wrong_length", 0) or sim.get("unknown_id", 0) or sim.get("malformed", 0):
        errs.append(f"hil-sim counted foreign frames its filter should drop: {sim}")
    return verdict(text, errs, interop_text(figs), timing_text(figs))


def sc_bus_setpoint(ctx, name, figs):
    frames, s, rows, row_sync = judged_run(ctx, name, figs)
    sp = [(i, ctx.dec.decode(f)["position"]) for i, f in enumerate(frames) if f.id == SETPOINT and len(f.data) == 4]
    if len(sp) < 2:
        raise Fail(f"{len(sp)} position_setpoint frames on the bus")
    act = [k for k, r in enumerate(rows) if r["state"] == STATE_ACTIVE]
    if not act:
        raise Fail("never active")
    origin = rows[act[0]]["reference_m"]
    errs = []
    results = []
    prev_target = origin
    for n, (i, target) in enumerate(sp):
        # The first record row whose SYNC follows the frame on the bus: from
        # the row after it on, the reference must be the setpoint (servod
        # reads it in the receive window of that cycle or the one before).
        first = next((k for k, si in enumerate(row_sync) if si is not None and si > i), None)
        if first is None:
            errs.append(f"no cycle after setpoint {n + 1}")
            continue
        nxt = sp[n + 1][0] if n + 1 < len(sp) else len(frames)
        last = max((k for k, si in enumerate(row_sync) if si is not None and si < nxt), default=first)
        # ... up to the row before the last SYNC ahead of the next setpoint
        # (that row's receive window may already hold the next one).
        seg = [r for r in rows[first + 1:last] if r["state"] == STATE_ACTIVE]
        wrong = [r["cycle"] for r in seg if abs(r["reference_m"] - target) > 1e-9]
        if wrong:
            errs.append(f"setpoint {target * 1e3:+.1f} mm: reference differs in cycles {wrong[:3]}")
        if len(seg) < 40:
            errs.append(f"setpoint {target * 1e3:+.1f} mm held only {len(seg)} cycles")
            continue
        t0 = rows[first]["time_s"]
        raw = [(r["time_s"] - t0, r["position_m"], r["reference_m"]) for r in seg if not math.isnan(r["position_m"])]
        m = step_metrics(raw, prev_target, target - prev_target, ctx.dither_cycles, tail_s=0.3)
        m["setpoint_m"] = target
        results.append(m)
        span = abs(target - prev_target)
        if m["t63_s"] is None:
            errs.append(f"setpoint {target * 1e3:+.1f} mm: never reached 63 %")
        if abs(m["final_error_m"]) > max(0.02 * span, 20e-6):
            errs.append(f"setpoint {target * 1e3:+.1f} mm: final error {m['final_error_m'] * 1e6:+.1f} um beyond 2 % of the move")
        prev_target = target
    before = [r for k, r in enumerate(rows) if r["state"] == STATE_ACTIVE and row_sync[k] is not None and row_sync[k] < sp[0][0]]
    if any(abs(r["reference_m"] - origin) > 1e-9 for r in before[:-1]):
        errs.append("the reference moved before the first setpoint")
    figs["setpoints"] = results
    text = f"{len(sp)} position_setpoint frames followed: " + ", ".join(
        f"{r['setpoint_m'] * 1e3:+.1f} mm (t63 {r['t63_s'] * 1e3:.0f} ms, final error {r['final_error_m'] * 1e6:+.1f} um)"
        for r in results if r["t63_s"] is not None
    ) + f"; held the activation position {origin * 1e3:+.3f} mm until the first"
    return verdict(text, errs, interop_text(figs), timing_text(figs))


def sc_shutdown(ctx, name, figs):
    frames, s, rows, _ = judged_run(ctx, name, figs)
    events = read_text(ctx.path(name, "events"))
    if "SIGTERM" not in events:
        raise Fail("SIGTERM was not sent")
    last_active = max((k for k, r in enumerate(rows) if r["state"] == STATE_ACTIVE), default=None)
    if last_active is None:
        raise Fail("never active")
    ramp = [r for r in rows[last_active + 1:] if r["state"] == STATE_HOLD]
    tail = rows[last_active + 1:]
    n = int(math.ceil(ctx.ramp_s * ctx.loop_hz))
    p = ctx.pred
    law_max = p["spool_limit_m"] / (p["kp_m_per_m"] / p["gain_a_per_m"]) + ctx.dither_a
    errs = []
    over = [(k + 1, r["current_a"]) for k, r in enumerate(ramp) if abs(r["current_a"]) > (1 - (k + 1) / n) * law_max + 1e-9]
    if len(ramp) + 1 != n:
        errs.append(f"the ramp lasted {len(ramp)} cycles before the disabled one, expected {n - 1}")
    if over:
        errs.append(f"current above the ramp's bound in ramp cycles {over[:3]}")
    if not tail or tail[-1]["state"] != STATE_DISABLED or tail[-1]["current_a"] != 0.0:
        errs.append("the record does not end disabled at zero current")
    cmds = [ctx.dec.decode(f) for f in frames if f.id == COMMAND and len(f.data) == 7]
    last_cmd = cmds[-1]
    if last_cmd["control_word"] != 0 or last_cmd["current_setpoint"] != 0.0:
        errs.append(f"last valve_command on the bus: {last_cmd}")
    before = max(abs(r["current_a"]) for r in rows[max(0, last_active - 10):last_active + 1])
    vemcy = [ctx.dec.decode(f) for f in frames if f.id == EMCY_VALVE]
    if any(e["error_code"] != 0 for e in vemcy):
        errs.append("the valve reported an EMCY after the shutdown")
    # After the last command no SYNC comes, so no valve_status either: the
    # valve's last state change is in hil-sim's log.
    changes = re.findall(r"valve: device state from=(\w+) to=(\w+)", strip_ansi(read_text(ctx.path(name, "sim.log"))))
    valve_end = changes[-1][1] if changes else "?"
    if valve_end != "Disabled":
        errs.append(f"the valve ended {valve_end}, expected Disabled")
    if sim_counters(read_text(ctx.path(name, "sim.log"))).get("timeouts", 0):
        errs.append("the valve's receive timeout tripped")
    figs.update(ramp_cycles=len(ramp), expected_ramp_cycles=n - 1, current_before_a=before,
                ramp_currents_a=[r["current_a"] for r in ramp], exit_code=ctx.rc(name))
    text = (
        f"SIGTERM: exit 0, current {before * 1e3:.2f} mA -> "
        + " -> ".join(f"{abs(r['current_a']) * 1e3:.2f}" for r in ramp)
        + f" -> 0 mA over {len(ramp)} hold cycles (bound (1-k/{n}) x {law_max * 1e3:.2f} mA), "
        f"last command control word {last_cmd['control_word']:#06x} at {last_cmd['current_setpoint']:.6f} A, "
        f"valve {valve_end}, no valve EMCY"
    )
    # Then servod's NMT commands of the shutdown ([canopen.*] on_shutdown,
    # default pre-operational), after the last command.
    try:
        left = canopen_log.shutdown_nmt(frames, node_ids(ctx))
        last_cmd_i = max(i for i, f in enumerate(frames) if f.id == COMMAND)
        early = [r for r, (i, _) in left.items() if i < last_cmd_i]
        if early:
            errs.append(f"NMT pre-operational to the {early} before the last valve_command")
        text += ", then NMT enter pre-operational: both nodes' heartbeats say pre-operational"
    except canopen_log.Problem as e:
        errs.append(str(e))
    return verdict(text, errs, interop_text(figs))


def sc_restart(ctx, name, figs):
    frames = ctx.log(name)
    killed = ctx.rc(name, "killed.rc")
    s, rows = common(ctx, name, figs)
    no_fault(s, rows)
    events = read_text(ctx.path(name, "events"))
    errs = []
    if killed != 137:
        errs.append(f"the first servod exited {killed}, expected 137 (SIGKILL)")
    # The first servod's commands stop; the valve's own timeout trips.
    vemcy = [(i, ctx.dec.decode(f)) for i, f in enumerate(frames) if f.id == EMCY_VALVE]
    trips = [(i, d) for i, d in vemcy if d["error_code"] == FEEDBACK_TIMEOUT]
    if not trips:
        raise Fail("the valve never fell back to fail-safe (no EMCY 0x090 code 0x8130)")
    ti = trips[0][0]
    last_cmd = max(i for i in range(ti) if frames[i].id == COMMAND)
    gap_ms = (frames[ti].t - frames[last_cmd].t) * 1e3
    first_sync_after = next((i for i in range(ti, len(frames)) if frames[i].id == SYNC), None)
    if first_sync_after is None:
        raise Fail("no SYNC after the restart")
    statuses = [(i, ctx.dec.decode(frames[i])["status_word"]) for i in range(first_sync_after, len(frames))
                if frames[i].id == VALVE_STATUS and len(frames[i].data) == 7]
    first_status = statuses[0][1] if statuses else None
    resets = [d for i, d in vemcy if i > ti and d["error_code"] == 0]
    # The restarted servod's reset edge: a valve_command with bit 3 (R).
    r_bits = [i for i in range(first_sync_after, len(frames)) if frames[i].id == COMMAND
              and len(frames[i].data) == 7 and ctx.dec.decode(frames[i])["control_word"] & 0x0008]
    sim = read_sim_record(ctx.path(name, "sim.csv")) if ctx.exists(name, "sim.csv") else []
    states = []
    for r in sim:
        if not states or states[-1] != r["state"]:
            states.append(r["state"])
    act = active_rows(rows)
    figs.update(killed_rc=killed, timeout_gap_ms=gap_ms, first_status_after=first_status,
                valve_states=states, restarted_active_cycles=len(act))
    text = (
        f"SIGKILL (exit {killed}): valve EMCY 0x8130 {gap_ms:.0f} ms after the last command "
        f"(hil-sim timeout {ctx.sim_timeout_s * 1e3:.0f} ms), first valve_status after the restart "
        f"{first_status:#06x}" if first_status is not None else "no valve status after the restart"
    )
    text += (f"; {len(r_bits)} commands with the reset bit R, valve EMCY 0x0000; valve states "
             f"{' > '.join(states)}; restarted servod active for {len(act)} cycles")
    if not (ctx.sim_timeout_s * 1e3 - 5 <= gap_ms <= ctx.sim_timeout_s * 1e3 + 100):
        errs.append("the valve's fail-safe did not come at its receive timeout")
    if first_status is None or not first_status & 0x0010:
        errs.append("the restarted servod did not find the valve in FAULT (status bit 4)")
    if not r_bits:
        errs.append("the restarted servod never sent the reset bit R")
    if not resets:
        errs.append("the valve did not clear its fault (no EMCY 0x0000)")
    after_fault = states[states.index("fault"):] if "fault" in states else []
    want_seq = ["fault", "disabled", "hold", "active"]
    it = iter(after_fault)
    if not all(w in it for w in want_seq):
        errs.append(f"hil-sim's record does not go {' > '.join(want_seq)} after the kill")
    if len(act) < 50:
        errs.append("the restarted servod was active for fewer than 50 cycles")
    # The restarted servod found both nodes operational (the first one was
    # killed): NMT enter pre-operational, then the whole boot sequence again,
    # before its first SYNC.
    _, every, _ = boot_in_front(ctx, name, frames)
    for role, seqs in every.items():
        second = [b for b in seqs if b.start > ti]
        if not second:
            errs.append(f"the restarted servod did not configure the {role}")
        elif second[0].preop is None or second[0].arrival != "operational":
            errs.append(f"the restarted servod's boot of the {role}: arrived {second[0].arrival}, "
                        f"NMT pre-operational {'sent' if second[0].preop is not None else 'not sent'}")
        elif second[0].nmt_start > first_sync_after:
            errs.append(f"the restarted servod sent SYNC before it started the {role}")
        else:
            text += f"; again: {second[0].text()}"
    try:
        check_interop(name, rows, frames[first_sync_after:], ctx.dec, figs)
    except Fail as e:
        errs.append(str(e))
    return verdict(text, errs, interop_text(figs))


def sc_replay(ctx, name, figs):
    src = read_log(os.path.join(ctx.repo, "docs/candump-step.log"))
    undecoded = [f.text for f in src if ctx.dec.decode(f) is None]
    got = read_log(ctx.path(name, "log"))
    rc = ctx.rc(name, "canplayer.rc")
    a = [f.text.upper() for f in src]
    b = [f.text.upper() for f in got]
    dur_src = src[-1].t - src[0].t
    dur_got = got[-1].t - got[0].t if got else 0.0
    figs.update(frames=len(src), replayed=len(got), duration_s=dur_src, replay_duration_s=dur_got)
    text = (
        f"docs/candump-step.log: {len(src)} frames, all decoded by cantools; canplayer replayed "
        f"{len(got)} in {dur_got:.3f} s (recorded {dur_src:.3f} s)"
    )
    errs = []
    if rc != 0:
        errs.append(f"canplayer exited {rc}")
    if undecoded:
        errs.append(f"{len(undecoded)} frames cantools cannot decode: {undecoded[:3]}")
    if a != b:
        k = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        errs.append(f"replay differs from the file at frame {k}")
    if dur_src > 0 and not (0.8 * dur_src <= dur_got <= 1.5 * dur_src):
        errs.append("replay timing off")
    return verdict(text + ", same frames in the same order", errs)


def node_ids(ctx):
    """[(node id, role)] of the valve and the sensor, as servod-vm.toml has them."""
    n = ctx.cfg["nodes"]
    return [(int(n["valve"]), "valve"), (int(n["sensor"]), "sensor")]


def eds_paths(ctx):
    return {r: os.path.join(ctx.repo, f"firmware-model/protocol/{r}.eds") for r in ("valve", "sensor")}


def boot_in_front(ctx, name, frames=None):
    """The boot sequence in front of the scenario's log (canopen_log), or
    Fail naming the node and the object."""
    frames = frames if frames is not None else ctx.log(name)
    try:
        return canopen_log.first_boot(frames, node_ids(ctx), eds_paths(ctx))
    except canopen_log.Problem as e:
        raise Fail(f"CANopen boot: {e}") from e


def check_boot(ctx, name, figs):
    """Every scenario with servod: the decoded log shows each node's
    boot-up, then servod's SDO configuration (0x1000, 0x1018, the writes,
    the read-backs) and NMT start, then the first SYNC; the configured
    values are those of servod-vm.toml."""
    boots, _, bf = boot_in_front(ctx, name)
    figs["canopen_boot"] = bf
    cv = ctx.cfg["canopen"]
    # servod.example.toml spells out [canopen.valve]; the sensor has the same defaults.
    hb = lambda role: int(cv.get(role, {}).get("heartbeat_ms", cv["valve"]["heartbeat_ms"]))  # noqa: E731
    want = {("valve", (0x1017, 0)): hb("valve"),
            ("sensor", (0x1017, 0)): hb("sensor"),
            ("valve", (0x1400, 5)): int(cv["valve"].get("command_timeout_ms", ctx.sim_timeout_s * 1e3))}
    errs = []
    for (role, addr), v in want.items():
        got = boots[role].value_of.get(addr)
        if got != v:
            errs.append(f"{role} {addr[0]:#06x}:{addr[1]:02x} written {got}, servod-vm.toml says {v}")
    if want[("valve", (0x1400, 5))] != round(ctx.sim_timeout_s * 1e3):
        errs.append("the valve's receive timeout servod writes is not hil-sim's --command-timeout-ms")
    if errs:
        raise Fail("CANopen boot: " + "; ".join(errs))
    return canopen_log.boot_text(boots, bf)


def sc_node_reset(ctx, name, figs, self_reset=False):
    """The valve reset mid-run (NMT reset node from the guest; with
    `self_reset`, by itself: hil-sim --node-reset, no NMT frame): servod
    faults naming it, boots and configures it again, stays in fault until
    the operator's reset (SIGUSR2), then goes active."""
    frames = ctx.log(name)
    s, rows = common(ctx, name, figs)
    row_sync = check_interop(name, rows, frames, ctx.dec, figs)
    boots, every, _ = boot_in_front(ctx, name, frames)
    valve, sensor = node_ids(ctx)[0][0], node_ids(ctx)[1][0]
    events = read_text(ctx.path(name, "events"))
    m = re.search(r"SIGUSR2 wall=([0-9.]+)", events)
    if not m:
        raise Fail(f"SIGUSR2 was not sent (events: {events.strip().splitlines()[-3:]})")
    t_usr2 = float(m.group(1))
    nmt_resets = [i for i, f in enumerate(frames) if f.id == 0x000 and f.data in (bytes([0x81, valve]), bytes([0x81, 0]))]
    if self_reset:
        if nmt_resets:
            raise Fail("an NMT reset node on the bus: the valve was to reset by itself")
        # Its power-on boot-up first, then the one of its own reset.
        boot_ups = [i for i, f in enumerate(frames) if f.id == 0x700 + valve and f.data == bytes([0])]
        if len(boot_ups) < 2:
            raise Fail(f"{len(boot_ups)} boot-up messages of the valve in the log, expected 2 (power-on, reset)")
        reset = boot_ups[1]
    elif nmt_resets:
        reset = nmt_resets[0]
    else:
        raise Fail("no NMT reset node of the valve in the log")
    bootup = next((i for i in range(reset, len(frames)) if frames[i].id == 0x700 + valve and frames[i].data == bytes([0])), None)
    if bootup is None:
        raise Fail("the valve sent no boot-up after the NMT reset")
    fault_i = next((i for i in range(bootup, len(frames)) if frames[i].id == CTRL_STATUS
                    and ctx.dec.decode(frames[i]) and ctx.dec.decode(frames[i])["state"] == STATE_FAULT), None)
    if fault_i is None:
        raise Fail("servod did not fault after the valve's boot-up")
    fault_code = ctx.dec.decode(frames[fault_i])["fault_code"]
    syncs_to_fault = sum(1 for i in range(bootup, fault_i) if frames[i].id == SYNC)
    again = [b for b in every["valve"] if b.start > bootup]
    if not again:
        raise Fail("the valve was not configured again after its reset (no SDO upload of 0x1000)")
    rb = again[0]
    sensor_again = [b for b in every["sensor"] if b.start > reset]
    log = strip_ansi(read_text(ctx.path(name, "servod.log")))
    named = f"node {valve} sent a boot-up message while running"
    errs = []
    if named not in log:
        errs.append(f"servod's log does not name the node ('{named}')")
    if f"re-configuring the valve" not in log:
        errs.append("servod's log does not say it re-configures the valve")
    if fault_code != FEEDBACK_TIMEOUT:
        errs.append(f"controller_status fault code {fault_code:#06x}, expected {FEEDBACK_TIMEOUT:#06x} (node lost)")
    # The node's reset, not the feedback timeout (50 cycles), faulted the loop.
    if syncs_to_fault > 10:
        errs.append(f"the fault came {syncs_to_fault} cycles after the boot-up")
    if sensor_again:
        errs.append("the sensor was configured again, though only the valve reset")
    if frames[rb.nmt_start].t >= t_usr2:
        errs.append("the valve's NMT start came after SIGUSR2: the re-configuration was not done before the reset")
    # The record after the NMT reset: fault until SIGUSR2, never ready or
    # active before the valve's NMT start, active again after the reset.
    # (Until servod sees the boot-up, the loop runs on: the rows from the
    # first with the fault on.)
    after = [(k, r) for k, r in enumerate(rows) if row_sync[k] is not None and row_sync[k] > fault_i]
    early = [r["cycle"] for k, r in after if r["state"] in (STATE_HOLD, STATE_ACTIVE) and row_sync[k] < rb.nmt_start]
    if early:
        errs.append(f"ready/active before the valve was configured again (cycles {early[:3]})")
    before_usr2 = [(k, r) for k, r in after if frames[row_sync[k]].t < t_usr2]
    not_fault = [r["cycle"] for k, r in before_usr2 if r["state"] != STATE_FAULT]
    if not_fault:
        errs.append(f"left the fault before the operator's reset (cycles {not_fault[:3]})")
    held = sum(1 for k, r in before_usr2 if row_sync[k] > rb.nmt_start)
    act = [(k, r) for k, r in after if r["state"] == STATE_ACTIVE]
    if not act:
        errs.append("never active again after the reset")
    elif frames[row_sync[act[0][0]]].t < t_usr2:
        errs.append("active again before SIGUSR2")
    if len(act) < 30:
        errs.append(f"only {len(act)} active cycles after the reset")
    t = lambda i: frames[i].t  # noqa: E731
    figs.update(reset_to_fault_ms=(t(fault_i) - t(reset)) * 1e3, cycles_bootup_to_fault=syncs_to_fault,
                reconfigure_ms=(t(rb.nmt_start) - t(rb.start)) * 1e3, fault_held_after_configured=held,
                active_after_reset=len(act), fault_code=fault_code)
    react = (t(row_sync[act[0][0]]) - t_usr2) * 1e3 if act else float("nan")
    how = "the valve reset itself (hil-sim --node-reset)" if self_reset else "NMT reset of the valve"
    text = (
        f"{how}: boot-up, controller fault {fault_code:#06x} {syncs_to_fault} cycles later "
        f"('{named}'), re-configured in {(t(rb.nmt_start) - t(rb.start)) * 1e3:.0f} ms ({rb.text(long=True)}), "
        f"still in fault for {held} cycles until SIGUSR2, active {react:.0f} ms after it ({len(act)} cycles); "
        f"sensor {sensor:#04x} not touched"
    )
    return verdict(text, errs, interop_text(figs))


SCENARIOS = {
    "step": sc_step,
    "sine": sc_sine,
    "sensor-loss": sc_sensor_loss,
    "foreign": sc_foreign,
    "bus-setpoint": sc_bus_setpoint,
    "shutdown": sc_shutdown,
    "restart": sc_restart,
    "replay": sc_replay,
    "node-reset": sc_node_reset,
}

# The bus and node health scenarios (docs/reliability.md).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import evaluate_bus  # noqa: E402

evaluate_bus.register(globals())
# The operator's scenario: control socket, servod ctl, /metrics (issue 15).
import evaluate_ops  # noqa: E402

evaluate_ops.register(globals())
# The soak on vcan (tests/e2e/guest_soak.py).
import evaluate_soak  # noqa: E402

evaluate_soak.register(globals())
# CAN FD mode (issue 16): the FD frames decoded against the DBC.
import evaluate_fd  # noqa: E402

evaluate_fd.register(globals())
# servod identify over vcan0 (issue 17): against servod identify --simulate.
import evaluate_identify  # noqa: E402

evaluate_identify.register(globals())


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True, help="the guest's $OUT")
    ap.add_argument("--repo", required=True)
    ap.add_argument("--predict", required=True, help="servod check-config --json of the scenario config")
    ap.add_argument("--config", help="servod config of the scenarios (default tests/e2e/servod-vm.toml)")
    ap.add_argument("--harness-rc", type=int, default=0)
    ap.add_argument("--vm-seconds", type=float, default=0.0)
    ap.add_argument("scenarios", nargs="*")
    args = ap.parse_args()
    names = args.scenarios or list(SCENARIOS)
    passed = failed = 0
    results = {}
    try:
        ctx = Ctx(args)
    except Exception as e:  # noqa: BLE001 - report, never crash without the summary line
        ctx = None
        setup_error = f"{type(e).__name__}: {e}"
    for name in names:
        figs = {}
        try:
            if ctx is None:
                raise Fail(f"evaluation could not start: {setup_error}")
            if args.harness_rc not in (0,) and not os.path.exists(os.path.join(args.out, f"{name}.events")):
                raise Fail(f"tests/vm/run-on-vcan exited {args.harness_rc} before this scenario ran")
            try:
                line = SCENARIOS[name](ctx, name, figs)
                if ctx.exists(name, "servod.log"):
                    line += "; " + check_boot(ctx, name, figs)
            except Fail as e:
                # Say so when the guest could not keep real time: hil-sim
                # (the plant) answering SYNCs a period or more late.
                if ctx.exists(name, "log") and name != "replay":
                    p99, worst, late = feedback_lateness(read_log(ctx.path(name, "log")), ctx.loop_hz)
                    if late:
                        raise Fail(f"{e} [hil-sim answered {late} SYNCs more than a period late, up to "
                                   f"{worst * 1e3:.0f} ms: the guest fell behind real time]") from e
                raise
            print(f"PASS {name}: {line}")
            passed += 1
            results[name] = {"pass": True, "summary": line, "figures": figs}
        except Fail as e:
            print(f"FAIL {name}: {e}")
            failed += 1
            results[name] = {"pass": False, "reason": str(e), "figures": figs}
        except Exception as e:  # noqa: BLE001 - a crash in a check is a failure of that scenario
            print(f"FAIL {name}: the check crashed: {type(e).__name__}: {e}")
            failed += 1
            results[name] = {"pass": False, "reason": f"crash: {e}", "figures": figs}
    if os.path.isdir(args.out):
        with open(os.path.join(args.out, "results.json"), "w") as f:
            json.dump({"vm_seconds": args.vm_seconds, "harness_rc": args.harness_rc, "scenarios": results},
                      f, indent=2, default=str)
    print(f"{passed} passed, {failed} failed")
    return 1 if failed or args.harness_rc not in (0,) else 0


if __name__ == "__main__":
    sys.exit(main())
