//! `servod analyze dither | static-load | transfer-function` and
//! `servod design` as a user runs them: JSON fields and errors that name
//! the value.

mod common;

use common::{fails_with, json, servod, words};
use serde_json::Value;

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("field {key} missing or not a number in {v}"))
}

#[test]
fn dither_json_has_alpha_beta_zeta_and_q_t() {
    let v = json(&words(
        "analyze dither --m-omega 0.1,1,3,10 --offset-ratio 0.1 --json",
    ));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    assert_eq!(num(&points[0], "m_omega"), 0.1);
    for p in points {
        let zeta = num(p, "zeta_a") + num(p, "zeta_b") + num(p, "zeta_c");
        assert!((zeta - num(p, "zeta")).abs() < 1e-12);
        assert!((num(p, "q_t") - (zeta - num(p, "zeta_negative_half"))).abs() < 1e-12);
        assert!(num(p, "alpha") > 0.0 && num(p, "beta") > 0.0);
        assert_eq!(num(p, "offset_ratio"), 0.1);
    }
    // Fig. 8: alpha -> 1/sqrt2 for small m Omega and falls with it.
    assert!((num(&points[0], "alpha") - 0.7064).abs() < 1e-4);
    assert!(num(&points[3], "alpha") < num(&points[2], "alpha"));
    assert_eq!(v["constants"].as_array().unwrap().len(), 9);
}

#[test]
fn static_load_json_has_the_grid() {
    let v = json(&words("analyze static-load --m-omega 5 --offset-ratio 0,0.2,0.4 --load-ratio 0,0.2,0.4,0.6 --json"));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 12);
    for p in points {
        num(p, "offset_ratio");
        num(p, "load_ratio");
        num(p, "q_t");
    }
    assert_eq!(num(&points[0], "q_t"), 0.0);
    // A load opposing the motion slows the piston.
    assert!(num(&points[5], "q_t") < num(&points[4], "q_t"));
    assert!(num(&v, "beta") > 0.0);
}

#[test]
fn transfer_function_json_without_and_with_dither() {
    let v = json(&["analyze", "transfer-function", "--json"]);
    assert_eq!(num(&v, "equation"), 33.0);
    assert!((num(&v, "gain_per_s") - 372.733).abs() < 1e-3);
    assert!(v["m_omega"].is_null());
    let v = json(&words(
        "analyze transfer-function --dither-amplitude-m 1e-4 --dither-frequency-hz 200 --json",
    ));
    assert_eq!(num(&v, "equation"), 49.0);
    let m_omega = num(&v, "m_omega");
    assert!(m_omega > 3.0 && m_omega < 3.3, "{m_omega}");
    assert!(num(&v, "gain_per_s") > 0.0 && num(&v, "time_constant_s") > 0.0);
    assert_eq!(v["coefficients"].as_str(), Some("table"));
    fails_with(
        &[
            "analyze",
            "transfer-function",
            "--dither-amplitude-m",
            "1e-4",
        ],
        "--dither-frequency-hz",
    );
    fails_with(
        &[
            "analyze",
            "transfer-function",
            "--dither-amplitude-m",
            "1e-2",
            "--dither-frequency-hz",
            "200",
        ],
        "stoppers",
    );
}

#[test]
fn design_json_reproduces_the_fig11_rig() {
    // v_m and omega_m of the Fig. 11 rig (K_v y_a and 1/T_v of Eq. 33).
    let v = json(&words("design --max-speed-m-s 0.22364 --max-spool-m 0.6e-3 --bandwidth-rad-s 199.81 --load-mass-kg 10 --friction-n 58.84 --piston-area-m2 1.374e-4 --json"));
    assert!((num(&v, "orifice_width_m") / 2.0e-3 - 1.0).abs() < 1e-4);
    assert!((num(&v, "supply_pressure_pa") / 1.96133e6 - 1.0).abs() < 1e-4);
    assert!((num(&v, "check_max_speed_m_s") / 0.22364 - 1.0).abs() < 1e-9);
    assert!((num(&v, "check_bandwidth_rad_s") / 199.81 - 1.0).abs() < 1e-9);
    assert!(v["dither"].is_null());
    let v = json(&words("design --max-speed-m-s 0.2 --max-spool-m 0.6e-3 --bandwidth-rad-s 200 --load-mass-kg 10 --friction-n 58.84 --supply-pressure-pa 2e6 --dither-m-omega 10 --json"));
    let d = &v["dither"];
    assert_eq!(num(d, "m_omega"), 10.0);
    assert!(num(d, "frequency_hz") > 0.0);
    assert!((num(&v, "check_bandwidth_rad_s") / 200.0 - 1.0).abs() < 1e-9);
}

#[test]
fn bad_values_are_named() {
    fails_with(
        &["analyze", "dither", "--m-omega", "-1"],
        "-1: m Omega must lie in [1e-12, 1e12]",
    );
    fails_with(
        &[
            "analyze",
            "dither",
            "--m-omega",
            "1",
            "--offset-ratio",
            "1.5",
        ],
        "1.5 must be a finite number with |y_d/y_m| <= 1",
    );
    fails_with(
        &[
            "analyze",
            "static-load",
            "--offset-ratio",
            "0",
            "--load-ratio",
            "0,-1",
        ],
        "-1 must be a finite number with |lambda| < 1",
    );
    let base = words(
        "design --max-spool-m 0.6e-3 --bandwidth-rad-s 200 --load-mass-kg 10 --piston-area-m2 1e-4",
    );
    let mut args = base.to_vec();
    args.extend(["--max-speed-m-s", "-1", "--friction-n", "50"]);
    fails_with(&args, "-1 must be a finite number > 0");
    let mut args = base.to_vec();
    args.extend(["--max-speed-m-s", "0.2", "--friction-n", "-5"]);
    fails_with(&args, "-5 must be a finite number >= 0");
    let mut args = base.to_vec();
    args.extend(words(
        "--max-speed-m-s 0.2 --friction-n 50 --supply-pressure-pa 2e6",
    ));
    fails_with(&args, "cannot be used with");
    let mut args = base.to_vec();
    args.extend(words(
        "--max-speed-m-s 0.2 --friction-n 50 --discharge-coefficient 1.5",
    ));
    fails_with(
        &args,
        "'--discharge-coefficient <CQ>': 1.5 must be in (0, 1]",
    );
}

#[test]
fn tables_by_default() {
    let out = servod()
        .args(["analyze", "dither", "--m-omega", "1"])
        .assert()
        .success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
    assert!(
        text.contains("alpha (Fig. 8)") && text.contains("Eq. 35"),
        "{text}"
    );
}

/// The README's examples of these commands are what the binary prints.
#[test]
fn readme_examples_match_the_binary() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md");
    let readme = std::fs::read_to_string(path).unwrap();
    let ours = [
        "servod analyze dither",
        "servod analyze static-load",
        "servod analyze transfer-function",
        "servod design",
    ];
    let mut examples: Vec<(String, Vec<String>)> = Vec::new();
    let mut in_console = false;
    for line in readme.lines() {
        if line.starts_with("```") {
            in_console = line == "```console";
            continue;
        }
        if !in_console {
            continue;
        }
        if let Some(command) = line.strip_prefix("$ ") {
            examples.push((command.to_string(), Vec::new()));
        } else if let Some((_, output)) = examples.last_mut() {
            output.push(line.to_string());
        }
    }
    let mut checked = 0;
    for (command, expected) in &examples {
        if !ours.iter().any(|o| command.starts_with(o)) {
            continue;
        }
        let args: Vec<&str> = command.split_whitespace().skip(1).collect();
        let out = servod().args(&args).assert().success().get_output().clone();
        let got: Vec<String> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| l.trim_end().to_string())
            .collect();
        let expected: Vec<String> = expected.iter().map(|l| l.trim_end().to_string()).collect();
        assert_eq!(got, expected, "README example `{command}` is stale");
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} README examples found");
}
