//! Driving headless Chromium for the viewer's browser tests and its brushing
//! benchmark: chromedriver in a process group of its own, a browser session
//! with a fresh profile, scripts in the page, and mouse drags on the plots.
//!
//! Needs Debian's `chromium` and `chromium-driver` packages; without them the
//! callers fail and say how to install them.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::{Client, ClientBuilder};
use serde_json::{Value, json};

pub const CHROMIUM: &str = "/usr/bin/chromium";
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
pub const INSTALL: &str = "apt-get update && apt-get install -y chromium chromium-driver";

/// A chromedriver child process in a process group of its own, which the
/// browsers it starts join; the whole group is ended on drop, so that a test
/// that fails before closing its session leaves no browser behind.
pub struct Driver {
    child: tokio::process::Child,
    pub port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        if let Some(pid) = self.child.id() {
            let _ = std::process::Command::new("kill")
                .args(["-TERM", "--", &format!("-{pid}")])
                .stderr(Stdio::null())
                .status();
        }
        let _ = self.child.start_kill();
    }
}

pub fn require(path: &str) {
    assert!(
        Path::new(path).exists(),
        "{path} is missing: the viewer's browser tests need Debian's chromium and chromium-driver; install them with `{INSTALL}`"
    );
}

pub async fn start_driver() -> Driver {
    require(CHROMIUM);
    require(CHROMEDRIVER);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let child = tokio::process::Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .kill_on_drop(true)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {CHROMEDRIVER}: {e}; install with `{INSTALL}`"));
    let deadline = Instant::now() + Duration::from_secs(20);
    while tokio::net::TcpStream::connect(("127.0.0.1", port))
        .await
        .is_err()
    {
        assert!(
            Instant::now() < deadline,
            "chromedriver did not listen on port {port} within 20 s"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Driver { child, port }
}

/// A new, empty Chromium profile directory for one test.
pub fn fresh_profile(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("viewer-e2e-profile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub async fn browser(driver: &Driver, profile: &Path) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": CHROMIUM,
            "args": [
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--disable-dev-shm-usage",
                "--window-size=1500,1200",
                format!("--user-data-dir={}", profile.display()),
            ],
        }),
    );
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{}", driver.port))
        .await
        .expect("webdriver session with headless chromium")
}

pub async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![])
        .await
        .unwrap_or_else(|e| panic!("script failed: {e}\n{script}"))
}

/// Waits until `expr` is truthy in the page, or fails naming it.
/// The WebGL renderer the page draws with (SwiftShader where there is no
/// GPU), printed beside timings so that they can be read for what they are.
pub async fn webgl_renderer(c: &Client) -> Value {
    js(
        c,
        "const gl = document.createElement('canvas').getContext('webgl');
         const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
         return gl ? String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER)) : 'no webgl';",
    )
    .await
}

pub async fn wait_for(c: &Client, expr: &str, secs: u64) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let v = js(
            c,
            &format!("try {{ return !!({expr}); }} catch (e) {{ return false; }}"),
        )
        .await;
        if v == Value::Bool(true) {
            return;
        }
        if Instant::now() > deadline {
            let err = js(c, "return document.getElementById('error') ? document.getElementById('error').textContent : ''").await;
            panic!("timed out after {secs} s waiting for `{expr}`; page error: {err}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// The screen position of data values on plot `plot`'s axes: for a linear
/// axis, screen_x = x0 + kx * x, screen_y = y0 + ky * y.
pub async fn axis_map(c: &Client, plot: usize) -> [f64; 4] {
    let v = js(c, &format!("return window.seekerViewer.axisMap({plot})")).await;
    let a: Vec<f64> = v
        .as_array()
        .expect("axis map")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    [a[0], a[1], a[2], a[3]]
}

/// Moves the mouse with the left button down through `path` (screen
/// pixels), and waits for the page to render the selection it makes.
pub async fn drag(c: &Client, path: &[(f64, f64)]) {
    let before = js(c, "return window.seekerViewer.renders").await;
    drag_only(c, path).await;
    wait_for(c, &format!("window.seekerViewer.renders > {before}"), 120).await;
}

/// Moves the mouse with the left button down through `path` (screen
/// pixels) and returns when the button is up, waiting for nothing in the
/// page: for a zoom or pan, which renders no selection.
pub async fn drag_only(c: &Client, path: &[(f64, f64)]) {
    let mut mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveTo {
            duration: None,
            x: path[0].0,
            y: path[0].1,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        });
    for &(x, y) in &path[1..] {
        mouse = mouse.then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(150)),
            x,
            y,
        });
    }
    mouse = mouse.then(PointerAction::Up {
        button: MOUSE_BUTTON_LEFT,
    });
    c.perform_actions(mouse).await.expect("mouse drag");
    c.release_actions().await.expect("release");
}
