//! `servod analyze …` as a user runs it: JSON fields, tables, and clear
//! errors for bad input.

mod common;

use common::{fails_with, json, servod, words};

#[test]
fn trapezoid_json() {
    let v = json(&["analyze", "trapezoid", "--json"]);
    let theta = v["theta_s_deg"].as_f64().unwrap();
    let ratio = v["y_m_over_y0"].as_f64().unwrap();
    assert!((theta - 62.0099).abs() < 1e-3, "{theta}");
    assert!((ratio - 0.96262).abs() < 1e-4, "{ratio}");
}

#[test]
fn step_json() {
    let v = json(&["analyze", "step", "--json"]);
    assert!((v["t63_over_m"].as_f64().unwrap() - 0.526_75).abs() < 1e-5);
}

#[test]
fn ramp_json() {
    let v = json(&words("analyze ramp --m-nu 0.1,1,10 --json"));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    assert_eq!(points[1]["m_nu"].as_f64().unwrap(), 1.0);
    // (1/4)(√9 − 1) = 1/2 exactly.
    assert!((points[1]["q_over_nu_tau"].as_f64().unwrap() - 0.5).abs() < 1e-15);
}

#[test]
fn freq_response_json() {
    let v = json(&words(
        "analyze freq-response --m-omega 0.1,0.3,1,3,10 --json",
    ));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 5);
    for p in points {
        assert!(p["gain"].as_f64().unwrap() > 0.0);
        assert!(p["phase_deg"].as_f64().unwrap() < 0.0);
    }
    let corner = v["minus_3db_m_omega"].as_f64().unwrap();
    assert!(corner > 2.5 && corner < 3.5, "{corner}");
}

#[test]
fn tables_are_printed_by_default() {
    let out = servod()
        .args(["analyze", "freq-response", "--m-omega", "1"])
        .assert()
        .success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(text.contains("m Omega") && text.contains("-3 dB"), "{text}");
}

#[test]
fn bad_lists_name_the_value() {
    let cases: [(&[&str], &str); 5] = [
        (
            &["freq-response", "--m-omega", "-1"],
            "-1: m Omega must lie in [1e-12, 1e12]",
        ),
        (&["freq-response", "--m-omega", ""], "'' is not a number"),
        (
            &["freq-response", "--m-omega", "1,abc"],
            "'abc' is not a number",
        ),
        (&["ramp", "--m-nu", "0"], "0 must be a finite number > 0"),
        (
            &["freq-response", "--m-omega", "NaN"],
            "NaN: m Omega must lie in [1e-12, 1e12]",
        ),
    ];
    for (args, needle) in cases {
        fails_with(&[&["analyze"], args].concat(), needle);
    }
}

#[test]
fn response_from_csv_starts_from_rest_and_moves_forward() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("spool.csv");
    // Ramp to 0.3 mm in 1 ms, hold 20 ms.
    std::fs::write(&input, "time_s,spool_m\n0,0\n0.001,0.0003\n0.021,0.0003\n").unwrap();
    let out = servod()
        .args(["analyze", "response", "--input", input.to_str().unwrap()])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let text = String::from_utf8(out).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0][2], 0.0);
    // After 20 ms the piston runs at the steady speed K_v · y (Eq. 15):
    // 372.73 1/s × 0.3 mm = 0.1118 m/s, within 1 %.
    let v = rows[2][2];
    assert!((v - 0.1118).abs() < 0.01 * 0.1118, "{v}");
    assert!(rows[2][3] > rows[1][3] && rows[1][3] > 0.0);
}

#[test]
fn response_rejects_bad_csv_with_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("bad.csv");
    let path = input.to_str().unwrap();
    for (text, needle) in [
        (
            "time_s,spool_m\n0,0\n0.001,zero\n",
            "line 3: spool_m 'zero' is not a number",
        ),
        (
            "0,0\n0.002,0.0001\n0.001,0.0001\n",
            "line 3: time_s = 0.001 does not increase",
        ),
        ("0,0\n0.001,0.01\n", "beyond the stoppers"),
    ] {
        std::fs::write(&input, text).unwrap();
        fails_with(&["analyze", "response", "--input", path], needle);
    }
    fails_with(
        &["analyze", "response", "--input", "/nonexistent.csv"],
        "/nonexistent.csv",
    );
}

#[test]
fn response_rejects_a_bad_rig_file_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("spool.csv");
    std::fs::write(&input, "0,0\n0.001,0.0001\n").unwrap();
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, "[hydraulics]\norifice_width_m = 2e-3\n").unwrap();
    fails_with(
        &[
            "analyze",
            "response",
            "--input",
            input.to_str().unwrap(),
            "--rig",
            rig.to_str().unwrap(),
        ],
        "missing field",
    );
}
