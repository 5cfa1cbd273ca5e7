//! `servod plot-record` draws a record CSV as valid SVG, names a bad file
//! or row, and never overwrites what it reads.

mod common;

use std::path::{Path, PathBuf};

use common::servod;

/// One row of a record: time, reference, position, current, dither sign.
type Row = (f64, f64, f64, f64, i8);

/// Writes a record with `rows` into `dir` and returns its path.
fn write_record(dir: &Path, name: &str, rows: impl Iterator<Item = Row>) -> PathBuf {
    let mut text = String::from(servod::run::telemetry::RECORD_HEADER);
    text.push('\n');
    for (k, (t, r, x, i, d)) in rows.enumerate() {
        text.push_str(&format!(
            "{t},{k},{},3,{r},{x},0,0,{i},{d},20,10,200,5,,,\n",
            k % 240 + 1
        ));
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A step response, 200 cycles at 1 kHz, current `current_a(k)`.
fn step(current_a: impl Fn(usize) -> (f64, i8)) -> impl Iterator<Item = Row> {
    (0..200).map(move |k| {
        let t = k as f64 * 1e-3;
        let r = if t > 0.05 { 0.005 } else { 0.0 };
        let x = r * (1.0 - (-(t - 0.05).max(0.0) / 0.01).exp());
        let (i, d) = current_a(k);
        (t, r, x, i, d)
    })
}

fn plot(record: &Path, out: &str) -> assert_cmd::assert::Assert {
    servod()
        .args([
            "plot-record",
            "--record",
            record.to_str().unwrap(),
            "--out",
            out,
        ])
        .assert()
}

/// The texts of an SVG document, trimmed.
fn texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("valid SVG/XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .map(|t| t.trim().to_owned())
        .collect()
}

fn stderr_of(assert: assert_cmd::assert::Assert) -> String {
    String::from_utf8_lossy(&assert.get_output().stderr).to_string()
}

#[test]
fn plots_a_record_and_rejects_a_foreign_csv() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_record(dir.path(), "rec.csv", step(|_| (0.001, 0)));
    let svg = dir.path().join("plot.svg");
    plot(&csv, svg.to_str().unwrap()).success();
    let body = std::fs::read_to_string(&svg).unwrap();
    let texts = texts(&body);
    assert!(texts.iter().any(|t| t == "reference"), "{texts:?}");
    assert!(texts.iter().any(|t| t.contains("current")), "{texts:?}");

    let foreign = dir.path().join("foreign.csv");
    std::fs::write(&foreign, "a,b\n1,2\n").unwrap();
    let err = stderr_of(plot(&foreign, svg.to_str().unwrap()).failure());
    assert!(err.contains("no column `time_s`"), "{err}");
}

/// `--out` the record itself (by any spelling) is refused and the record
/// stays as it was; so is an SVG under a `.png` or `.csv` name.
#[test]
fn never_overwrites_the_record_or_writes_svg_under_another_name() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_record(dir.path(), "rec.csv", step(|_| (0.001, 0)));
    let before = std::fs::read(&csv).unwrap();
    let spellings = [
        csv.to_str().unwrap().to_owned(),
        dir.path()
            .join(".")
            .join("rec.csv")
            .to_str()
            .unwrap()
            .to_owned(),
    ];
    for out in &spellings {
        // The name is a .csv, so either check may speak first; both refuse.
        let err = stderr_of(plot(&csv, out).failure());
        assert!(err.contains("--out"), "{err}");
    }
    // The same file under an .svg name (a symlink to the record).
    let link = dir.path().join("rec.svg");
    std::os::unix::fs::symlink(&csv, &link).unwrap();
    let err = stderr_of(plot(&csv, link.to_str().unwrap()).failure());
    assert!(err.contains("is the same file as --record"), "{err}");
    assert_eq!(std::fs::read(&csv).unwrap(), before, "the record changed");

    for name in ["plot.png", "other.csv"] {
        let out = dir.path().join(name);
        let err = stderr_of(plot(&csv, out.to_str().unwrap()).failure());
        assert!(err.contains("give a name ending in .svg"), "{err}");
        assert!(!out.exists(), "{name} was written");
    }
}

/// `--out -` writes the SVG to stdout, not to a file named `-`.
#[test]
fn out_dash_is_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_record(dir.path(), "rec.csv", step(|_| (0.001, 0)));
    let out = servod()
        .current_dir(dir.path())
        .args(["plot-record", "--record", "rec.csv", "--out", "-"])
        .assert()
        .success();
    let stdout = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(texts(&stdout).iter().any(|t| t == "reference"));
    assert!(!dir.path().join("-").exists());
    assert!(csv.exists());
}

/// Time that goes back or is no number is refused, naming the row.
#[test]
fn a_broken_time_axis_is_refused_naming_the_row() {
    let dir = tempfile::tempdir().unwrap();
    let back = write_record(
        dir.path(),
        "back.csv",
        step(|_| (0.001, 0)).map(|mut row| {
            if row.0 == 0.002 {
                row.0 = 0.0005;
            }
            row
        }),
    );
    let svg = dir.path().join("plot.svg");
    let err = stderr_of(plot(&back, svg.to_str().unwrap()).failure());
    assert!(
        err.contains("row 4: time_s 0.0005 does not come after 0.001"),
        "{err}"
    );
    let text = std::fs::read_to_string(&back).unwrap();
    std::fs::write(&back, text.replacen("\n0.001,", "\n1e300,", 1)).unwrap();
    let err = stderr_of(plot(&back, svg.to_str().unwrap()).failure());
    assert!(
        err.contains("row 4: time_s 0.0005 does not come after 1e300"),
        "{err}"
    );
    let text = text.replacen("\n0.001,", "\nabc,", 1);
    std::fs::write(&back, text).unwrap();
    let err = stderr_of(plot(&back, svg.to_str().unwrap()).failure());
    assert!(err.contains("row 3: time_s `abc` is not a number"), "{err}");
    assert!(!svg.exists());
}

/// A constant current gets a readable axis: distinct tick labels, no
/// "−0.0"; and the caption speaks of dither only when there was some.
#[test]
fn constant_current_axis_and_caption_without_dither() {
    let dir = tempfile::tempdir().unwrap();
    for (name, current_a) in [("zero.csv", 0.0), ("const.csv", 0.0015)] {
        let csv = write_record(dir.path(), name, step(|_| (current_a, 0)));
        let svg = dir.path().join("plot.svg");
        plot(&csv, svg.to_str().unwrap()).success();
        let texts = texts(&std::fs::read_to_string(&svg).unwrap());
        for t in &texts {
            // The time axis appears in both panels; any other label once.
            let n = texts.iter().filter(|u| *u == t).count();
            assert!(n <= 2, "{name}: {t:?} {n} times in {texts:?}");
            assert!(t != "-0.0" && t != "\u{2212}0.0", "{name}: {texts:?}");
        }
        assert!(!texts.iter().any(|t| t.contains("dither")), "{texts:?}");
    }
}

/// With dither the caption says so and the current's mean over one dither
/// period is drawn beside the raw trace.
#[test]
fn dither_gets_its_period_mean() {
    let dir = tempfile::tempdir().unwrap();
    // ±1.5 mA dither, two cycles each sign: a period of four cycles.
    let csv = write_record(
        dir.path(),
        "dither.csv",
        step(|k| {
            let d: i8 = if (k / 2) % 2 == 0 { 1 } else { -1 };
            (0.002 + 0.0015 * f64::from(d), d)
        }),
    );
    let svg = dir.path().join("plot.svg");
    plot(&csv, svg.to_str().unwrap()).success();
    let texts = texts(&std::fs::read_to_string(&svg).unwrap());
    assert!(
        texts
            .iter()
            .any(|t| t.contains("with dither") && t.contains("one dither period (4 cycles)")),
        "{texts:?}"
    );
    assert!(texts.iter().any(|t| t == "mean over 4 cycles"), "{texts:?}");
}
