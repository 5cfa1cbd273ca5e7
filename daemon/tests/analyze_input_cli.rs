//! Bad and extreme input to `servod analyze …` and `servod design`, typed as
//! a user types it (issue 12): every number is checked where it enters and
//! named as typed, every result is finite or an error.

mod common;

use std::path::PathBuf;

use common::{fails_with, json, servod, words};

/// The Fig. 11 specification of the README's design examples.
const SPEC: [&str; 10] = [
    "--max-speed-m-s",
    "0.22364",
    "--max-spool-m",
    "0.6e-3",
    "--bandwidth-rad-s",
    "199.81",
    "--load-mass-kg",
    "10",
    "--friction-n",
    "58.84",
];

fn design_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["design"];
    args.extend(SPEC);
    args.extend(extra);
    args
}

/// A CSV file with `text` in a fresh temporary directory (kept alive by the
/// returned guard).
fn csv(text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("spool.csv");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Runs `servod ARGS`, expects failure with none of `leaked` on stderr
/// (internal names, clap's "unexpected argument").
fn fails_without(args: &[&str], leaked: &[&str]) {
    let out = servod().args(args).assert().failure().get_output().clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    for word in leaked {
        assert!(!stderr.contains(word), "{word:?} in {stderr}");
    }
}

fn stdout_of(args: &[&str]) -> String {
    let out = servod().args(args).assert().success();
    String::from_utf8_lossy(&out.get_output().stdout).into_owned()
}

fn stderr_of_success(args: &[&str]) -> String {
    let out = servod().args(args).assert().success();
    String::from_utf8_lossy(&out.get_output().stderr).into_owned()
}

// 12.8: NaN or null in results.

#[test]
fn dither_at_a_huge_m_omega_is_refused_not_nan() {
    fails_with(&words("analyze dither --m-omega 1e300"), "--m-omega");
    fails_with(
        &["analyze", "dither", "--m-omega", "1e300"],
        "1e300: m Omega must lie in [1e-12, 1e12]",
    );
    fails_with(
        &["analyze", "dither", "--m-omega", "1e300", "--json"],
        "1e12",
    );
}

#[test]
fn static_load_at_a_huge_m_omega_is_refused_not_nan() {
    let args = words("analyze static-load --m-omega 1e300 --offset-ratio 0.1 --load-ratio 0.1");
    fails_with(&args, "--m-omega");
    fails_with(&args, "1e300: m Omega must lie in");
}

#[test]
fn response_to_a_huge_time_is_finite() {
    let (_dir, path) = csv("time_s,spool_m\n0,0\n1e300,0.0001\n");
    let text = stdout_of(&["analyze", "response", "--input", path.to_str().unwrap()]);
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    // The quasi-static valve: v = K_q y √Δ/(√2 A_a) for 0.1 mm.
    assert!(text.contains("\n1e300,0.0001,3.727327741e-2,"), "{text}");
}

#[test]
fn response_to_a_tiny_spool_motion_is_finite() {
    let (_dir, path) = csv("time_s,spool_m\n0,0\n1,1e-300\n2,0\n");
    let text = stdout_of(&["analyze", "response", "--input", path.to_str().unwrap()]);
    assert!(!text.contains("NaN"), "{text}");
    assert!(text.contains("\n1,1e-300,3.727327741e-298,"), "{text}");
}

#[test]
fn response_beyond_double_precision_is_an_error_naming_the_time() {
    let (_dir, path) = csv("0,0\n1e307,0.0001\n");
    fails_with(
        &["analyze", "response", "--input", path.to_str().unwrap()],
        "time_s = 1e307",
    );
}

// 12.9: silently wrong at extreme mΩ.

#[test]
fn freq_response_keeps_its_asymptote_at_large_m_omega() {
    // m dq/dτ → 1 wherever η ≠ 0: q = θ/mΩ on (0, π), a sawtooth whose
    // fundamental is √(4 + 16/π²)/mΩ at −atan(2/π).
    let v = json(&words(
        "analyze freq-response --m-omega 1e7,1e9,1e12 --json",
    ));
    let pi = std::f64::consts::PI;
    for p in v["points"].as_array().unwrap() {
        let m = p["m_omega"].as_f64().unwrap();
        let gain = p["gain"].as_f64().unwrap() * m;
        let phase = p["phase_deg"].as_f64().unwrap();
        assert!(
            (gain / (4.0 + 16.0 / (pi * pi)).sqrt() - 1.0).abs() < 1e-9,
            "{m}: {gain}"
        );
        assert!(
            (phase + (2.0 / pi).atan().to_degrees()).abs() < 1e-7,
            "{m}: {phase}"
        );
    }
    fails_with(
        &["analyze", "freq-response", "--m-omega", "1e15"],
        "1e15: m Omega must lie in",
    );
}

#[test]
fn dither_alpha_and_beta_keep_their_asymptotes_at_large_m_omega() {
    // q = θ/mΩ over halves of length π ± 2θ_s r: α mΩ = 2θ_s/(y_m/y0),
    // β mΩ = π/2.
    let v = json(&words("analyze dither --m-omega 1e7,1e12 --json"));
    let theta_s = v["theta_s_deg"].as_f64().unwrap().to_radians();
    let ratio = v["y_m_over_y0"].as_f64().unwrap();
    for p in v["points"].as_array().unwrap() {
        let m = p["m_omega"].as_f64().unwrap();
        let alpha = p["alpha"].as_f64().unwrap() * m;
        let beta = p["beta"].as_f64().unwrap() * m;
        assert!(
            (alpha / (2.0 * theta_s / ratio) - 1.0).abs() < 1e-9,
            "{m}: {alpha}"
        );
        assert!(
            (beta / std::f64::consts::FRAC_PI_2 - 1.0).abs() < 1e-9,
            "{m}: {beta}"
        );
    }
}

// 12.10: internal names leak.

#[test]
fn a_tiny_m_omega_is_named_as_typed() {
    for command in ["dither", "freq-response"] {
        let args = ["analyze", command, "--m-omega", "1e-200"];
        fails_with(&args, "--m-omega");
        fails_with(&args, "1e-200: m Omega must lie in");
        fails_without(&args, &["q0", "segment"]);
    }
    let args = design_args(&["--piston-area-m2", "1.374e-4", "--dither-m-omega", "1e-300"]);
    fails_with(&args, "--dither-m-omega");
    fails_with(&args, "1e-300: m Omega must lie in");
}

#[test]
fn a_tiny_dither_amplitude_is_named_as_typed() {
    let args =
        words("analyze transfer-function --dither-amplitude-m 1e-300 --dither-frequency-hz 100");
    fails_with(
        &args,
        "--dither-amplitude-m 1e-300 with --dither-frequency-hz 100 gives m Omega = ",
    );
    fails_without(&args, &["q0", "segment"]);
}

#[test]
fn a_discharge_coefficient_above_one_names_the_flag() {
    let args = design_args(&words(
        "--piston-area-m2 1.374e-4 --discharge-coefficient 1.5",
    ));
    fails_with(&args, "--discharge-coefficient");
    fails_with(&args, "1.5 must be in (0, 1]");
    fails_without(&args, &["design input"]);
}

// 12.13: negative numbers.

#[test]
fn negative_load_and_offset_ratios_are_accepted_in_lists() {
    let v = json(&words(
        "analyze static-load --offset-ratio -0.4,0,0.4 --load-ratio -0.5,0,0.5 --json",
    ));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 9);
    // q_T is odd in (y_d, λ) together.
    let q = |i: usize| points[i]["q_t"].as_f64().unwrap();
    assert!((q(0) + q(8)).abs() < 1e-12, "{} {}", q(0), q(8));
    assert_eq!(points[0]["load_ratio"].as_f64().unwrap(), -0.5);
}

#[test]
fn negative_values_get_the_range_message() {
    for (args, needle) in [
        (
            vec!["analyze", "step", "--spool-step-m", "-1"],
            "-1 must be a finite number > 0",
        ),
        (
            vec!["analyze", "freq-response", "--m-omega", "-1,2"],
            "-1: m Omega must lie in",
        ),
        (
            vec!["analyze", "ramp", "--m-nu", "-1"],
            "-1 must be a finite number > 0",
        ),
        (
            vec![
                "analyze",
                "dither",
                "--m-omega",
                "1",
                "--offset-ratio",
                "-2",
            ],
            "-2 must be a finite number with |y_d/y_m| <= 1",
        ),
        (
            vec![
                "analyze",
                "static-load",
                "--offset-ratio",
                "0",
                "--load-ratio",
                "-1,0",
            ],
            "-1 must be a finite number with |lambda| < 1",
        ),
        (
            vec![
                "analyze",
                "transfer-function",
                "--dither-amplitude-m",
                "-1e-4",
                "--dither-frequency-hz",
                "200",
            ],
            "-1e-4 must be a finite number > 0",
        ),
    ] {
        fails_with(&args, needle);
        fails_without(&args, &["unexpected argument"]);
    }
    fails_with(
        &design_args(&["--piston-area-m2", "-1"]),
        "-1 must be a finite number > 0",
    );
    let mut args = design_args(&["--piston-area-m2", "1.374e-4"]);
    let friction = args.iter().position(|&a| a == "--friction-n").unwrap();
    args[friction + 1] = "-3";
    fails_with(&args, "-3 must be a finite number >= 0");
}

#[test]
fn a_negative_segment_count_gets_the_range_message() {
    let (_dir, path) = csv("0,0\n0.001,0.0003\n");
    let args = [
        "analyze",
        "response",
        "--input",
        path.to_str().unwrap(),
        "--segments",
        "-1",
    ];
    fails_with(&args, "--segments");
    fails_without(&args, &["unexpected argument"]);
}

#[test]
fn an_initial_velocity_is_checked_where_it_enters() {
    let (_dir, path) = csv("0,0\n0.001,0.0003\n");
    let input = path.to_str().unwrap();
    fails_with(
        &words(&format!(
            "analyze response --input {input} --initial-velocity-m-s -1e400"
        )),
        "-1e400 is not a finite number",
    );
    fails_with(
        &words(&format!(
            "analyze response --input {input} --initial-velocity-m-s 0.1"
        )),
        "--initial-velocity-m-s 0.1: with the first spool sample at 0 m the piston starts at rest",
    );
    let (_dir2, opened) = csv("0,0.0002\n0.001,0.0003\n");
    let opened = opened.to_str().unwrap();
    fails_with(
        &words(&format!(
            "analyze response --input {opened} --initial-velocity-m-s -0.01"
        )),
        "cannot move against the opened orifice",
    );
    let text = stdout_of(&words(&format!(
        "analyze response --input {opened} --initial-velocity-m-s 0.01"
    )));
    assert!(
        text.contains("\n0,0.0002,1.000000000e-2,0.000000000e0\n"),
        "{text}"
    );
}

// 12.15: CSV headers.

#[test]
fn a_header_must_name_time_and_spool() {
    let (_dir, path) = csv("position_m,current_a\n0,0\n0.01,0.0001\n");
    fails_with(
        &["analyze", "response", "--input", path.to_str().unwrap()],
        "line 1: the header names the columns `position_m,current_a`, but this reads `time_s,spool_m`",
    );
    let (_dir, path) = csv("time_s,spool_m\n0,0\n0.01,0.0001\n");
    stdout_of(&["analyze", "response", "--input", path.to_str().unwrap()]);
}

// 12.18: results without a warning, and the same limits everywhere.

#[test]
fn an_absurd_design_is_warned_about() {
    let stderr = stderr_of_success(&design_args(&["--supply-pressure-pa", "1"]));
    assert!(
        stderr.contains("warning: the design's A_a = 269.5 m^2 lies outside 1e-6 .. 1 m^2"),
        "{stderr}"
    );
    assert!(stderr.contains("p_s = 1.000 Pa"), "{stderr}");
    assert!(stderr.contains("the design's b = "), "{stderr}");
    // The README's design is plausible: no warning.
    let stderr = stderr_of_success(&design_args(&["--piston-area-m2", "1.374e-4"]));
    assert!(!stderr.contains("warning"), "{stderr}");
}

#[test]
fn a_step_beyond_the_stroke_is_refused_as_in_response() {
    fails_with(
        &["analyze", "step", "--spool-step-m", "0.01"],
        "--spool-step-m 0.01 lies beyond the stoppers at ±0.0006 m (spool_stroke_m of the rig)",
    );
    let (_dir, path) = csv("0,0\n0.001,0.01\n");
    fails_with(
        &["analyze", "response", "--input", path.to_str().unwrap()],
        "spool_m = 0.01 lies beyond the stoppers at ±0.0006 m (spool_stroke_m of the rig)",
    );
    let v = json(&words("analyze step --spool-step-m 0.0006 --json"));
    assert_eq!(v["spool_step_m"].as_f64().unwrap(), 0.0006);
}

// 12.20: numbers in messages, response --json, analyze --help.

#[test]
fn huge_values_are_printed_in_scientific_notation() {
    let out = servod()
        .args(["analyze", "freq-response", "--m-omega", "1e300"])
        .assert()
        .failure()
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("000000000000"), "{stderr}");
    let (_dir, path) = csv("0,0\n1e300,0.0001\n");
    let text = stdout_of(&["analyze", "response", "--input", path.to_str().unwrap()]);
    assert!(!text.contains("000000000000"), "{text}");
}

#[test]
fn response_takes_json() {
    let (_dir, path) = csv("time_s,spool_m\n0,0\n0.001,0.0003\n0.005,0.0003\n");
    let v = json(&[
        "analyze",
        "response",
        "--input",
        path.to_str().unwrap(),
        "--json",
    ]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    // The README's example: 2.036592798e-2 m/s at 1 ms.
    assert!((rows[1]["velocity_m_s"].as_f64().unwrap() - 2.036592798e-2).abs() < 1e-11);
    assert_eq!(rows[2]["time_s"].as_f64().unwrap(), 0.005);
}

#[test]
fn analyze_help_names_every_subcommand_in_its_about_line() {
    let text = stdout_of(&["analyze", "--help"]);
    let about = text.lines().next().unwrap();
    for name in [
        "trapezoid",
        "step",
        "ramp",
        "freq-response",
        "response",
        "bus-load",
        "dither",
        "static-load",
        "transfer-function",
        "plot",
    ] {
        assert!(about.contains(name), "{name} missing from {about}");
    }
}

#[test]
fn a_design_beyond_double_precision_names_the_quantity() {
    let args = design_args(&["--supply-pressure-pa", "1e-300"]);
    fails_with(
        &args,
        "the design's K_q = inf is not a finite positive number",
    );
    fails_without(&args, &["design result"]);
}

#[test]
fn tiny_ratios_print_in_scientific_notation() {
    let text = stdout_of(&words(
        "analyze static-load --offset-ratio 1e-300,0.2 --load-ratio 1e-300,-0.5",
    ));
    assert!(
        text.contains("1e-300") && !text.contains("0000000000"),
        "{text}"
    );
    let text = stdout_of(&words("analyze dither --m-omega 1 --offset-ratio 1e-300"));
    assert!(text.contains("y_d/y_m = 1e-300,"), "{text}");
}

#[test]
fn a_transfer_function_beyond_double_precision_is_an_error_not_null() {
    fails_with(
        &[
            "analyze",
            "transfer-function",
            "--dither-amplitude-m",
            "1e-310",
            "--dither-frequency-hz",
            "1e305",
            "--json",
        ],
        "1/T_v, rad/s = inf is not a finite number",
    );
}
