//! The viewer page end to end in headless Chromium driven over WebDriver:
//! brushing a region with the mouse highlights the same candidates in every
//! plot, two selections intersect, narrowing undoes and redoes, the page's
//! CSV equals the API's, survivors added and evicted in the source appear
//! and disappear without a reload, and the layout survives in the URL.
//!
//! Needs Debian's `chromium` and `chromium-driver` packages; without them the
//! test fails and says so (CI installs them).

mod viewer_common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::{Client, ClientBuilder};
use serde_json::{Value, json};
use viewer_common::*;

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const INSTALL: &str = "apt-get update && apt-get install -y chromium chromium-driver";

/// A chromedriver child process, killed on drop.
struct Driver {
    child: tokio::process::Child,
    port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.start_kill();
    }
}

fn require(path: &str) {
    assert!(
        Path::new(path).exists(),
        "{path} is missing: the viewer's browser tests need Debian's chromium and chromium-driver; install them with `{INSTALL}`"
    );
}

async fn start_driver() -> Driver {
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

async fn browser(driver: &Driver, profile: &Path) -> Client {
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

async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![])
        .await
        .unwrap_or_else(|e| panic!("script failed: {e}\n{script}"))
}

/// Waits until `expr` is truthy in the page, or fails naming it.
async fn wait_for(c: &Client, expr: &str, secs: u64) {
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

async fn counts(c: &Client) -> Value {
    js(c, "return window.seekerViewer.counts()").await
}

/// Drags a selection box with the mouse in plot `plot` from data point
/// (x0, y0) to (x1, y1), converting with plotly's own axis scales, and waits
/// for the page to render the new selection. Returns the data rectangle the
/// mouse really drew (after rounding to whole pixels) as x and y ranges,
/// low to high, so that the expected selection is computed from what was
/// drawn.
async fn brush(c: &Client, plot: usize, x0: f64, y0: f64, x1: f64, y1: f64) -> [(f64, f64); 2] {
    let n = if plot == 0 {
        String::new()
    } else {
        (plot + 1).to_string()
    };
    let px = js(
        c,
        &format!(
            "const gd = window.seekerViewer.plotDiv();
             const xa = gd._fullLayout.xaxis{n}, ya = gd._fullLayout.yaxis{n};
             const r = gd.getBoundingClientRect();
             const p = (x, y) => [Math.round(r.left + xa._offset + xa.l2p(x)), Math.round(r.top + ya._offset + ya.l2p(y))];
             const d = (q) => [xa.p2l(q[0] - r.left - xa._offset), ya.p2l(q[1] - r.top - ya._offset)];
             const a = p({x0}, {y0}), b = p({x1}, {y1});
             return a.concat(b, d(a), d(b));"
        ),
    )
    .await;
    let p: Vec<f64> = px
        .as_array()
        .expect("pixel coordinates")
        .iter()
        .map(|v| v.as_f64().expect("number"))
        .collect();
    let before = js(c, "return window.seekerViewer.renders").await;
    let mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveTo {
            duration: None,
            x: p[0],
            y: p[1],
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(150)),
            x: (p[0] + p[2]) / 2.0,
            y: (p[1] + p[3]) / 2.0,
        })
        .then(PointerAction::MoveTo {
            duration: Some(Duration::from_millis(150)),
            x: p[2],
            y: p[3],
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    c.perform_actions(mouse).await.expect("mouse drag");
    c.release_actions().await.expect("release");
    wait_for(c, &format!("window.seekerViewer.renders > {before}"), 10).await;
    let span = |a: f64, b: f64| (a.min(b), a.max(b));
    [span(p[4], p[6]), span(p[5], p[7])]
}

fn inside(r: (f64, f64), v: f64) -> bool {
    r.0 < v && v < r.1
}

fn ids_where(n: u64, keep: impl Fn(&seeker::viewer::Survivor) -> bool) -> BTreeSet<u64> {
    survivors(n)
        .into_iter()
        .filter(|s| keep(s))
        .map(|s| s.id)
        .collect()
}

fn id_set(v: &Value) -> BTreeSet<u64> {
    v.as_array()
        .expect("id list")
        .iter()
        .map(|x| x.as_u64().expect("id"))
        .collect()
}

async fn screenshot(c: &Client, name: &str) -> PathBuf {
    // The pointer leaves the plots, so that no hover label hides points.
    let away = MouseActions::new("mouse".into()).then(PointerAction::MoveTo {
        duration: None,
        x: 2.0,
        y: 2.0,
    });
    c.perform_actions(away).await.expect("move pointer away");
    c.release_actions().await.expect("release");
    let png = c.screenshot().await.expect("screenshot");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("viewer-e2e");
    std::fs::create_dir_all(&dir).expect("artifact dir");
    let path = dir.join(name);
    std::fs::write(&path, &png).expect("write screenshot");
    println!("screenshot: {}", path.display());
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_links_selections_narrows_exports_and_updates_live() {
    const N: u64 = 300;
    const TOKEN: &str = "e2e-token";
    let src = source(N);
    let server = start(src.clone(), Some(TOKEN)).await;
    let driver = start_driver().await;
    let profile = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("viewer-e2e-profile-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&profile);
    let c = browser(&driver, &profile).await;

    c.goto(&server.url(&format!("/?token={TOKEN}&poll=200")))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 30).await;
    let k = counts(&c).await;
    assert_eq!(k["survivors"], N);
    assert_eq!(k["candidates"], N);
    // The default layout pairs the four criteria: (fuel, top speed) and
    // (recovered energy, powertrain mass); top speed and recovered energy
    // are maximised, so only recovered energy, on an x axis, is flipped.
    let layout = js(&c, "return window.seekerViewer.layout()").await;
    assert_eq!(layout["plots"][0]["x"], "fuel_gal");
    assert_eq!(layout["plots"][0]["y"], "top_speed_mph");
    assert_eq!(layout["plots"][1]["x"], "energy_recovered_pct");
    assert_eq!(layout["plots"][1]["flipX"], true);
    assert_eq!(layout["plots"][0]["flipX"], false);
    let reversed = js(
        &c,
        "const r = window.seekerViewer.plotDiv()._fullLayout.xaxis2.range; return r[0] > r[1]",
    )
    .await;
    assert_eq!(reversed, true, "a flipped axis runs from high to low");
    screenshot(&c, "viewer-loaded.png").await;

    // Brush in plot 1 (fuel vs top speed): the box between grid lines holds
    // fuel 13..=17 gal by top speed 53..=57 mph, 5 x 5 = 25 grid points,
    // each exactly one survivor (see `survivor`).
    let [bx, by] = brush(&c, 0, 12.5, 52.5, 17.5, 57.5).await;
    let want_red = ids_where(N, |s| inside(bx, s.metrics[0]) && inside(by, s.metrics[1]));
    assert_eq!(want_red.len(), 25);
    let got_red = id_set(&js(&c, "return window.seekerViewer.selectionIds(0)").await);
    assert_eq!(got_red, want_red);
    // Linked display: plot 2 (recovered energy vs mass) draws the same 25 in red.
    let hl = js(&c, "return window.seekerViewer.highlighted(1)").await;
    assert_eq!(hl["selections"][0], 25, "{hl}");
    assert_eq!(hl["base"], N);

    // A second selection, in plot 2 on a flipped axis: recovered energy
    // about 40..=69 % and mass about 1000..=1249 kg (a pixel of the mass
    // axis spans more than 1 kg, so the exact box is the one drawn).
    js(&c, "window.seekerViewer.newSelection('light'); return null").await;
    let [bx, by] = brush(&c, 1, 39.5, 999.5, 69.5, 1249.5).await;
    let want_purple = ids_where(N, |s| inside(bx, s.metrics[2]) && inside(by, s.metrics[3]));
    assert!(want_purple.len() > 25, "{}", want_purple.len());
    let got_purple = id_set(&js(&c, "return window.seekerViewer.selectionIds(1)").await);
    assert_eq!(got_purple, want_purple);
    let want_gold: BTreeSet<u64> = want_red.intersection(&want_purple).copied().collect();
    assert!(!want_gold.is_empty());
    let k = counts(&c).await;
    assert_eq!(k["intersection"], want_gold.len());
    let hl0 = js(&c, "return window.seekerViewer.highlighted(0)").await;
    assert_eq!(hl0["gold"], want_gold.len(), "{hl0}");
    assert_eq!(hl0["selections"][1], want_purple.len(), "{hl0}");
    let shot = screenshot(&c, "viewer-selections.png").await;
    let artifacts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../artifacts");
    std::fs::create_dir_all(&artifacts).expect("artifacts dir");
    std::fs::copy(&shot, artifacts.join("viewer.png")).expect("copy screenshot");

    // Narrow to the purple selection, then by a structural constraint, undo
    // twice back to all survivors, redo both.
    js(&c, "window.seekerViewer.narrowToSelection(); return null").await;
    wait_for(
        &c,
        &format!(
            "window.seekerViewer.counts().candidates === {}",
            want_purple.len()
        ),
        10,
    )
    .await;
    js(
        &c,
        "window.seekerViewer.addConstraint('storage_type', {values: ['ultracapacitor']}); return null",
    )
    .await;
    let want_caps = survivors(N)
        .iter()
        .filter(|s| {
            want_purple.contains(&s.id)
                && s.design[2] == seeker::viewer::DesignValue::Text("ultracapacitor".into())
        })
        .count();
    let k = counts(&c).await;
    assert_eq!(k["candidates"], want_caps);
    assert_eq!(k["historyPos"], 2);
    // The red selection is still there, limited to what is left.
    let want_red_left = want_gold.iter().filter(|id| (*id - 1) % 2 == 0).count();
    assert_eq!(k["selections"][0]["count"], want_red_left);
    js(&c, "window.seekerViewer.undo(); return null").await;
    assert_eq!(counts(&c).await["candidates"], want_purple.len());
    js(&c, "window.seekerViewer.undo(); return null").await;
    let k = counts(&c).await;
    assert_eq!(k["candidates"], N);
    assert_eq!(k["historyPos"], 0);
    assert_eq!(k["historyLength"], 2);
    js(&c, "window.seekerViewer.redo(); return null").await;
    assert_eq!(counts(&c).await["candidates"], want_purple.len());
    js(&c, "window.seekerViewer.redo(); return null").await;
    assert_eq!(counts(&c).await["candidates"], want_caps);
    // A numeric range through the page's own form.
    js(&c, "window.seekerViewer.goTo(0); return null").await;
    c.execute(
        "document.getElementById('constraint-column').value = 'engine_hp';
         document.getElementById('constraint-column').dispatchEvent(new Event('change'));
         document.getElementById('constraint-min').value = '300';
         document.getElementById('constraint-apply').click(); return null",
        vec![],
    )
    .await
    .expect("constraint form");
    let want_big = ids_where(N, |s| {
        s.design[1] == seeker::viewer::DesignValue::Number(330.0)
            || s.design[1] == seeker::viewer::DesignValue::Number(355.0)
    });
    let k = counts(&c).await;
    assert_eq!(k["candidates"], want_big.len());
    assert_eq!(
        k["historyLength"], 1,
        "a new step after undo drops the redo steps"
    );
    js(&c, "window.seekerViewer.undo(); return null").await;
    assert_eq!(counts(&c).await["candidates"], N);

    // The page's CSV of all candidates equals the API's.
    let page_csv = js(&c, "return window.seekerViewer.csv()").await;
    let api_csv = request(
        server.addr,
        "GET",
        "/api/survivors.csv",
        &[("authorization", &format!("Bearer {TOKEN}"))],
    )
    .await;
    assert_eq!(api_csv.status, 200);
    let (ph, prows) = parse_csv(page_csv.as_str().expect("csv text"));
    let (ah, arows) = parse_csv(&api_csv.body);
    assert_eq!(ph, ah);
    assert_eq!(prows.len(), arows.len());
    for (id, arow) in &arows {
        let prow = prows
            .get(id)
            .unwrap_or_else(|| panic!("id {id} missing from the page csv"));
        for (a, p) in arow.iter().zip(prow) {
            assert!(same_field(a, p), "id {id}: api {a:?} vs page {p:?}");
        }
    }

    // Live: a survivor evicted and one added in the source show on the page.
    let v0 = js(&c, "return window.seekerViewer.version").await;
    assert!(src.evict(1));
    src.insert(survivor(1000)).expect("insert");
    wait_for(
        &c,
        &format!("window.seekerViewer.version !== {v0} && window.seekerViewer.candidateIds().includes(1001)"),
        10,
    )
    .await;
    let ids = id_set(&js(&c, "return window.seekerViewer.candidateIds()").await);
    assert_eq!(ids.len() as u64, N);
    assert!(!ids.contains(&1) && ids.contains(&1001));
    let hl = js(&c, "return window.seekerViewer.highlighted(0)").await;
    assert_eq!(hl["base"], N);

    // Flip plot 1's x axis with its checkbox: the layout goes into the URL,
    // and opening that URL afresh restores it.
    c.execute(
        "document.querySelector('#plot-controls .plot-ctl .flipX').click(); return null",
        vec![],
    )
    .await
    .expect("flip");
    let url = c.current_url().await.expect("url");
    assert!(url.fragment().unwrap_or("").starts_with("layout="), "{url}");
    c.goto("about:blank").await.expect("leave");
    c.goto(url.as_str()).await.expect("reopen");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 30).await;
    let layout = js(&c, "return window.seekerViewer.layout()").await;
    assert_eq!(layout["plots"][0]["flipX"], true);
    let reversed = js(
        &c,
        "const r = window.seekerViewer.plotDiv()._fullLayout.xaxis.range; return r[0] > r[1]",
    )
    .await;
    assert_eq!(reversed, true, "a flipped axis runs from high to low");

    c.close().await.expect("close browser");
    drop(driver);
    let _ = std::fs::remove_dir_all(&profile);
    server.stop().await.expect("server stop");
}
