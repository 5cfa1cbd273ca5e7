//! `servod run --record FILE.mcap`, read back with the python `mcap`
//! package (daemon/tests/mcap_check.py), not with servod's own code: an
//! indexed file in zstd chunks, the per-cycle channel with its JSON schema
//! and every cycle of the run, the configuration and schedule as metadata;
//! on `--loopback` no CAN frame channel (that one is checked on vcan by
//! the e2e `operate` scenario).
//!
//! This test FAILS, rather than skips, when python3 or `mcap` is missing:
//! `python3 -m pip install mcap` (tools/ensure-deps python).

mod common;

use std::process::Command;

#[test]
fn an_mcap_record_has_every_cycle_for_the_python_reader() {
    let dir = tempfile::tempdir().unwrap();
    let config = common::tolerant_config(dir.path());
    let record = dir.path().join("run.mcap");
    let summary = dir.path().join("summary.json");
    let out = Command::new(assert_cmd::cargo::cargo_bin("servod"))
        .args([
            "run",
            "--loopback",
            "--reference",
            "sine:0.001:2",
            "--duration-s",
            "1",
            "--config",
        ])
        .arg(&config)
        .arg("--record")
        .arg(&record)
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap();
    assert!(out.status.success(), "servod run: {out:?}");
    let check = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mcap_check.py");
    let out = Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .arg(check)
        .arg(&record)
        .arg(&summary)
        .arg(&config)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3: {e}; python3 -m pip install mcap"));
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "mcap_check.py: {said}");
    assert!(said.contains("cycle messages in"), "{said}");
    // --loopback has no interface: no frame channel (README, Observability).
    assert!(said.contains("no frame channel"), "{said}");
    let messages: usize = said.split_whitespace().next().unwrap().parse().unwrap();
    // servod record export --csv: the same cycles as the CSV columns.
    let csv = dir.path().join("run.csv");
    let out = servod()
        .args(["record", "export", "--csv", "--record"])
        .arg(&record)
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "record export: {out:?}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("time_s,cycle,sync_counter,state,"));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), messages);
    // 17 columns; the model estimate's (K_v, its sigma, T_v) from the
    // MCAP record: empty until the piston moved while active, then a
    // finite K_v and sigma.
    assert!(
        rows.iter().all(|r| r.split(',').count() == 17),
        "{}",
        rows[0]
    );
    let kv: Vec<&str> = rows.iter().map(|r| r.split(',').nth(14).unwrap()).collect();
    let first = kv
        .iter()
        .position(|k| !k.is_empty())
        .expect("no model estimate in the record");
    // Finite throughout (wild in the first samples, with a sigma to
    // match), positive at the end.
    let kv: Vec<f64> = kv[first..].iter().map(|k| k.parse().unwrap()).collect();
    assert!(kv.iter().all(|k| k.is_finite()), "{kv:?}");
    assert!(kv[kv.len() - 1] > 0.0, "{kv:?}");
    // plot-record reads the MCAP record as it reads the CSV.
    let svg = dir.path().join("run.svg");
    let out = servod()
        .args(["plot-record", "--record"])
        .arg(&record)
        .arg("--out")
        .arg(&svg)
        .output()
        .unwrap();
    assert!(out.status.success(), "plot-record: {out:?}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    // Not an MCAP file: said so, naming it.
    let out = servod()
        .args(["record", "export", "--csv", "--record"])
        .arg(&config)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("not an MCAP file") && e.contains("servod.toml"),
        "{e}"
    );
}

fn servod() -> Command {
    Command::new(assert_cmd::cargo::cargo_bin("servod"))
}
