"""The identification scenario of tests/e2e (docs/e2e.md, docs/identify.md,
issue 17 item 1), in the guest: registered into tests/e2e/guest.py by
`register(globals())`.

  identify  hil-sim runs a rig that is not the prior (NAME.rig.toml:
            rig-vm.toml with TRUE_CHANGES: a heavier load and narrower
            orifices), its nodes operational at once (`--nmt auto-start`:
            identify is no NMT master), on `--clock sync` (each SYNC
            advances the plant one period: the guest's scheduling delays
            do not reach the physics); `servod identify --iface vcan0
            --commands-act-from sync`
            with servod-vm.toml's loop rate and limits and rig-vm.toml as
            the prior runs the Fig. 12 points at M_OMEGA and the step
            tests, and writes NAME.fitted.toml, NAME.json (--json) and
            NAME.svg (--plot), its stderr in NAME.identify.log; candump
            records the bus.

evaluate_identify.py runs `servod identify --simulate` of the same rig on
the host and compares.
"""

import re
import subprocess

SCENARIOS = ["identify"]
# What the true rig changes in rig-vm.toml: 2.5x the mass, 0.75x the
# orifice width (both identifiable from position, docs/identify.md).
TRUE_CHANGES = {"load_mass_kg": 25.0, "orifice_width_m": 1.5e-3}
# Fig. 12 points the 100 Hz loop can run within the position limit
# (higher mOmega needs more than 10 cycles a period, lower ones more
# stroke than +-20 mm).
M_OMEGA = "0.5,1"
# servod-vm.toml's 100 Hz.
SYNC_PERIOD_US = 10_000


def true_rig(rig_path):
    """rig-vm.toml with TRUE_CHANGES."""
    with open(rig_path) as f:
        text = f.read()
    for key, value in TRUE_CHANGES.items():
        text, n = re.subn(rf"^{key} = .*$", f"{key} = {value!r}", text, flags=re.M)
        if n != 1:
            raise SystemExit(f"{rig_path} has no single `{key} =` line")
    return text


def register(g):
    """Adds the scenario's sc_* function to tests/e2e/guest.py's globals
    `g`; returns its name."""

    def sc_identify(s):
        rig = s.path("rig.toml")
        with open(rig, "w") as f:
            f.write(true_rig(g["RIG"]))
        s.start_dump()
        s.start_sim(rig=rig, nmt="auto-start", clock=("--clock", "sync", "--sync-period-us", str(SYNC_PERIOD_US)))
        s.ev("hil-sim's rig: " + ", ".join(f"{k} = {v}" for k, v in TRUE_CHANGES.items()))
        s.servod = subprocess.Popen(
            [g["SERVOD"], "identify", "--iface", "vcan0", "--config", g["CFG"], "--rig", g["RIG"],
             "--m-omega", M_OMEGA, "--commands-act-from", "sync", "--out", s.path("fitted.toml"), "--plot", s.path("svg"), "--json"],
            stdout=open(s.path("json"), "w"), stderr=open(s.path("identify.log"), "w"))
        s.ev("servod identify started")
        s.wait_servod()
        s.stop_sim()
        s.stop_dump()

    g["sc_identify"] = sc_identify
    return SCENARIOS
