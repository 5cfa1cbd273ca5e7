//! The endpoint's answers and the registry's histogram series.

use super::http::{respond, CONTENT_TYPE};
use super::*;

fn text(bytes: Vec<u8>) -> String {
    String::from_utf8(bytes).unwrap()
}

#[test]
fn only_get_and_head_of_metrics_are_served() {
    let ok = text(respond(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n", || {
        "a 1\n".into()
    }));
    assert!(ok.starts_with("HTTP/1.1 200 OK\r\n"), "{ok}");
    assert!(
        ok.contains(&format!("Content-Type: {CONTENT_TYPE}\r\n")),
        "{ok}"
    );
    assert!(ok.contains("Content-Length: 4\r\n"), "{ok}");
    assert!(ok.ends_with("\r\n\r\na 1\n"), "{ok}");
    let query = text(respond(b"GET /metrics?x=1 HTTP/1.0\n\n", || "b 2\n".into()));
    assert!(query.starts_with("HTTP/1.1 200 OK"), "{query}");
    let head = text(respond(b"HEAD /metrics HTTP/1.1\r\n\r\n", || {
        "a 1\n".into()
    }));
    assert!(
        head.contains("Content-Length: 4\r\n") && head.ends_with("\r\n\r\n"),
        "{head}"
    );
    let mut rendered = false;
    let missing = text(respond(b"GET /other HTTP/1.1\r\n\r\n", || {
        rendered = true;
        String::new()
    }));
    assert!(missing.starts_with("HTTP/1.1 404 Not Found"), "{missing}");
    assert!(!rendered, "a 404 renders nothing");
    for bad in [
        &b"POST /metrics HTTP/1.1\r\n\r\n"[..],
        b"\xff\xfe\r\n\r\n",
        b"",
    ] {
        let r = text(respond(bad, String::new));
        assert!(r.starts_with("HTTP/1.1 405 Method Not Allowed"), "{r}");
        assert!(r.contains("Allow: GET, HEAD\r\n"), "{r}");
    }
}

#[test]
fn latencies_fall_into_cumulative_buckets_with_the_iface_label() {
    let m = Metrics::new("can-servo", [16, 32]);
    let mut r = TimedRecord {
        record: Default::default(),
        time_s: 0.0,
        wakeup_latency_ns: 15_000,
        receive_latency_ns: -1,
        compute_ns: 3_000,
        overrun: false,
    };
    m.observe(&r);
    r.wakeup_latency_ns = 400_000;
    r.receive_latency_ns = 250_000;
    m.observe(&r);
    let text = m.render();
    let line = |series: &str| {
        text.lines()
            .find(|l| l.starts_with(series))
            .unwrap_or_else(|| panic!("no {series} in\n{text}"))
            .rsplit(' ')
            .next()
            .unwrap()
            .to_string()
    };
    let w = "servod_wakeup_latency_seconds_bucket{iface=\"can-servo\",le=";
    assert_eq!(line(&format!("{w}\"0.00001\"}}")), "0");
    assert_eq!(line(&format!("{w}\"0.00002\"}}")), "1");
    assert_eq!(line(&format!("{w}\"0.0003\"}}")), "1");
    assert_eq!(line(&format!("{w}\"0.0005\"}}")), "2");
    assert_eq!(line(&format!("{w}\"+Inf\"}}")), "2");
    // No receive latency in the first cycle (-1): one sample only.
    assert_eq!(line("servod_receive_latency_seconds_count{"), "1");
    assert_eq!(
        line("servod_compute_seconds_bucket{iface=\"can-servo\",le=\"0.000005\"}"),
        "2"
    );
    assert_eq!(
        line("servod_node_info{iface=\"can-servo\",node=\"16\",role=\"valve\"}"),
        "1"
    );
    assert!(
        text.contains("# TYPE servod_compute_seconds histogram"),
        "{text}"
    );
}

#[test]
fn heartbeat_ages_are_labelled_with_node_and_role() {
    let mut m = Metrics::new("vcan0", [16, 32]);
    m.heartbeat_ages(&[(16, 0.25), (32, 0.5), (40, 1.0)]);
    m.heartbeat_ages(&[(16, 0.125)]);
    let text = m.render();
    for want in [
        "servod_node_heartbeat_age_seconds{iface=\"vcan0\",node=\"16\",role=\"valve\"} 0.125",
        "servod_node_heartbeat_age_seconds{iface=\"vcan0\",node=\"32\",role=\"sensor\"} 0.5",
        "servod_node_heartbeat_age_seconds{iface=\"vcan0\",node=\"40\",role=\"other\"} 1",
    ] {
        assert!(text.lines().any(|l| l == want), "no {want:?} in\n{text}");
    }
}
