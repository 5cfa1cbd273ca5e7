//! The rig file as a user writes it, through `servod`: a bad value is
//! reported once, naming the section and the key as written; hil-sim's
//! `[faults]` section is accepted in the same file.

mod common;

use common::servod;
use firmware_model::rig_file::FIG11_TOML;

/// Runs `servod ARGS --rig <file with text>`, expects exit 1, returns stderr.
fn rig_error(args: &[&str], text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(&path, text).unwrap();
    let out = servod()
        .args(args)
        .arg("--rig")
        .arg(&path)
        .assert()
        .code(1)
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(stderr.contains("rig.toml"), "names the file: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

#[test]
fn an_invalid_hydraulics_field_is_reported_once() {
    let text = FIG11_TOML.replace("discharge_coefficient = 0.61", "discharge_coefficient = 2");
    let stderr = rig_error(&["analyze", "step"], &text);
    let message = "rig file key `hydraulics.discharge_coefficient` must be in (0, 1], got 2";
    assert_eq!(stderr.matches(message).count(), 1, "{stderr}");
    assert_eq!(stderr.matches("must be").count(), 1, "{stderr}");
}

#[test]
fn an_invalid_plant_key_is_named_as_written_once() {
    let text = format!("{FIG11_TOML}\n[sensors.piston]\nresolution_m = -1e-6\n");
    let stderr = rig_error(&["check-config"], &text);
    let message = "rig file key `sensors.piston.resolution_m` must be >= 0, got -1e-6";
    assert_eq!(stderr.matches(message).count(), 1, "{stderr}");
    assert_eq!(stderr.matches("must be").count(), 1, "{stderr}");
}

#[test]
fn a_faults_section_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(
        &path,
        format!("{FIG11_TOML}\n[faults]\ndrop_fraction = 0.25\nerror_frame_kind = \"bus-off\"\n"),
    )
    .unwrap();
    servod()
        .args(["check-config", "--json", "--rig"])
        .arg(&path)
        .assert()
        .success();
}

#[test]
fn an_unknown_section_is_still_rejected() {
    let text = format!("{FIG11_TOML}\n[fault]\ndrop_fraction = 0.25\n");
    let stderr = rig_error(&["check-config"], &text);
    assert!(stderr.contains("fault"), "{stderr}");
}
