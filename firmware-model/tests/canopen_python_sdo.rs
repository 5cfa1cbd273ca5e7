//! Our SDO against an independent one: the python `canopen` package,
//! connected to the Rust side by a pipe instead of a CAN bus
//! (`protocol/sdo_peer.py`), on the valve's shipped EDS.
//!
//! * python's SDO client (`RemoteNode`) against the valve's
//!   `slave::Slave`: expedited and segmented uploads and downloads, and the
//!   abort codes of a missing object, a missing sub-index, a read-only
//!   object, a too-long value and both limits;
//! * our `SdoClient` against python's SDO server (`LocalNode` built from
//!   `valve.eds`): the same objects read back as the table has them, and
//!   what we write lands in python's dictionary.
//!
//! Fails, rather than skips, without python3 and `canopen`
//! (`python3 -m pip install canopen`; tools/ensure-deps does). `PYTHON`
//! picks another interpreter.

use firmware_model::canopen::devices::{valve, ERROR_HISTORY_LEN};
use firmware_model::canopen::od::{ObjectAddress, Value};
use firmware_model::canopen::sdo::{
    ClientOutput, DownloadMode, Response, SdoAbort, SdoClient, SdoError, Side,
};
use firmware_model::canopen::slave::Slave;
use firmware_model::canopen::{Duration, Frame, NodeId};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

fn node() -> NodeId {
    NodeId::new(0x10).unwrap()
}

fn at(index: u16, sub: u8) -> ObjectAddress {
    ObjectAddress { index, sub }
}

struct Peer {
    child: Child,
    to: ChildStdin,
    from: BufReader<ChildStdout>,
}

impl Peer {
    fn spawn(mode: &str) -> Peer {
        let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("protocol");
        let mut child = Command::new(&python)
            .arg(dir.join("sdo_peer.py"))
            .arg(mode)
            .arg(dir.join("valve.eds"))
            .arg("0x10")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot run {python}: {e}; install python3 and `pip install canopen`")
            });
        let to = child.stdin.take().unwrap();
        let from = BufReader::new(child.stdout.take().unwrap());
        Peer { child, to, from }
    }

    fn send(&mut self, f: &Frame) {
        let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
        writeln!(self.to, "{:03X}#{hex}", f.id()).unwrap();
        self.to.flush().unwrap();
    }

    /// The next frame python sent, or `None` when it has exited.
    fn recv(&mut self) -> Option<Frame> {
        let mut line = String::new();
        if self.from.read_line(&mut line).unwrap() == 0 {
            return None;
        }
        let (id, data) = line.trim().split_once('#').expect("ID#HEX");
        let bytes: Vec<u8> = (0..data.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&data[i..i + 2], 16).unwrap())
            .collect();
        Some(Frame::new(u16::from_str_radix(id, 16).unwrap(), &bytes).unwrap())
    }

    /// Closes python's stdin and returns (success, stderr).
    fn finish(self) -> (bool, String) {
        drop(self.to);
        let out = self.child.wait_with_output().unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }
}

#[test]
fn python_sdo_client_against_our_server() {
    let mut slave =
        Slave::<{ valve::LEN }, ERROR_HISTORY_LEN>::new(valve::OBJECTS, node()).unwrap();
    let _boot = slave.boot(Duration::ZERO).unwrap();
    let mut peer = Peer::spawn("client");
    let mut now = Duration::ZERO;
    let mut requests = 0;
    while let Some(f) = peer.recv() {
        now += Duration::from_millis(1);
        requests += 1;
        if let Some(r) = slave.on_frame(now, &f, &mut ()).frame {
            peer.send(&r);
        }
    }
    let (ok, log) = peer.finish();
    println!("{log}");
    assert!(
        ok,
        "python canopen's client checks failed ({requests} requests):\n{log}"
    );
    assert!(!log.contains("FAIL"), "{log}");
    // What python wrote is in our dictionary.
    assert_eq!(slave.dictionary().get(at(0x1017, 0)), Ok(Value::U16(250)));
    assert_eq!(slave.dictionary().get(at(0x1400, 5)), Ok(Value::U16(35)));
}

type Client = SdoClient<1, 64>;

/// Runs one transfer of `client` with python until it completes.
fn run(client: &mut Client, peer: &mut Peer, first: Frame) -> Result<Response<64>, SdoError> {
    let now = Duration::ZERO;
    let mut f = first;
    loop {
        peer.send(&f);
        // Python's node sends other frames too (its boot-up): the client
        // takes what is its own and ignores the rest, as on a bus.
        let ClientOutput { frame, completed } = loop {
            let r = peer.recv().expect("python answers");
            let out = client.on_frame(now, &r);
            if out.frame.is_some() || out.completed.is_some() {
                break out;
            }
            assert_ne!(
                r.id(),
                0x590,
                "an SDO response the client did nothing with: {r:?}"
            );
        };
        if let Some(done) = completed {
            if let Some(abort) = frame {
                peer.send(&abort);
            }
            return done.result;
        }
        f = frame.expect("the next request");
    }
}

fn upload(client: &mut Client, peer: &mut Peer, a: ObjectAddress) -> Result<Vec<u8>, SdoError> {
    let f = client.start_upload(Duration::ZERO, node(), a).unwrap();
    run(client, peer, f).map(|r| match r {
        Response::Uploaded(d) => d.as_bytes().to_vec(),
        Response::Downloaded => panic!("an upload finished as a download"),
    })
}

fn download(
    client: &mut Client,
    peer: &mut Peer,
    a: ObjectAddress,
    data: &[u8],
    mode: DownloadMode,
) -> Result<Response<64>, SdoError> {
    let f = client
        .start_download(Duration::ZERO, node(), a, data, mode)
        .unwrap();
    run(client, peer, f)
}

#[test]
fn our_sdo_client_against_python_server() {
    let mut peer = Peer::spawn("server");
    let mut c = Client::new(Duration::from_secs(5));
    let p = &mut peer;
    assert_eq!(
        upload(&mut c, p, at(0x1000, 0)).unwrap(),
        valve::DEVICE_TYPE.to_le_bytes()
    );
    assert_eq!(
        upload(&mut c, p, at(0x1008, 0)).unwrap(),
        valve::DEVICE_NAME.as_bytes()
    );
    assert_eq!(
        upload(&mut c, p, at(0x1800, 1)).unwrap(),
        0x4000_0190u32.to_le_bytes()
    );
    let hb = 250u16.to_le_bytes();
    assert_eq!(
        download(&mut c, p, at(0x1017, 0), &hb, DownloadMode::Auto),
        Ok(Response::Downloaded)
    );
    let timeout = 35u16.to_le_bytes();
    assert_eq!(
        download(&mut c, p, at(0x1400, 5), &timeout, DownloadMode::Segmented),
        Ok(Response::Downloaded)
    );
    let err = upload(&mut c, p, at(0x1234, 0)).unwrap_err();
    assert_eq!(
        (err.abort, err.by),
        (SdoAbort::ObjectDoesNotExist, Side::Server)
    );
    let (ok, log) = peer.finish();
    assert!(ok, "python canopen's server failed:\n{log}");
    assert!(
        log.contains("0x1017=250") && log.contains("0x1400:05=35"),
        "{log}"
    );
}
