//! `servod analyze plot`: every figure renders to a non-empty, well-formed
//! SVG document with its title and axis labels as text.

use assert_cmd::Command;

const FIGURES: [(&str, &str); 8] = [
    ("fig1", "Fig. 1"),
    ("fig2", "Fig. 2"),
    ("fig4", "Fig. 4"),
    ("fig5", "Fig. 5"),
    ("fig7", "Fig. 7"),
    ("fig8", "Fig. 8"),
    ("fig9", "Fig. 9"),
    ("fig10", "Fig. 10"),
];

#[test]
fn every_figure_renders_valid_svg() {
    let dir = tempfile::tempdir().unwrap();
    for (name, title) in FIGURES {
        let path = dir.path().join(format!("{name}.svg"));
        Command::cargo_bin("servod")
            .unwrap()
            .args(["analyze", "plot", name, "--out", path.to_str().unwrap()])
            .assert()
            .success();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.len() > 1000, "{name}: only {} bytes", text.len());
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{name}: not well-formed XML: {e}"));
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg", "{name}");
        let texts: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text())
            .collect();
        assert!(
            texts.iter().any(|t| t.contains(title)),
            "{name}: no title {title:?} in {texts:?}"
        );
        assert!(
            texts
                .iter()
                .any(|t| t.contains('q') || t.contains('ζ') || t.contains('α') || t.contains('β')),
            "{name}: no axis label"
        );
        let curves = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline") || n.has_tag_name("path"))
            .count();
        assert!(curves > 0, "{name}: no curves");
        // No NaN reached the drawing.
        assert!(!text.contains("NaN"), "{name}");
    }
}

#[test]
fn unknown_figure_is_rejected() {
    let out = Command::cargo_bin("servod")
        .unwrap()
        .args(["analyze", "plot", "fig3", "--out", "/tmp/never.svg"])
        .assert()
        .failure()
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("fig3"), "{stderr}");
}
