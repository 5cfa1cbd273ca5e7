//! `servod plot-record` draws a record CSV as valid SVG and names a bad file.

use assert_cmd::Command;

#[test]
fn plots_a_record_and_rejects_a_foreign_csv() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("rec.csv");
    let mut text = String::from(servod::run::telemetry::RECORD_HEADER);
    text.push('\n');
    for k in 0..200 {
        let t = k as f64 * 1e-3;
        let r = if t > 0.05 { 0.005 } else { 0.0 };
        let x = r * (1.0 - (-(t - 0.05).max(0.0) / 0.01).exp());
        text.push_str(&format!(
            "{t},{k},{},3,{r},{x},0,0,0.001,1,20,10,200,5\n",
            k % 240 + 1
        ));
    }
    std::fs::write(&csv, text).unwrap();
    let svg = dir.path().join("plot.svg");
    Command::cargo_bin("servod")
        .unwrap()
        .args([
            "plot-record",
            "--record",
            csv.to_str().unwrap(),
            "--out",
            svg.to_str().unwrap(),
        ])
        .assert()
        .success();
    let body = std::fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&body).expect("valid SVG/XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    assert!(body.contains("reference") && body.contains("current"));

    let foreign = dir.path().join("foreign.csv");
    std::fs::write(&foreign, "a,b\n1,2\n").unwrap();
    let out = Command::cargo_bin("servod")
        .unwrap()
        .args([
            "plot-record",
            "--record",
            foreign.to_str().unwrap(),
            "--out",
            svg.to_str().unwrap(),
        ])
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&out.get_output().stderr).to_string();
    assert!(err.contains("no column `time_s`"), "{err}");
}
