"""The operator's scenario of tests/e2e (docs/e2e.md, issue 15), in the
guest: registered into tests/e2e/guest.py by `register(globals())`. servod
runs against hil-sim with its control socket and its metrics endpoint; the
script speaks the socket's JSON lines itself (a plain Unix socket, not
servod's client), scrapes /metrics with urllib, runs `servod ctl` once, and
injects the fault with python-can.

  operate   status; bad requests (not JSON, an unknown command, a bad
            reference, a reference beyond the limit, a line over 64 KiB on
            a connection of its own) with the loop active meanwhile; a
            `reference step:0.002` that the position follows; /metrics;
            an EMCY from the valve (the loop faults 0xff04); `reset` over
            the socket, active again; SIGTERM. Recorded as MCAP: its frame
            channel must hold every frame candump saw meanwhile.

What it leaves in $OUT beside the usual NAME.log/csv/json: NAME.ctl.jsonl
(every request with its response and the guest's uptime), NAME.metrics.txt
(the scrape, checked on the host with promtool), NAME.ctl-status.txt and
NAME.ctl-status.rc (`servod ctl status`), NAME.mcap (servod's --record: the
host reads its frame channel with the python `mcap` package; NAME.csv is its
cycles, by `servod record export --csv`).

  record-mid  servod without a record at its start; `record start` with
            `"format": "mcap"` over the socket once it is active, `record
            stop` 3 s later: the MCAP file servod wrote into its state
            directory, copied to NAME.mcap, whose frame channel (opened mid-run
            on vcan0) must hold every frame candump saw meanwhile.

  model-drift  servod ([model_tracking] reschedule = true) follows a small
            sine (0.1 mm at 1 Hz + 20 µm at 7 Hz) while hil-sim's load mass
            goes from 10 to 40 kg at plant time MODEL_CHANGE_S
            (--rig-change): the estimate in the record's columns, the drift
            warning and the new schedule in servod's log; SIGTERM.
"""

import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request

import can

SCENARIOS = ["operate", "record-mid", "model-drift"]
# hil-sim's plant time of the mass change (servod is active from 3-5 s on).
MODEL_CHANGE_S = 12.0
METRICS = "127.0.0.1:9464"
# An EMCY of the valve (0x080 + 0x10): generic hardware error 0x5000,
# error register bit 0 (CiA 301 EMCY: code LE, register, 5 bytes).
VALVE_EMCY = (0x090, [0x00, 0x50, 0x01, 0, 0, 0, 0, 0])
STATE_ACTIVE, STATE_FAULT = "active", "fault"


class Socket:
    """One connection to servod's control socket; every exchange logged."""

    def __init__(self, path, log, up):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(20.0)
        self.sock.connect(path)
        self.buf = b""
        self.log, self.up = log, up

    def line(self):
        while b"\n" not in self.buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return json.loads(line)

    def ask(self, raw, tag):
        """Sends `raw` (bytes, one line without its newline); the answer."""
        self.sock.sendall(raw + b"\n")
        answer = self.line()
        shown = raw.decode("utf-8", "replace")
        shown = shown if len(shown) < 200 else f"<{len(raw)} bytes>"
        self.log.write(json.dumps({"t": self.up(), "tag": tag, "request": shown, "response": answer}) + "\n")
        return answer

    def status(self, tag="status"):
        return self.ask(b'{"cmd": "status"}', tag)

    def close(self):
        self.sock.close()


def register(g):
    """Adds sc_operate to tests/e2e/guest.py's globals `g`; returns the
    scenario names."""
    up = g["up"]

    def wait_state(conn, state, timeout_s, tag):
        """Polls the status until it says `state`; the last status."""
        end = time.monotonic() + timeout_s
        while True:
            a = conn.status(tag)
            st = (a or {}).get("status") or {}
            if st.get("state") == state or time.monotonic() > end:
                return a
            time.sleep(0.2)

    def active_with_socket(s, log, *opts, record):
        """servod with its control socket and opts, active; a connection to
        the socket once its status says active (tagged status-first)."""
        sock_path = s.path("sock")
        s.start_servod(*opts, "--control-socket", sock_path, record=record)
        s.wait_active()
        if not g["wait_for"](lambda: os.path.exists(sock_path)):
            s.ev("no control socket")
        c = Socket(sock_path, log, up)
        wait_state(c, STATE_ACTIVE, 20.0, "status-first")
        return c

    def sc_operate(s):
        sock_path = s.path("sock")
        log = open(s.path("ctl.jsonl"), "w", buffering=1)
        with s.bus():
            c = active_with_socket(s, log, "--reference", "hold", "--metrics-listen", METRICS, record=s.path("mcap"))
            s.ev("bad requests")
            c.ask(b"status please", "bad-not-json")
            c.ask(b'{"cmd": "launch"}', "bad-unknown-command")
            c.ask(b'{"cmd": "reference", "spec": "step:abc"}', "bad-reference-value")
            c.ask(b'{"cmd": "reference", "spec": "step:0.2"}', "bad-reference-limit")
            c.ask(b'{"cmd": "subscribe", "every_cycles": 0}', "bad-subscribe")
            long = Socket(sock_path, log, up)
            long.ask(b" " * (64 * 1024 + 1), "bad-long-line")
            closed = long.line() is None
            log.write(json.dumps({"t": up(), "tag": "long-line-closed", "closed": closed}) + "\n")
            long.close()
            c.status("status-after-bad")
            time.sleep(0.5)
            c.status("status-before-step")
            s.ev("reference step:0.002")
            c.ask(b'{"cmd": "reference", "spec": "step:0.002"}', "reference-step")
            time.sleep(2.0)
            c.status("status-after-step")
            # servod's own client, as an operator types it.
            with open(s.path("ctl-status.txt"), "w") as out:
                rc = subprocess.call([g["SERVOD"], "ctl", "--socket", sock_path, "status"], stdout=out,
                                     stderr=subprocess.STDOUT)
            g["write"](s.path("ctl-status.rc"), rc)
            try:
                with urllib.request.urlopen(f"http://{METRICS}/metrics", timeout=20) as r:
                    body = r.read().decode()
                    ctype = r.headers.get("Content-Type", "")
            except OSError as e:
                body, ctype = "", f"error: {e}"
            with open(s.path("metrics.txt"), "w") as f:
                f.write(body)
            s.ev(f"metrics scraped: {len(body)} bytes, {ctype}")
            with can.Bus(channel="vcan0", interface="socketcan", can_filters=g["SEND_ONLY"]) as bus:
                m = g["std"](*VALVE_EMCY)
                bus.send(m)
                s.ev(f"injected valve EMCY {g['frame_text'](m)} wall={time.time():.6f}")
            wait_state(c, STATE_FAULT, 10.0, "status-fault")
            time.sleep(0.5)
            c.ask(b'{"cmd": "reset"}', "reset")
            wait_state(c, STATE_ACTIVE, 20.0, "status-active-again")
            time.sleep(0.5)
            c.status("status-last")
            c.close()
            s.stop_servod()
        log.close()
        # The record is MCAP; the host's checks read the cycles as the CSV
        # of the other scenarios, exported by servod itself.
        rc = subprocess.call([g["SERVOD"], "record", "export", "--csv", "--record", s.path("mcap"),
                              "--out", s.path("csv")], stdout=open(s.path("export.log"), "w"),
                             stderr=subprocess.STDOUT)
        s.ev(f"servod record export --csv: exit {rc}")

    def sc_record_mid(s):
        state = s.path("state")
        os.makedirs(state, exist_ok=True)
        log = open(s.path("ctl.jsonl"), "w", buffering=1)
        with s.bus():
            c = active_with_socket(s, log, "--reference", "sine:0.0005:2", "--state-dir", state, record=False)
            time.sleep(1.0)
            s.ev("record start, mcap")
            started = c.ask(b'{"cmd": "record", "action": "start", "format": "mcap"}', "record-start")
            time.sleep(3.0)
            s.ev("record stop")
            c.ask(b'{"cmd": "record", "action": "stop"}', "record-stop")
            time.sleep(0.5)
            c.close()
            s.stop_servod()
        log.close()
        path = ((started or {}).get("record") or {}).get("path")
        if path and os.path.exists(path):
            shutil.copyfile(path, s.path("mcap"))
            s.ev(f"record {path} copied")
        else:
            s.ev(f"no record file: {started}")

    def sc_model_drift(s):
        cfg = s.path("toml")
        with open(g["CFG"]) as f:
            text = f.read()
        # The estimate is compared after 3 s (300 cycles at 100 Hz).
        # At 10 kg the estimate wanders by about 10 % in the guest (its
        # timing noise; five runs: 276-357 1/s against the schedule's 339),
        # the change takes it down by about 40 %: a drift of 0.3 and a 4 s
        # memory tell the two apart.
        text += ("\n[model_tracking]\nreschedule = true\ndrift_fraction = 0.3\nmin_samples = 300\n"
                 "memory_s = 4.0\n")
        with open(cfg, "w") as f:
            f.write(text)
        with s.bus("--rig-change", f"load_mass_kg=40@{MODEL_CHANGE_S}"):
            s.start_servod_with(cfg, "--reference", "sine:0.0001:1+sine:0.00002:7")
            s.wait_active()
            time.sleep(max(0.0, s.sim_started_wall + MODEL_CHANGE_S + 8.0 - time.time()))
            s.stop_servod()
        s.ev(f"rig change at wall={s.sim_started_wall + MODEL_CHANGE_S:.6f}")

    g.update(sc_operate=sc_operate, sc_record_mid=sc_record_mid, sc_model_drift=sc_model_drift)
    return SCENARIOS
