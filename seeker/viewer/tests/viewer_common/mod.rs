//! Shared by the viewer tests and the brushing benchmark: a known set of
//! survivors on a grid, a server on a free port, a small HTTP client, and
//! (in `browser`) headless Chromium.

#![allow(dead_code)]

pub mod browser;

use std::net::SocketAddr;

use http_body_util::{BodyExt, Empty};
use hyper::body::Bytes;
use seeker_viewer::{
    DesignValue, MemorySource, MetricInfo, RunStatus, Sense, Survivor, SurvivorSource,
    VariableInfo, ViewMeta,
};
use tokio::sync::oneshot;

pub const AXLES: [f64; 4] = [9.0, 9.8, 10.2, 10.6];
pub const ENGINES_HP: [f64; 3] = [280.0, 330.0, 355.0];

/// The run's description: four design variables (one textual) and five
/// metrics, four of them criteria.
pub fn meta() -> ViewMeta {
    let vars = [
        "axle_ratio",
        "engine_hp",
        "storage_type",
        "motor_peak_torque_nm",
    ];
    let variables = vars
        .iter()
        .map(|n| VariableInfo::from(seeker_model::design::variable(n).expect("known variable")))
        .collect();
    let metric = |name: &str, unit: &str, sense| MetricInfo {
        name: name.into(),
        unit: unit.into(),
        sense,
    };
    ViewMeta {
        run: "fmtv-test".into(),
        status: RunStatus::Running,
        variables,
        metrics: vec![
            metric("fuel_gal", "gal", Some(Sense::Minimize)),
            metric("top_speed_mph", "mph", Some(Sense::Maximize)),
            metric("energy_recovered_pct", "%", Some(Sense::Maximize)),
            metric("powertrain_mass_kg", "kg", Some(Sense::Minimize)),
            metric("tmtsf", "-", None),
        ],
    }
}

/// Survivor `i` (id `i + 1`): fuel 10..29 gal by `i % 20`, top speed
/// 50..64 mph by `i / 20`, so that for `i < 300` every (fuel, speed) pair is
/// a distinct integer grid point; recovered energy `20 + (7 i mod 50)` %,
/// mass `1000 + (37 i mod 500)` kg; `tmtsf` is not finite for every 50th.
pub fn survivor(i: u64) -> Survivor {
    let storage = if i.is_multiple_of(2) {
        "ultracapacitor"
    } else {
        "nimh"
    };
    Survivor {
        id: i + 1,
        design: vec![
            DesignValue::Number(AXLES[(i % 4) as usize]),
            DesignValue::Number(ENGINES_HP[(i % 3) as usize]),
            DesignValue::Text(storage.into()),
            DesignValue::Number([748.0, 844.0, 941.0][((i / 3) % 3) as usize]),
        ],
        metrics: vec![
            10.0 + (i % 20) as f64,
            50.0 + ((i / 20) % 15) as f64,
            20.0 + ((7 * i) % 50) as f64,
            1000.0 + ((37 * i) % 500) as f64,
            if i.is_multiple_of(50) {
                f64::NAN
            } else {
                0.5 + (i % 7) as f64 / 8.0
            },
        ],
    }
}

pub fn survivors(n: u64) -> Vec<Survivor> {
    (0..n).map(survivor).collect()
}

pub fn source(n: u64) -> MemorySource {
    let s = MemorySource::new(meta());
    s.replace_all(survivors(n)).expect("consistent survivors");
    s
}

/// A running viewer server; dropping it stops the server.
pub struct Server {
    pub addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    pub task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Server {
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    /// Stops the server and waits for it to finish.
    pub async fn stop(mut self) -> std::io::Result<()> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        (&mut self.task).await.expect("server task")
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

/// Serves the viewer over `source` on a free port.
pub async fn start<S: SurvivorSource>(source: S, token: Option<&str>) -> Server {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(seeker_viewer::serve(
        listener,
        source,
        token.map(str::to_string),
        async move {
            let _ = rx.await;
        },
    ));
    Server {
        addr,
        stop: Some(tx),
        task,
    }
}

/// A response as the tests look at it.
pub struct Reply {
    pub status: u16,
    pub headers: hyper::HeaderMap,
    /// The body as text (a compressed body is not, and shows here garbled).
    pub body: String,
    /// The body's bytes as they came.
    pub bytes: Vec<u8>,
}

impl Reply {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.body))
    }

    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.get(name).and_then(|v| v.to_str().ok())
    }
}

/// One HTTP/1.1 request on a fresh connection.
pub async fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
) -> Reply {
    let stream = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let io = hyper_util::rt::TokioIo::new(stream);
    let (mut sender, conn) = hyper::client::conn::http1::handshake(io)
        .await
        .expect("handshake");
    tokio::spawn(conn);
    let mut req = hyper::Request::builder()
        .method(method)
        .uri(path)
        .header("host", addr.to_string());
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    let resp = sender
        .send_request(req.body(Empty::<Bytes>::new()).expect("request"))
        .await
        .expect("response");
    let status = resp.status().as_u16();
    let headers = resp.headers().clone();
    let bytes = resp.into_body().collect().await.expect("body").to_bytes();
    Reply {
        status,
        headers,
        body: String::from_utf8_lossy(&bytes).into_owned(),
        bytes: bytes.to_vec(),
    }
}

pub async fn get(addr: SocketAddr, path: &str) -> Reply {
    request(addr, "GET", path, &[]).await
}

/// CSV text parsed into (header, rows keyed by the id column).
pub fn parse_csv(text: &str) -> (Vec<String>, std::collections::BTreeMap<u64, Vec<String>>) {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = r
        .headers()
        .expect("csv header")
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows = std::collections::BTreeMap::new();
    for rec in r.records() {
        let rec = rec.expect("csv record");
        let fields: Vec<String> = rec.iter().map(str::to_string).collect();
        let id: u64 = fields[0].parse().expect("numeric id");
        assert!(rows.insert(id, fields).is_none(), "id {id} twice in csv");
    }
    (header, rows)
}

/// Two CSV fields are the same value: equal text, or equal numbers.
pub fn same_field(a: &str, b: &str) -> bool {
    if a == b {
        return true;
    }
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}
