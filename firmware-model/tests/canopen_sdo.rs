//! SDO client and server in process, on the valve's dictionary: expedited
//! and segmented uploads and downloads, every abort path of the server and
//! of the client, a segmented transfer interrupted and retried, and the
//! server fuzzed with arbitrary frames (no panic; the dictionary changes
//! only by a completed, accepted download, and never leaves its limits).

mod common_sdo;

use common_sdo::{abort_of, at, node, Pair, TIMEOUT};
use firmware_model::canopen::devices::valve;
use firmware_model::canopen::od::{ObjectAddress, Value};
use firmware_model::canopen::sdo::{DownloadMode, SdoAbort, SdoClient, Side, StartError};
use firmware_model::canopen::{Duration, Frame, NodeId};

#[test]
fn expedited_and_segmented_uploads() {
    let mut p = Pair::new();
    assert_eq!(
        p.upload(at(0x1000, 0)).unwrap(),
        0x0000_0198u32.to_le_bytes()
    );
    assert_eq!(p.upload(at(0x1018, 0)).unwrap(), [4]);
    // A live value comes from the hooks, not the store.
    assert_eq!(p.upload(at(0x6041, 0)).unwrap(), [0x0F, 0]);
    // Node-relative default: TPDO1 COB-ID 0x40000180 + 0x10.
    assert_eq!(
        p.upload(at(0x1800, 1)).unwrap(),
        0x4000_0190u32.to_le_bytes()
    );
    p.server_frames.clear();
    let name = p.upload(at(0x1008, 0)).unwrap();
    assert_eq!(name, valve::DEVICE_NAME.as_bytes());
    // Initiate (size 25) + 4 segments of 7, 7, 7 and 4 bytes, toggling.
    let f = &p.server_frames;
    assert_eq!(f.len(), 5);
    assert_eq!(f[0].data()[0], 0x41);
    assert_eq!(f[0].data()[4], valve::DEVICE_NAME.len() as u8);
    assert_eq!(
        f[1..].iter().map(|f| f.data()[0]).collect::<Vec<_>>(),
        [0x00, 0x10, 0x00, 0x17]
    );
}

#[test]
fn expedited_and_segmented_downloads_change_the_dictionary() {
    let mut p = Pair::new();
    p.download(at(0x1017, 0), &250u16.to_le_bytes(), DownloadMode::Auto)
        .unwrap();
    assert_eq!(p.od.get(at(0x1017, 0)), Ok(Value::U16(250)));
    p.download(at(0x1400, 5), &35u16.to_le_bytes(), DownloadMode::Segmented)
        .unwrap();
    assert_eq!(p.od.get(at(0x1400, 5)), Ok(Value::U16(35)));
    assert_eq!(
        p.hooks.writes,
        [
            (at(0x1017, 0), Value::U16(250)),
            (at(0x1400, 5), Value::U16(35))
        ]
    );
    assert_eq!(p.upload(at(0x1400, 5)).unwrap(), [35, 0]);
    // Expedited without size indication (e = 1, s = 0): the object's size.
    let r = p
        .raw([0x22, 0x17, 0x10, 0x00, 0x2C, 0x01, 0xAA, 0xBB])
        .unwrap();
    assert_eq!(r.data(), &[0x60, 0x17, 0x10, 0, 0, 0, 0, 0]);
    assert_eq!(p.od.get(at(0x1017, 0)), Ok(Value::U16(300)));
    // Reset communication restores it; reset node restores the rest too.
    p.download(at(0x2000, 0), &(-5i32).to_le_bytes(), DownloadMode::Auto)
        .unwrap();
    p.od.reset_communication();
    assert_eq!(p.od.get(at(0x1017, 0)), Ok(Value::U16(100)));
    assert_eq!(p.od.get(at(0x2000, 0)), Ok(Value::I32(-5)));
    p.od.reset_node();
    assert_eq!(p.od.get(at(0x2000, 0)), Ok(Value::I32(0)));
}

/// Every abort the server gives, each leaving the dictionary as it was.
#[test]
fn server_abort_paths_leave_the_dictionary_unchanged() {
    use SdoAbort::*;
    let w = |index, sub, data: &[u8]| (at(index, sub), data.to_vec(), None);
    let cases: Vec<(ObjectAddress, Vec<u8>, Option<SdoAbort>)> = vec![
        w(0x1234, 0, &[1]),
        w(0x1018, 7, &[1, 0, 0, 0]),
        w(0x1000, 0, &[1, 0, 0, 0]),
        w(0x1008, 0, b"new name"),
        w(0x1017, 0, &[1, 0, 0, 0]),
        w(0x1017, 0, &[1]),
        w(0x6040, 0, &[0x10, 0]),
        w(0x2001, 0, &[0]),
        w(0x2001, 0, &[241]),
        w(0x6043, 0, &[1]),
        w(0x6300, 1, &[1, 0]),
        // A mapping entry while the mapping is enabled (sub 0 = 3).
        w(0x1A00, 1, &0x6041_0010u32.to_le_bytes()),
    ];
    let expected = [
        ObjectDoesNotExist,
        SubIndexDoesNotExist,
        ReadOnly,
        ReadOnly,
        LengthTooHigh,
        LengthTooLow,
        ValueTooHigh,
        ValueTooLow,
        ValueTooHigh,
        ValueTooHigh,
        DeviceState,
        UnsupportedAccess,
    ];
    for ((address, data, _), want) in cases.into_iter().zip(expected) {
        for mode in [DownloadMode::Auto, DownloadMode::Segmented] {
            let mut p = Pair::new();
            let before = p.od.clone();
            let err = p.download(address, &data, mode).unwrap_err();
            assert_eq!(
                (err.abort, err.by, err.node, err.address),
                (want, Side::Server, node(), address),
                "{address} {data:?} {mode:?}"
            );
            assert_eq!(
                p.od, before,
                "{address}: a refused write changed the dictionary"
            );
            assert!(p.hooks.writes.is_empty());
        }
    }
    let mut p = Pair::new();
    assert_eq!(
        p.upload(at(0x6001, 0)).unwrap_err().abort,
        ObjectDoesNotExist
    );
    assert_eq!(
        p.upload(at(0x2020, 4)).unwrap_err().abort,
        SubIndexDoesNotExist
    );
}

#[test]
fn pdo_mapping_rules() {
    let mut p = Pair::new();
    let entry = |e: u32| e.to_le_bytes();
    let auto = DownloadMode::Auto;
    // Disable TPDO2's mapping, then try entries.
    p.download(at(0x1A01, 0), &[0], auto).unwrap();
    let before = p.od.clone();
    let not_mappable = [
        0x1008_0008, // the device name: not mappable
        0x2000_0010, // the current setpoint with the wrong length
        0x7000_0020, // no such object
    ];
    for e in not_mappable {
        let err = p.download(at(0x1A01, 1), &entry(e), auto).unwrap_err();
        assert_eq!(err.abort, SdoAbort::NotMappable, "{e:#x}");
    }
    // An RPDO cannot map a read-only object.
    p.download(at(0x1600, 0), &[0], auto).unwrap();
    let err = p
        .download(at(0x1600, 1), &entry(0x6041_0010), auto)
        .unwrap_err();
    assert_eq!(err.abort, SdoAbort::NotMappable);
    p.download(at(0x1600, 0), &[3], auto).unwrap();
    assert_eq!(p.od.get(at(0x1A01, 1)), before.get(at(0x1A01, 1)));
    // Three 32-bit objects: 96 bits do not fit a PDO.
    for sub in 1..=3 {
        p.download(at(0x1A01, sub), &entry(0x2010_0020), auto)
            .unwrap();
    }
    let err = p.download(at(0x1A01, 0), &[3], auto).unwrap_err();
    assert_eq!(err.abort, SdoAbort::PdoLength);
    assert_eq!(p.od.get(at(0x1A01, 0)), Ok(Value::U8(0)));
    p.download(at(0x1A01, 0), &[2], auto).unwrap();
    assert_eq!(p.od.get(at(0x1A01, 0)), Ok(Value::U8(2)));
}

#[test]
fn protocol_errors_at_the_server() {
    let mut p = Pair::new();
    let code = |f: Option<Frame>| abort_of(&f.expect("an answer")).map(|(_, c)| c);
    // Unknown command specifiers (block transfer 5 and 6, and 7).
    for byte0 in [0xA0, 0xC0, 0xE0] {
        assert_eq!(
            code(p.raw([byte0, 0x17, 0x10, 0, 0, 0, 0, 0])),
            Some(0x0504_0001)
        );
    }
    // A segment with no transfer in progress.
    assert_eq!(code(p.raw([0x00; 8])), Some(0x0504_0001));
    assert_eq!(code(p.raw([0x60, 0, 0, 0, 0, 0, 0, 0])), Some(0x0504_0001));
    // Wrong length: ignored and counted.
    let short = Frame::new(0x610, &[0x40, 0x17, 0x10, 0]).unwrap();
    assert_eq!(
        p.server.on_frame(p.now, &short, &mut p.od, &mut p.hooks),
        None
    );
    assert_eq!(p.server.counters().wrong_length, 1);
    // Another node's request: not ours.
    let other = Frame::new(0x611, &[0x40, 0x17, 0x10, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(
        p.server.on_frame(p.now, &other, &mut p.od, &mut p.hooks),
        None
    );

    // Download segments: toggle error, too long, size mismatch.
    let before = p.od.clone();
    assert!(abort_of(&p.raw([0x21, 0x17, 0x10, 0, 2, 0, 0, 0]).unwrap()).is_none());
    let r = p.raw([0x10 | 0x0B, 0x2C, 0x01, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(
        abort_of(&r),
        Some((at(0x1017, 0), 0x0503_0000)),
        "toggle must start at 0"
    );
    // Segmented, no size: 7 bytes into a 2-byte object.
    assert!(abort_of(&p.raw([0x20, 0x17, 0x10, 0, 0, 0, 0, 0]).unwrap()).is_none());
    let r = p.raw([0x01, 1, 2, 3, 4, 5, 6, 7]).unwrap();
    assert_eq!(abort_of(&r), Some((at(0x1017, 0), 0x0607_0012)));
    // Size indicated 8 for a 2-byte object: refused at once.
    let r = p.raw([0x21, 0x17, 0x10, 0, 8, 0, 0, 0]).unwrap();
    assert_eq!(abort_of(&r), Some((at(0x1017, 0), 0x0607_0012)));
    // Size 2 indicated, one byte sent as the last segment.
    assert!(abort_of(&p.raw([0x21, 0x17, 0x10, 0, 2, 0, 0, 0]).unwrap()).is_none());
    let r = p.raw([0x0D, 9, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(abort_of(&r), Some((at(0x1017, 0), 0x0607_0013)));
    assert_eq!(p.od, before);

    // Upload segments: toggle error.
    let r = p.raw([0x40, 0x08, 0x10, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(r.data()[0], 0x41);
    let r = p.raw([0x70, 0, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(abort_of(&r), Some((at(0x1008, 0), 0x0503_0000)));
    // A client abort ends the transfer silently.
    let _ = p.raw([0x40, 0x08, 0x10, 0, 0, 0, 0, 0]).unwrap();
    assert!(p.server.busy());
    assert_eq!(p.raw([0x80, 0x08, 0x10, 0, 0, 0, 4, 5]), None);
    assert!(!p.server.busy());
}

#[test]
fn server_times_out_a_quiet_client() {
    let mut p = Pair::new();
    let _ = p.raw([0x40, 0x08, 0x10, 0, 0, 0, 0, 0]).unwrap();
    let deadline = p.server.poll_timeout().unwrap();
    assert_eq!(p.server.poll(deadline - Duration::from_millis(1)), None);
    let f = p.server.poll(deadline).unwrap();
    assert_eq!(f.id(), 0x590);
    assert_eq!(abort_of(&f), Some((at(0x1008, 0), 0x0504_0000)));
    assert_eq!(p.server.poll(deadline + TIMEOUT), None);
    assert_eq!(p.server.counters().timed_out, 1);
}

#[test]
fn interrupted_segmented_upload_times_out_and_the_retry_succeeds() {
    let mut p = Pair::new();
    let start = p.now;
    let req = p.client.start_upload(start, node(), at(0x1008, 0)).unwrap();
    let r = p
        .server
        .on_frame(start, &req, &mut p.od, &mut p.hooks)
        .unwrap();
    let next = p.client.on_frame(start, &r).frame.unwrap();
    let r = p
        .server
        .on_frame(start, &next, &mut p.od, &mut p.hooks)
        .unwrap();
    let next = p.client.on_frame(start, &r).frame.unwrap();
    // The server's answer to `next` is lost on the bus.
    let _lost = p
        .server
        .on_frame(start, &next, &mut p.od, &mut p.hooks)
        .unwrap();
    assert!(p.client.busy(node()));
    assert!(p
        .client
        .poll(start + TIMEOUT - Duration::from_millis(1))
        .completed
        .is_none());
    let out = p.client.poll(start + TIMEOUT);
    let err = out.completed.unwrap().result.unwrap_err();
    assert_eq!((err.abort, err.by), (SdoAbort::Timeout, Side::Client));
    assert_eq!(
        err.to_string(),
        "SDO upload of node 0x10 object 0x1008:00 aborted by the client: \
         0x05040000 (SDO protocol timed out)"
    );
    let abort = out.frame.unwrap();
    assert_eq!(
        (abort.id(), abort_of(&abort)),
        (0x610, Some((at(0x1008, 0), 0x0504_0000)))
    );
    assert_eq!(
        p.server.on_frame(start, &abort, &mut p.od, &mut p.hooks),
        None
    );
    assert!(!p.server.busy() && !p.client.busy(node()));
    p.now = start + TIMEOUT;
    assert_eq!(
        p.upload(at(0x1008, 0)).unwrap(),
        valve::DEVICE_NAME.as_bytes()
    );
}

/// The abort with which the client ended its transfer.
fn client_abort<const BUF: usize>(
    out: firmware_model::canopen::sdo::ClientOutput<BUF>,
) -> SdoAbort {
    let completed = out.completed.expect("the transfer ended");
    completed.result.expect_err("the transfer failed").abort
}

#[test]
fn client_rejects_bad_answers() {
    let n = node();
    let seg = |d: [u8; 8]| Frame::new(0x590, &d).unwrap();
    let t0 = Duration::ZERO;
    let abort_code = |f: Option<Frame>| abort_of(&f.unwrap()).unwrap().1;
    // A segment whose toggle bit did not alternate.
    let mut c = SdoClient::<1, 64>::new(TIMEOUT);
    let _ = c.start_upload(t0, n, at(0x1008, 0)).unwrap();
    assert!(c
        .on_frame(t0, &seg([0x41, 0x08, 0x10, 0, 20, 0, 0, 0]))
        .frame
        .is_some());
    let out = c.on_frame(t0, &seg([0x10, 1, 2, 3, 4, 5, 6, 7]));
    assert_eq!(client_abort(out), SdoAbort::ToggleBit);
    assert_eq!(abort_code(out.frame), 0x0503_0000);
    // More data than the size indicated.
    let _ = c.start_upload(t0, n, at(0x1008, 0)).unwrap();
    let _ = c.on_frame(t0, &seg([0x41, 0x08, 0x10, 0, 5, 0, 0, 0]));
    let out = c.on_frame(t0, &seg([0x00, 1, 2, 3, 4, 5, 6, 7]));
    assert_eq!(client_abort(out), SdoAbort::LengthTooHigh);
    // Less than indicated at the last segment.
    let _ = c.start_upload(t0, n, at(0x1008, 0)).unwrap();
    let _ = c.on_frame(t0, &seg([0x41, 0x08, 0x10, 0, 9, 0, 0, 0]));
    let out = c.on_frame(t0, &seg([0x01, 1, 2, 3, 4, 5, 6, 7]));
    assert_eq!(client_abort(out), SdoAbort::LengthTooLow);
    // More than the client's buffer.
    let mut small = SdoClient::<1, 8>::new(TIMEOUT);
    let _ = small.start_upload(t0, n, at(0x1008, 0)).unwrap();
    let out = small.on_frame(t0, &seg([0x41, 0x08, 0x10, 0, 25, 0, 0, 0]));
    assert_eq!(client_abort(out), SdoAbort::OutOfMemory);
    // A response for another object, a wrong specifier, a short frame.
    for bad in [
        seg([0x43, 0x09, 0x10, 0, 1, 0, 0, 0]),
        seg([0x60, 0x08, 0x10, 0, 0, 0, 0, 0]),
        Frame::new(0x590, &[0x43, 0x08, 0x10]).unwrap(),
    ] {
        let _ = c.start_upload(t0, n, at(0x1008, 0)).unwrap();
        let out = c.on_frame(t0, &bad);
        let err = out.completed.unwrap().result.unwrap_err();
        assert_eq!(err.by, Side::Client);
        assert!(matches!(
            err.abort,
            SdoAbort::General | SdoAbort::CommandSpecifier
        ));
        assert!(out.frame.is_some());
    }
    // The server's abort, with a code CiA 301 does not define.
    let _ = c
        .start_download(t0, n, at(0x2000, 0), &[1, 2, 3, 4], DownloadMode::Auto)
        .unwrap();
    let out = c.on_frame(t0, &seg([0x80, 0x00, 0x20, 0, 0x78, 0x56, 0x34, 0x12]));
    let err = out.completed.unwrap().result.unwrap_err();
    assert_eq!(
        (err.abort, err.by),
        (SdoAbort::Other(0x1234_5678), Side::Server)
    );
    assert!(out.frame.is_none());
    // Frames for nodes with no transfer do nothing.
    assert_eq!(
        c.on_frame(t0, &Frame::new(0x591, &[0x60; 8]).unwrap())
            .completed,
        None
    );
    assert_eq!(
        c.on_frame(t0, &Frame::new(0x710, &[0x05]).unwrap()).frame,
        None
    );
    assert_eq!(
        c.stray_responses(),
        1,
        "the 0x591 answer; a heartbeat is no SDO response"
    );
}

#[test]
fn one_transfer_per_node() {
    let t0 = Duration::ZERO;
    let (a, b, c) = (
        node(),
        NodeId::new(0x20).unwrap(),
        NodeId::new(0x30).unwrap(),
    );
    let mut client = SdoClient::<2, 16>::new(TIMEOUT);
    let _ = client.start_upload(t0, a, at(0x1000, 0)).unwrap();
    assert_eq!(
        client.start_upload(t0, a, at(0x1018, 1)),
        Err(StartError::Busy {
            node: a,
            address: at(0x1000, 0)
        })
    );
    let _ = client.start_upload(t0, b, at(0x1000, 0)).unwrap();
    assert_eq!(
        client.start_upload(t0, c, at(0x1000, 0)),
        Err(StartError::Full(2))
    );
    assert_eq!(
        client.start_download(t0, c, at(0x1000, 0), &[0; 17], DownloadMode::Auto),
        Err(StartError::TooLong {
            len: 17,
            capacity: 16
        })
    );
    let abort = client.cancel(a, SdoAbort::General).unwrap();
    assert_eq!(abort_of(&abort), Some((at(0x1000, 0), 0x0800_0000)));
    assert!(!client.busy(a) && client.busy(b));
    assert_eq!(client.poll_timeout(), Some(TIMEOUT));
}
