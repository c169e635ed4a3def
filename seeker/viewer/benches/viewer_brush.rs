//! How fast the viewer brushes 20,000 survivors in a 4 x 4 grid of WebGL
//! scatter plots, in headless Chromium: serves the synthetic survivors of the
//! viewer tests from a `MemorySource`, opens the page, drags selection boxes
//! with the mouse in several plots (with one and with two named selections,
//! so that the intersection is drawn too), and prints the page's load time
//! and, per brush:
//!
//! - the time from plotly's selection event (at the end of the drag) to the
//!   frame that shows the linked highlight in all 16 plots, and from the
//!   mouse button's release to that frame;
//! - how long the button was held for the drag's 300 ms of scripted moves,
//!   which grows when the page cannot keep up while the box is dragged, and
//!   how often the highlights were redrawn meanwhile;
//!
//! then the medians and maxima. Every brush is checked to select exactly the
//! survivors inside its box and to be highlighted in another plot.
//!
//!     cargo bench -p seeker-viewer --bench viewer_brush [-- --survivors N --brushes K]
//!
//! `VIEWER_BENCH_ASSETS=DIR` serves the page's script modules found in DIR
//! (by name: `plots.js`, `overlay.js`, ...) instead of the compiled-in ones,
//! to measure a change to them (or another revision's, from
//! `git archive REV seeker/viewer/src/assets`) without rebuilding.
//!
//! Needs Debian's `chromium` and `chromium-driver` packages. The figures
//! depend on the browser's renderer, which the bench prints: without a GPU,
//! Chromium draws WebGL in software (SwiftShader).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

#[path = "../tests/viewer_common/mod.rs"]
mod viewer_common;

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use viewer_common::browser::{
    axis_map, browser, drag, fresh_profile, js, start_driver, wait_for, webgl_renderer,
};
use viewer_common::{source, survivors};

/// The grid's columns (x) and rows (y): four of the survivors' metrics, by
/// index; a diagonal plot shows its column against `tmtsf` (metric 4).
const GRID: [usize; 4] = [0, 1, 2, 3];
/// How long the scripted mouse moves of one drag take (two moves of 150 ms,
/// see `browser::drag`): the button is held longer when the page lags.
const DRAG_MS: u64 = 300;
const NAMES: [&str; 5] = [
    "fuel_gal",
    "top_speed_mph",
    "energy_recovered_pct",
    "powertrain_mass_kg",
    "tmtsf",
];

/// One brush: the plot, and the data box it drags, x then y. The box edges
/// lie half-way between the integer values of fuel, top speed and recovered
/// energy, so no survivor sits on an edge.
struct Brush {
    plot: usize,
    x: (f64, f64),
    y: (f64, f64),
    /// Start a new named selection first (the second one's intersection
    /// with the first is drawn in gold).
    new_selection: bool,
}

fn brushes() -> Vec<Brush> {
    let b = |plot, x, y, new_selection| Brush {
        plot,
        x,
        y,
        new_selection,
    };
    vec![
        // Top speed (x) against fuel (y), as the e2e test brushes it.
        b(1, (52.5, 57.5), (12.5, 17.5), false),
        // Fuel against top speed: a wide box.
        b(4, (10.5, 24.5), (50.5, 60.5), false),
        // Recovered energy against fuel.
        b(2, (30.5, 55.5), (11.5, 20.5), false),
        // A second selection: fuel against recovered energy.
        b(8, (14.5, 27.5), (25.5, 60.5), true),
        // Recovered energy against top speed.
        b(6, (20.5, 45.5), (53.5, 63.5), false),
        // Top speed against recovered energy: a small box.
        b(9, (55.5, 58.5), (40.5, 48.5), false),
        // Fuel against top speed again: nearly everything.
        b(4, (9.5, 29.5), (49.5, 64.5), false),
    ]
}

struct Args {
    survivors: u64,
    brushes: usize,
}

fn args() -> Args {
    let mut out = Args {
        survivors: 20_000,
        brushes: usize::MAX,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut num = |name: &str| -> u64 {
            it.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{name} needs a number"))
        };
        match a.as_str() {
            "--survivors" => out.survivors = num("--survivors"),
            "--brushes" => out.brushes = num("--brushes") as usize,
            // cargo bench passes --bench; anything else is cargo's too.
            _ => {}
        }
    }
    out
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NAN, f64::max)
}

fn main() {
    let args = args();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    rt.block_on(run(args));
}

async fn run(args: Args) {
    let n = args.survivors;
    let server = serve(n).await;
    let driver = start_driver().await;
    let profile = fresh_profile("brush-bench");
    let c = browser(&driver, &profile).await;
    let renderer = webgl_renderer(&c).await;

    let mut plots = Vec::new();
    for &y in &GRID {
        for &x in &GRID {
            let y = if x == y { 4 } else { y };
            plots.push(json!({"type": "scatter", "x": NAMES[x], "y": NAMES[y]}));
        }
    }
    let layout = json!({"cols": 4, "plots": plots});
    let hash: String = layout
        .to_string()
        .bytes()
        .map(|b| format!("%{b:02X}"))
        .collect();
    let t0 = Instant::now();
    c.goto(&format!("{server}/?poll=600000#layout={hash}"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 300).await;
    let load = t0.elapsed();
    let k = js(&c, "return window.seekerViewer.counts().candidates").await;
    assert_eq!(k, n, "every survivor is a candidate");
    // The page's times of the mouse button going down and up, recorded
    // before plotly handles them.
    js(
        &c,
        "document.addEventListener('mousedown', () => { window.benchMouseDown = performance.now(); }, true);
         document.addEventListener('mouseup', () => { window.benchMouseUp = performance.now(); }, true);
         return null",
    )
    .await;
    println!(
        "viewer brushing: {n} survivors, 4 x 4 grid, WebGL renderer {}",
        renderer.as_str().unwrap_or("?")
    );
    wait_for(&c, "window.seekerViewer.timings.painted !== undefined", 300).await;
    let timings = js(&c, "return window.seekerViewer.timings").await;
    let ms = |k: &str| timings[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "page ready {:.2} s after opening; its script started {:.0} ms after navigation began, then had the data in {:.0} ms, the figures built in {:.0} ms and the first frame painted in {:.0} ms",
        load.as_secs_f64(),
        ms("start"),
        ms("fetch"),
        ms("ready"),
        ms("painted"),
    );

    let data = survivors(n);
    let mut event_ms = Vec::new();
    let mut release_ms = Vec::new();
    let mut held_ms = Vec::new();
    let mut selection = 0;
    for (k, b) in brushes().iter().take(args.brushes).enumerate() {
        if b.new_selection {
            let before = js(&c, "return window.seekerViewer.renders").await;
            js(&c, "window.seekerViewer.newSelection(); return null").await;
            wait_for(&c, &format!("window.seekerViewer.renders > {before}"), 300).await;
            selection += 1;
        }
        let (xm, ym) = (GRID[b.plot % 4], GRID[b.plot / 4]);
        let ym = if xm == ym { 4 } else { ym };
        let [ox, kx, oy, ky] = axis_map(&c, b.plot).await;
        let p0 = ((ox + kx * b.x.0).round(), (oy + ky * b.y.0).round());
        let p1 = ((ox + kx * b.x.1).round(), (oy + ky * b.y.1).round());
        let brushes_before = js(&c, "return window.seekerViewer.brushes").await;
        let previews_before = js(&c, "return window.seekerViewer.previews")
            .await
            .as_u64()
            .unwrap_or(0);
        let wall = Instant::now();
        drag(&c, &[p0, ((p0.0 + p1.0) / 2.0, (p0.1 + p1.1) / 2.0), p1]).await;
        wait_for(
            &c,
            &format!("window.seekerViewer.brushes > {brushes_before}"),
            300,
        )
        .await;
        let wall = wall.elapsed();
        let t = js(
            &c,
            "const b = window.seekerViewer.lastBrush; return [b.selectedAt, b.drawnAt, window.benchMouseUp, window.benchMouseDown];",
        )
        .await;
        let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        let (selected_at, drawn_at, up_at, down_at) =
            (num(&t[0]), num(&t[1]), num(&t[2]), num(&t[3]));
        let previews = js(&c, "return window.seekerViewer.previews").await;
        // What the mouse really drew, after rounding to whole pixels.
        let span = |a: f64, b: f64| (a.min(b), a.max(b));
        let xs = span((p0.0 - ox) / kx, (p1.0 - ox) / kx);
        let ys = span((p0.1 - oy) / ky, (p1.1 - oy) / ky);
        let inside = |r: (f64, f64), v: f64| r.0 < v && v < r.1;
        let want = data
            .iter()
            .filter(|s| inside(xs, s.metrics[xm]) && inside(ys, s.metrics[ym]))
            .count();
        let got = js(
            &c,
            &format!("return window.seekerViewer.counts().selections[{selection}].count"),
        )
        .await;
        assert_eq!(got, want, "brush {} selects what its box holds", k + 1);
        let other = (b.plot + 5) % 16;
        let hl = js(
            &c,
            &format!("return window.seekerViewer.highlighted({other})"),
        )
        .await;
        let shown = hl["selections"][selection].as_u64().unwrap_or(0) as usize;
        let drawable = data
            .iter()
            .filter(|s| {
                let (xo, yo) = (GRID[other % 4], GRID[other / 4]);
                let yo = if xo == yo { 4 } else { yo };
                inside(xs, s.metrics[xm])
                    && inside(ys, s.metrics[ym])
                    && s.metrics[xo].is_finite()
                    && s.metrics[yo].is_finite()
            })
            .count();
        assert_eq!(
            shown,
            drawable,
            "brush {} is highlighted in plot {}",
            k + 1,
            other + 1
        );
        let ev = drawn_at - selected_at;
        let rel = drawn_at - up_at;
        let held = up_at - down_at;
        println!(
            "brush {} in plot {:>2}: {:>5} selected{}; selection event to drawn {:>4.0} ms, mouse release to drawn {:>4.0} ms; button held {:>4.0} ms for {DRAG_MS} ms of moves, {} highlight redraws while dragging (WebDriver round trip {:.2} s)",
            k + 1,
            b.plot + 1,
            want,
            if selection > 0 {
                format!(
                    " (selection {}, intersection {})",
                    selection + 1,
                    js(&c, "return window.seekerViewer.counts().intersection").await
                )
            } else {
                String::new()
            },
            ev,
            rel,
            held,
            previews.as_u64().unwrap_or(0) - previews_before,
            wall.as_secs_f64()
        );
        held_ms.push(held);
        event_ms.push(ev);
        release_ms.push(rel);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    println!(
        "selection event to drawn: median {:.0} ms, max {:.0} ms; mouse release to drawn: median {:.0} ms, max {:.0} ms; button held median {:.0} ms, max {:.0} ms for {DRAG_MS} ms of moves ({} brushes)",
        median(&event_ms),
        max(&event_ms),
        median(&release_ms),
        max(&release_ms),
        median(&held_ms),
        max(&held_ms),
        event_ms.len()
    );
    c.close().await.expect("close browser");
    drop(driver);
    let _ = std::fs::remove_dir_all(&profile);
}

/// The viewer on a free port, serving `n` survivors; with
/// `VIEWER_BENCH_ASSETS=DIR` it serves the modules found in DIR instead of
/// the compiled-in ones, so that a change to the script can be measured
/// without rebuilding.
async fn serve(n: u64) -> String {
    let mut app = seeker_viewer::router(source(n), None);
    if let Some(dir) = std::env::var_os("VIEWER_BENCH_ASSETS") {
        let dir = std::path::PathBuf::from(dir);
        let mut overrides = axum::Router::new();
        for asset in seeker_viewer::ASSETS.iter().filter(|a| a.module) {
            let Ok(script) = std::fs::read_to_string(dir.join(asset.name)) else {
                continue;
            };
            overrides = overrides.route(
                &format!("/assets/{}", asset.name),
                axum::routing::get(move || {
                    let script = script.clone();
                    async move {
                        (
                            [(axum::http::header::CONTENT_TYPE, "text/javascript")],
                            script,
                        )
                    }
                }),
            );
        }
        app = overrides.fallback_service(app);
    }
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move { axum::serve(listener, app).await });
    format!("http://{addr}")
}
