"""The identification scenario's check (tests/e2e/guest_identify.py), on
the host: registered into tests/e2e/evaluate.py by `register(globals())`.

  identify  `servod identify --iface vcan0` exited 0 and wrote its JSON,
            a fitted rig file that `servod check-config --rig` takes, and
            the SVG; on the bus (candump, every frame decoded with cantools)
            one valve_command per SYNC; the same plan run on the host with
            `servod identify --simulate NAME.rig.toml` (the same true rig,
            in process, on the SYNC clock as hil-sim in the guest): Eq.
            33's K_v and T_v of the two fits agree within AGREE_SIGMAS of
            their combined one-sigma uncertainties, and both within 5 % of
            the true rig's (identify's figures of its prior, with the true
            rig as the prior).
"""

import json
import math
import os
import subprocess
import tempfile

from guest_identify import M_OMEGA

# How far the bus's fit may be from the in-process one.
AGREE_SIGMAS = 3.0
# The bound on the fitted equivalent transfer function.
TRUE_FRACTION = 0.05


def register(g):
    """Adds the scenario's check to tests/e2e/evaluate.py's SCENARIOS."""
    Fail, verdict, read_text = g["Fail"], g["verdict"], g["read_text"]
    SYNC, COMMAND = g["SYNC"], g["COMMAND"]

    def servod(ctx):
        target = os.environ.get("CARGO_TARGET_DIR") or os.path.join(ctx.repo, "target")
        return os.path.join(target, "release/servod")

    def identify_json(cmd, what):
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise Fail(f"{what} exited {p.returncode}: {p.stderr.strip()[-400:]}")
        return json.loads(p.stdout)

    def sc_identify(ctx, name, figs):
        rc = ctx.rc(name)
        log = read_text(ctx.path(name, "identify.log")).strip()
        if rc != 0:
            raise Fail(f"servod identify exited {rc}: {log[-600:]}")
        with open(ctx.path(name, "json")) as f:
            bus = json.load(f)
        svg = read_text(ctx.path(name, "svg"))
        errs = []
        if "<svg" not in svg:
            errs.append(f"{name}.svg is not an SVG")
        frames = ctx.log(name)
        syncs = sum(1 for f in frames if f.id == SYNC and not f.err)
        commands = sum(1 for f in frames if f.id == COMMAND and not f.err)
        if syncs == 0 or abs(commands - syncs) > 2:
            errs.append(f"{syncs} SYNCs and {commands} valve_commands on the bus")
        cfg = os.path.join(ctx.repo, "tests/e2e/servod-vm.toml")
        prior = os.path.join(ctx.repo, "tests/e2e/rig-vm.toml")
        rig = ctx.path(name, "rig.toml")
        fitted = ctx.path(name, "fitted.toml")
        check = subprocess.run([servod(ctx), "check-config", "--config", cfg, "--rig", fitted, "--json"],
                               capture_output=True, text=True)
        if check.returncode != 0:
            errs.append(f"check-config --rig {name}.fitted.toml exited {check.returncode}: {check.stderr.strip()}")
        with tempfile.TemporaryDirectory() as tmp:
            plan = ["--config", cfg, "--m-omega", M_OMEGA, "--json"]
            sim = identify_json([servod(ctx), "identify", "--simulate", rig, "--rig", prior, "--out", os.path.join(tmp, "sim.toml"), *plan],
                                "servod identify --simulate")
            # The true rig as the prior plans for more stroke at low
            # mOmega: one point is enough for its figures.
            truth = identify_json([servod(ctx), "identify", "--simulate", rig, "--rig", rig,
                                   "--out", os.path.join(tmp, "true.toml"), "--config", cfg,
                                   "--m-omega", "1", "--json"],
                                  "servod identify --simulate of the true rig on itself")
        parts = []
        for key, unit, scale in (("kv_per_s", "1/s", 1.0), ("tv_s", "ms", 1e3)):
            b, s = bus["equivalent_eq33"][key], sim["equivalent_eq33"][key]
            t = truth["equivalent_eq33"][key]["prior"]
            diff = b["value"] - s["value"]
            sigma = math.hypot(b["sigma"], s["sigma"])
            z = diff / sigma if sigma > 0 else math.inf
            figs[f"{key}_bus"], figs[f"{key}_sim"], figs[f"{key}_true"], figs[f"{key}_z"] = \
                b["value"], s["value"], t, z
            parts.append(f"{key} bus {b['value'] * scale:.4g} ± {b['sigma'] * scale:.2g}, in process "
                         f"{s['value'] * scale:.4g} ± {s['sigma'] * scale:.2g} {unit} ({z:+.1f} sigma, "
                         f"{diff / s['value'] * 100:+.2f} %), true {t * scale:.4g} (prior "
                         f"{b['prior'] * scale:.4g})")
            if abs(diff) > AGREE_SIGMAS * sigma:
                errs.append(f"{key}: the bus's fit is {z:+.1f} sigma ({diff / s['value'] * 100:+.2f} %) "
                            f"from the in-process one")
            for what, v in (("bus", b["value"]), ("in-process", s["value"])):
                if abs(v / t - 1.0) > TRUE_FRACTION:
                    errs.append(f"{key}: the {what} fit {v:.4g} is {(v / t - 1) * 100:+.1f} % from the true "
                                f"rig's {t:.4g}")
        rms_um = bus["residuals"]["rms_m"] * 1e6
        figs["rms_um"] = rms_um
        text = (f"{len(bus['frequency_points'])} Fig. 12 points and {len(bus['steps'])} steps over vcan0 "
                f"({syncs} SYNCs, residual rms {rms_um:.2f} um, in process "
                f"{sim['residuals']['rms_m'] * 1e6:.2f} um): " + "; ".join(parts))
        return verdict(text, errs)

    g["SCENARIOS"]["identify"] = sc_identify
