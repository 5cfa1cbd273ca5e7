//! The valve's SDO server and an SDO client wired together in process,
//! shared by `canopen_sdo.rs` and `canopen_sdo_fuzz.rs`.

#![allow(dead_code, clippy::new_without_default)]

use firmware_model::canopen::devices::valve;
use firmware_model::canopen::od::{Dictionary, ObjectAddress, ObjectHooks, Value};
use firmware_model::canopen::sdo::{
    DownloadMode, Response, SdoAbort, SdoClient, SdoError, SdoServer,
};
use firmware_model::canopen::{Duration, Frame, NodeId};

pub const TIMEOUT: Duration = Duration::from_millis(50);

pub fn node() -> NodeId {
    NodeId::new(0x10).unwrap()
}

pub fn at(index: u16, sub: u8) -> ObjectAddress {
    ObjectAddress { index, sub }
}

/// The valve's hooks as a test sees them: writes recorded; the spool
/// setpoint refused in current mode (as a real node does).
#[derive(Default)]
pub struct Hooks {
    pub writes: Vec<(ObjectAddress, Value)>,
}

impl ObjectHooks for Hooks {
    fn on_read(&self, address: ObjectAddress) -> Option<Value> {
        (address == at(0x6041, 0)).then_some(Value::U16(0x000F))
    }
    fn on_write(&mut self, address: ObjectAddress, value: Value) -> Result<(), SdoAbort> {
        if address == at(0x6300, 1) {
            return Err(SdoAbort::DeviceState);
        }
        self.writes.push((address, value));
        Ok(())
    }
}

pub type Od = Dictionary<{ valve::LEN }>;

pub struct Pair {
    pub client: SdoClient<4, 64>,
    pub server: SdoServer,
    pub od: Od,
    pub hooks: Hooks,
    pub now: Duration,
    /// Frames the server sent, for the tests that look at the wire.
    pub server_frames: Vec<Frame>,
}

impl Pair {
    pub fn new() -> Pair {
        Pair {
            client: SdoClient::new(TIMEOUT),
            server: SdoServer::new(node(), TIMEOUT),
            od: Od::new(valve::OBJECTS, node()).unwrap(),
            hooks: Hooks::default(),
            now: Duration::ZERO,
            server_frames: Vec::new(),
        }
    }

    /// Delivers `request` and every follow-up until the client completes.
    pub fn run(&mut self, request: Frame) -> Result<Response<64>, SdoError> {
        let mut to_server = Some(request);
        for _ in 0..100 {
            self.now += Duration::from_millis(1);
            let f = to_server.take().expect("a request to deliver");
            let response = self
                .server
                .on_frame(self.now, &f, &mut self.od, &mut self.hooks)
                .expect("the server answers every 8-byte request");
            self.server_frames.push(response);
            let out = self.client.on_frame(self.now, &response);
            if let Some(done) = out.completed {
                if let Some(abort) = out.frame {
                    // The client's abort reaches the server, which answers nothing.
                    assert_eq!(
                        self.server
                            .on_frame(self.now, &abort, &mut self.od, &mut self.hooks),
                        None
                    );
                }
                assert_eq!(done.node, node());
                return done.result;
            }
            to_server = out.frame;
        }
        panic!("transfer did not finish in 100 exchanges");
    }

    pub fn upload(&mut self, address: ObjectAddress) -> Result<Vec<u8>, SdoError> {
        let f = self.client.start_upload(self.now, node(), address).unwrap();
        match self.run(f)? {
            Response::Uploaded(d) => Ok(d.as_bytes().to_vec()),
            Response::Downloaded => panic!("an upload finished as a download"),
        }
    }

    pub fn download(
        &mut self,
        address: ObjectAddress,
        data: &[u8],
        mode: DownloadMode,
    ) -> Result<(), SdoError> {
        let f = self
            .client
            .start_download(self.now, node(), address, data, mode)
            .unwrap();
        match self.run(f)? {
            Response::Downloaded => Ok(()),
            Response::Uploaded(_) => panic!("a download finished as an upload"),
        }
    }

    /// Sends one raw request to the server; its answer.
    pub fn raw(&mut self, data: [u8; 8]) -> Option<Frame> {
        self.now += Duration::from_millis(1);
        let f = Frame::new(0x610, &data).unwrap();
        self.server
            .on_frame(self.now, &f, &mut self.od, &mut self.hooks)
    }
}

pub fn abort_of(frame: &Frame) -> Option<(ObjectAddress, u32)> {
    let d = frame.data();
    (d[0] == 0x80).then(|| {
        (
            at(u16::from_le_bytes([d[1], d[2]]), d[3]),
            u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
        )
    })
}
