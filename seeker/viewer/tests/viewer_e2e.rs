//! The viewer page end to end in headless Chromium driven over WebDriver:
//! brushing a region with the mouse highlights the same candidates in every
//! plot, two selections intersect, narrowing undoes and redoes, the page's
//! CSV equals the API's, survivors added and evicted in the source appear
//! and disappear without a reload, the layout survives in the URL, hovering
//! labels a point and a zoom reaches the WebGL points under the axes; a
//! reload revalidates the cached assets instead of downloading them again.
//!
//! Needs Debian's `chromium` and `chromium-driver` packages; without them the
//! test fails and says so (CI installs them).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod viewer_common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fantoccini::Client;
use fantoccini::actions::{InputSource, MouseActions, PointerAction};
use serde_json::{Value, json};
use viewer_common::browser::*;
use viewer_common::*;

/// One browser at a time: the machine is small, and the timings printed
/// should not include another test's page.
static ONE_BROWSER: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

async fn counts(c: &Client) -> Value {
    js(c, "return window.seekerViewer.counts()").await
}

/// Whether screen point `p` lies inside the polygon `poly` (even-odd rule),
/// and how far in pixels it is from the polygon's boundary.
fn in_polygon(poly: &[(f64, f64)], p: (f64, f64)) -> (bool, f64) {
    let mut inside = false;
    let mut dist = f64::INFINITY;
    for k in 0..poly.len() {
        let a = poly[k];
        let b = poly[(k + 1) % poly.len()];
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < a.0 + (p.1 - a.1) / (b.1 - a.1) * (b.0 - a.0) {
            inside = !inside;
        }
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let t = (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        dist = dist.min((p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy));
    }
    (inside, dist)
}

/// Drags a selection box with the mouse in plot `plot` from data point
/// (x0, y0) to (x1, y1), converting with plotly's own axis scales, and waits
/// for the page to render the new selection. Returns the data rectangle the
/// mouse really drew (after rounding to whole pixels) as x and y ranges,
/// low to high, so that the expected selection is computed from what was
/// drawn.
async fn brush(c: &Client, plot: usize, x0: f64, y0: f64, x1: f64, y1: f64) -> [(f64, f64); 2] {
    let [ox, kx, oy, ky] = axis_map(c, plot).await;
    let a = ((ox + kx * x0).round(), (oy + ky * y0).round());
    let b = ((ox + kx * x1).round(), (oy + ky * y1).round());
    drag(c, &[a, ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0), b]).await;
    let span = |p: f64, q: f64| (p.min(q), p.max(q));
    [
        span((a.0 - ox) / kx, (b.0 - ox) / kx),
        span((a.1 - oy) / ky, (b.1 - oy) / ky),
    ]
}

fn inside(r: (f64, f64), v: f64) -> bool {
    r.0 < v && v < r.1
}

fn ids_where(n: u64, keep: impl Fn(&seeker_viewer::Survivor) -> bool) -> BTreeSet<u64> {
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
    let _one_browser = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("links");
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
        "const r = window.seekerViewer.axisRanges(1).x; return r[0] > r[1]",
    )
    .await;
    assert_eq!(reversed, true, "a flipped axis runs from high to low");
    screenshot(&c, "viewer-loaded.png").await;

    // Hovering a point of a scatter plot labels it: survivor 1 is alone at
    // 10 gal and 50 mph.
    let [hx, kx, hy, ky] = axis_map(&c, 0).await;
    let over = MouseActions::new("mouse".into()).then(PointerAction::MoveTo {
        duration: None,
        x: (hx + kx * 10.0).round(),
        y: (hy + ky * 50.0).round(),
    });
    c.perform_actions(over).await.expect("hover");
    c.release_actions().await.expect("release");
    wait_for(
        &c,
        "document.querySelector('.plot-tip').style.display === 'block'",
        10,
    )
    .await;
    let tip = js(&c, "return document.querySelector('.plot-tip').textContent").await;
    assert_eq!(tip, "id 1\nFuel [gal]: 10\nTop speed [mph]: 50");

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
    // 40..=69 % and mass 1008..=1240 kg. A pixel of the mass axis spans
    // about 1.7 kg, so the mass edges sit in gaps of the survivors' masses
    // (none in 1001..=1007 or 1241..=1248 kg), more than 2 px from any.
    js(&c, "window.seekerViewer.newSelection('light'); return null").await;
    let [bx, by] = brush(&c, 1, 39.5, 1004.0, 69.5, 1244.5).await;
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
    let artifacts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../artifacts");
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
                && s.design[2] == seeker_viewer::DesignValue::Text("ultracapacitor".into())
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
        s.design[1] == seeker_viewer::DesignValue::Number(330.0)
            || s.design[1] == seeker_viewer::DesignValue::Number(355.0)
    });
    let k = counts(&c).await;
    assert_eq!(k["candidates"], want_big.len());
    assert_eq!(
        k["historyLength"], 1,
        "a new step after undo drops the redo steps"
    );
    js(&c, "window.seekerViewer.undo(); return null").await;
    assert_eq!(counts(&c).await["candidates"], N);

    // The page's CSV of all candidates equals the API's, with the
    // selections' columns after it.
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
    // The page's CSV adds a column per selection after the API's columns.
    assert_eq!(ph[..ah.len()], ah[..]);
    assert_eq!(
        ph[ah.len()..],
        ["in Selection 1".to_string(), "in light".to_string()]
    );
    assert_eq!(prows.len(), arows.len());
    for (id, arow) in &arows {
        let prow = prows
            .get(id)
            .unwrap_or_else(|| panic!("id {id} missing from the page csv"));
        for (a, p) in arow.iter().zip(prow) {
            assert!(same_field(a, p), "id {id}: api {a:?} vs page {p:?}");
        }
    }

    // Sort the table by fuel, twice for descending: the first row then has
    // the most fuel, 29 gal, and the lowest such id, 20 (i = 19).
    for _ in 0..2 {
        c.execute(
            "document.querySelector('#table th[data-col=\"fuel_gal\"]').click(); return null",
            vec![],
        )
        .await
        .expect("sort");
    }
    let first = js(
        &c,
        "const cols = [...document.querySelectorAll('#table th')].map((th) => th.dataset.col);
         const cells = [...document.querySelectorAll('#table tbody tr:first-child td')].map((td) => td.textContent);
         return [cells[cols.indexOf('id')], cells[cols.indexOf('fuel_gal')]];",
    )
    .await;
    assert_eq!(first, json!(["20", "29"]));
    // Rename the active selection through its field.
    c.execute(
        "const f = document.getElementById('selection-name'); f.value = 'lightest powertrains';
         f.dispatchEvent(new Event('change')); return null",
        vec![],
    )
    .await
    .expect("rename");
    assert_eq!(
        counts(&c).await["selections"][1]["name"],
        "lightest powertrains"
    );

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
        "const r = window.seekerViewer.axisRanges(0).x; return r[0] > r[1]",
    )
    .await;
    assert_eq!(reversed, true, "a flipped axis runs from high to low");

    c.close().await.expect("close browser");
    drop(driver);
    let _ = std::fs::remove_dir_all(&profile);
    server.stop().await.expect("server stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lasso_and_histogram_brushing_select_what_they_cover() {
    const N: u64 = 300;
    let server = start(source(N), None).await;
    let _one_browser = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("lasso");
    let c = browser(&driver, &profile).await;
    // Plot 1: fuel vs top speed; plots 2 and 3: histograms of powertrain
    // mass and of storage type.
    let layout = json!({"cols": 2, "plots": [
        {"type": "scatter", "x": "fuel_gal", "y": "top_speed_mph", "flipX": false, "flipY": false},
        {"type": "hist", "x": "powertrain_mass_kg"},
        {"type": "hist", "x": "storage_type"}
    ]});
    let hash: String = layout
        .to_string()
        .bytes()
        .map(|b| format!("%{b:02X}"))
        .collect();
    c.goto(&server.url(&format!("/?poll=60000#layout={hash}")))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 30).await;
    assert_eq!(js(&c, "return window.seekerViewer.layout()").await, layout);

    // Lasso a region in plot 1, picked with the page's own mode button.
    c.execute(
        "document.getElementById('mode-lasso').click(); return null",
        vec![],
    )
    .await
    .expect("lasso mode");
    let [x0, kx, y0, ky] = axis_map(&c, 0).await;
    let to_px = |x: f64, y: f64| ((x0 + kx * x).round(), (y0 + ky * y).round());
    let screen = |s: &seeker_viewer::Survivor| (x0 + kx * s.metrics[0], y0 + ky * s.metrics[1]);
    // An L-shaped (concave) lasso with its edges half-way between grid
    // lines, so that which points are inside does not hang on how the
    // browser rounds the pointer path.
    let all = survivors(N);
    let lasso = [
        to_px(11.5, 51.5),
        to_px(26.5, 51.5),
        to_px(26.5, 55.5),
        to_px(16.5, 55.5),
        to_px(16.5, 62.5),
        to_px(11.5, 62.5),
    ];
    for s in &all {
        let d = in_polygon(&lasso, screen(s)).1;
        assert!(
            d > 2.0,
            "survivor {} lies {d:.1} px from the lasso's edge",
            s.id
        );
    }
    let mut path = lasso.to_vec();
    path.push(lasso[0]);
    drag(&c, &path).await;
    let want: BTreeSet<u64> = all
        .iter()
        .filter(|s| in_polygon(&lasso, screen(s)).0)
        .map(|s| s.id)
        .collect();
    // Fuel 12..=26 by speed 52..=55 (15 x 4), and fuel 12..=16 by speed
    // 56..=62 (5 x 7): 95 grid points, one survivor each.
    assert_eq!(want.len(), 95);
    let got = id_set(&js(&c, "return window.seekerViewer.selectionIds(0)").await);
    assert_eq!(got, want);
    let hl = js(&c, "return window.seekerViewer.highlighted(1)").await;
    assert_eq!(
        hl["selections"][0],
        want.len(),
        "the histogram shows the lasso's candidates: {hl}"
    );
    // So does the histogram of a textual variable, one bar per storage type.
    let hl = js(&c, "return window.seekerViewer.highlighted(2)").await;
    assert_eq!(hl["selections"][0], want.len(), "{hl}");
    assert_eq!(hl["base"], N);

    // Brush the histogram's bars 7..=17 in a new selection, from the left
    // edge of bar 7 to the right edge of bar 17, so that every bar centre is
    // half a bar (about 8 px) from the box. The page bins 1000..=1499 kg into
    // 30 bars of 499/30 kg starting half a bar below the minimum; no mass
    // (an integer) falls on a bar edge.
    let size = 499.0 / 30.0;
    let start = 1000.0 - size / 2.0;
    let bin = |m: f64| ((m - start) / size).floor();
    js(&c, "window.seekerViewer.newSelection('mass'); return null").await;
    c.execute(
        "document.getElementById('mode-select').click(); return null",
        vec![],
    )
    .await
    .expect("box mode");
    let [x0, kx, y0, ky] = axis_map(&c, 1).await;
    let yr = js(&c, "return window.seekerViewer.axisRanges(1).y").await;
    let (ylo, yhi) = (yr[0].as_f64().expect("y"), yr[1].as_f64().expect("y"));
    let a = (
        (x0 + kx * (start + 7.0 * size)).round(),
        (y0 + ky * (ylo + 0.02 * (yhi - ylo))).round(),
    );
    let b = (
        (x0 + kx * (start + 18.0 * size)).round(),
        (y0 + ky * (yhi - 0.02 * (yhi - ylo))).round(),
    );
    drag(&c, &[a, b]).await;
    let want: BTreeSet<u64> = survivors(N)
        .iter()
        .filter(|s| (7.0..=17.0).contains(&bin(s.metrics[3])))
        .map(|s| s.id)
        .collect();
    assert!(want.len() > 50, "{}", want.len());
    let got = id_set(&js(&c, "return window.seekerViewer.selectionIds(1)").await);
    assert_eq!(got, want);
    let hl = js(&c, "return window.seekerViewer.highlighted(0)").await;
    assert_eq!(hl["selections"][1], want.len(), "{hl}");
    screenshot(&c, "viewer-lasso-histogram.png").await;

    c.close().await.expect("close browser");
    drop(driver);
    let _ = std::fs::remove_dir_all(&profile);
}

/// 20,000 survivors in a 4 x 4 grid of WebGL scatter plots: a brush still
/// selects exactly the candidates in its box. Prints how long the page took
/// to load and to show a brush (figures, not asserted).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_thousand_survivors_in_a_four_by_four_grid() {
    const N: u64 = 20_000;
    let server = start(source(N), None).await;
    let _one_browser = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("large");
    let c = browser(&driver, &profile).await;
    let names = [
        "fuel_gal",
        "top_speed_mph",
        "energy_recovered_pct",
        "powertrain_mass_kg",
    ];
    let mut plots = Vec::new();
    for y in names {
        for x in names {
            plots.push(json!({"type": "scatter", "x": x, "y": if x == y { "tmtsf" } else { y }}));
        }
    }
    let layout = json!({"cols": 4, "plots": plots});
    let hash: String = layout
        .to_string()
        .bytes()
        .map(|b| format!("%{b:02X}"))
        .collect();
    let t0 = Instant::now();
    c.goto(&server.url(&format!("/?poll=60000#layout={hash}")))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 120).await;
    let load = t0.elapsed();
    assert_eq!(counts(&c).await["candidates"], N);
    let hl = js(&c, "return window.seekerViewer.highlighted(15)").await;
    assert_eq!(
        hl["base"],
        N - N / 50,
        "every 50th tmtsf is not finite and not drawn"
    );

    // Plot 2 is top speed (x) against fuel (y): brush 52.5..57.5 mph by
    // 12.5..17.5 gal, 5 x 5 grid points of 20,000 / 300 survivors each.
    let [x0, kx, y0, ky] = axis_map(&c, 1).await;
    let a = ((x0 + kx * 52.5).round(), (y0 + ky * 12.5).round());
    let b = ((x0 + kx * 57.5).round(), (y0 + ky * 17.5).round());
    let t1 = Instant::now();
    drag(&c, &[a, b]).await;
    let brush = t1.elapsed();
    let (xs, ys) = (
        ((a.0 - x0) / kx, (b.0 - x0) / kx),
        ((a.1 - y0) / ky, (b.1 - y0) / ky),
    );
    let span = |r: (f64, f64)| (r.0.min(r.1), r.0.max(r.1));
    let (xs, ys) = (span(xs), span(ys));
    let want = ids_where(N, |s| inside(xs, s.metrics[1]) && inside(ys, s.metrics[0]));
    let k = counts(&c).await;
    assert_eq!(k["selections"][0]["count"], want.len());
    let hl = js(&c, "return window.seekerViewer.highlighted(12)").await;
    assert_eq!(hl["selections"][0], want.len(), "{hl}");
    // A steady-state redraw of all 16 plots, WebGL only (no data change).
    let redraw = js(
        &c,
        "const a = performance.now();
         return Promise.all(window.seekerViewer.plotDivs().map((gd) => Plotly.relayout(gd, {'xaxis.range': [11, 28]}))).then(() => new Promise((res) =>
           requestAnimationFrame(() => requestAnimationFrame(() => res(performance.now() - a)))));",
    )
    .await;
    // The zoom, made in the interactive figures, reaches the points below.
    let ranges = js(
        &c,
        "return [...document.querySelectorAll('.plot-points')].map((gd) => gd._fullLayout.xaxis.range)",
    )
    .await;
    assert_eq!(ranges, json!([[11, 28], [11, 28], [11, 28], [11, 28]]));
    let renderer = webgl_renderer(&c).await;
    let render_ms = js(&c, "return window.seekerViewer.lastRenderMs").await;
    println!(
        "20,000 survivors, 4 x 4 grid, WebGL renderer {renderer}: page ready in {:.1} s; mouse drag (300 ms of moves) to highlighted in all plots {:.2} s; the page's render pass after the brush {:.0} ms; a zoom of all plots, WebGL redrawn, {:.0} ms (brushing speed: cargo bench -p seeker --bench viewer_brush)",
        load.as_secs_f64(),
        brush.as_secs_f64(),
        render_ms.as_f64().unwrap_or(f64::NAN),
        redraw.as_f64().unwrap_or(f64::NAN)
    );
    screenshot(&c, "viewer-20000.png").await;
    c.close().await.expect("close browser");
    drop(driver);
    let _ = std::fs::remove_dir_all(&profile);
}

/// What the page's assets cost the network, from Resource Timing: per asset
/// its path, the bytes transferred (headers included) and its body's size as
/// sent and as decoded.
const ASSET_TRANSFERS: &str = "return performance.getEntriesByType('resource')
    .filter((e) => new URL(e.name).pathname.includes('/assets/'))
    .map((e) => ({ path: new URL(e.name).pathname, transfer: e.transferSize,
                   encoded: e.encodedBodySize, decoded: e.decodedBodySize }))";

fn total(entries: &Value, key: &str) -> u64 {
    entries
        .as_array()
        .map(|a| a.iter().filter_map(|e| e[key].as_u64()).sum())
        .unwrap_or(0)
}

/// The browser keeps the assets: the first load gets them compressed, and a
/// reload revalidates each (304, headers only) instead of downloading
/// plotly.js again; the page works after it. With a token, so that the
/// modules' imports of each other go through the import map. Prints what
/// each load transferred.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reload_revalidates_the_assets_instead_of_downloading_them() {
    const TOKEN: &str = "reload-token";
    let server = start(source(50), Some(TOKEN)).await;
    let _one_browser = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("reload");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url(&format!("/?token={TOKEN}&poll=60000")))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    let first = js(&c, ASSET_TRANSFERS).await;
    let n = seeker_viewer::ASSETS.len();
    assert_eq!(first.as_array().map(Vec::len), Some(n), "{first}");
    let plotly = first
        .as_array()
        .and_then(|a| a.iter().find(|e| e["path"] == "/assets/plotly.min.js"))
        .expect("plotly.min.js loaded");
    let (encoded, decoded) = (
        plotly["encoded"].as_u64().unwrap_or(0),
        plotly["decoded"].as_u64().unwrap_or(0),
    );
    assert!(
        encoded > 0 && encoded < decoded / 2,
        "plotly.min.js came compressed: {plotly}"
    );

    c.refresh().await.expect("reload the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    assert_eq!(counts(&c).await["candidates"], 50);
    let reload = js(&c, ASSET_TRANSFERS).await;
    assert_eq!(reload.as_array().map(Vec::len), Some(n), "{reload}");
    // A revalidation is a request and a 304, a few hundred bytes of headers;
    // Chrome reports the cached body's sizes for it, so only the transfer
    // tells.
    for e in reload.as_array().into_iter().flatten() {
        let bytes = e["transfer"].as_u64().unwrap_or(u64::MAX);
        assert!(bytes < 1000, "no asset body again: {e}");
    }
    let (before, after) = (total(&first, "transfer"), total(&reload, "transfer"));
    assert!(
        after < before / 100,
        "{after} bytes on reload, {before} first"
    );
    println!(
        "the page's {n} assets: first load {before} bytes over the network ({} decoded), reload {after} bytes",
        total(&first, "decoded")
    );
    c.close().await.expect("close browser");
    drop(driver);
    let _ = std::fs::remove_dir_all(&profile);
}
