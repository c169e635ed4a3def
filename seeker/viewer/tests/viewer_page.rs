//! The viewer page as an engineer uses it (issue #17), in headless Chromium
//! driven over WebDriver: the drag mode is always at hand and a zoom or pan
//! never traps the selection; the run's funnel and progress are shown and
//! its end is said as such, not as an error.
//!
//! Needs Debian's `chromium` and `chromium-driver` packages; without them the
//! tests fail and say so (CI installs them).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod viewer_common;

use fantoccini::{Client, Locator};
use seeker_viewer::{ConstraintCount, Funnel};
use serde_json::{Value, json};
use viewer_common::browser::*;
use viewer_common::*;

/// One browser at a time: the machine is small.
static ONE_BROWSER: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

async fn click(c: &Client, id: &str) {
    c.find(Locator::Id(id))
        .await
        .unwrap_or_else(|e| panic!("no #{id} on the page: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("#{id} cannot be clicked: {e}"));
}

async fn ranges(c: &Client, plot: usize) -> Value {
    js(c, &format!("return window.seekerViewer.axisRanges({plot})")).await
}

/// The screen points of data points (x0, y0) and (x1, y1) of plot `plot`.
async fn screen(c: &Client, plot: usize, p: [(f64, f64); 2]) -> [(f64, f64); 2] {
    let [ox, kx, oy, ky] = axis_map(c, plot).await;
    p.map(|(x, y)| ((ox + kx * x).round(), (oy + ky * y).round()))
}

fn mid(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0)
}

/// A page of `n` survivors with `layout` in its URL, ready.
async fn open(c: &Client, server: &Server, layout: &Value) {
    let hash = urlencode(&layout.to_string());
    c.goto(&server.url(&format!("/?poll=200#layout={hash}")))
        .await
        .expect("open the page");
    wait_for(c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
}

fn urlencode(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

/// Four scatter plots in two rows, no histogram: the layout where plotly's
/// own mode bar offered no box or lasso. Zoom, then pan, each from the
/// page's toolbar; a drag then zooms or pans and selects nothing; Box select
/// and Escape each give selection back, and Reset axes undoes the zoom.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zoom_and_pan_never_trap_the_selection() {
    let server = start(source(300), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("modes");
    let c = browser(&driver, &profile).await;
    let scatter = |x: &str, y: &str| json!({"type": "scatter", "x": x, "y": y});
    let layout = json!({"cols": 2, "plots": [
        scatter("fuel_gal", "powertrain_mass_kg"),
        scatter("energy_recovered_pct", "powertrain_mass_kg"),
        scatter("fuel_gal", "energy_recovered_pct"),
        scatter("tmtsf", "powertrain_mass_kg"),
    ]});
    open(&c, &server, &layout).await;
    for id in [
        "mode-select",
        "mode-lasso",
        "mode-zoom",
        "mode-pan",
        "reset-axes",
    ] {
        let shown = c
            .find(Locator::Id(id))
            .await
            .expect("mode button")
            .is_displayed()
            .await
            .expect("displayed");
        assert!(shown, "#{id} is not shown");
    }
    assert_eq!(
        js(&c, "return window.seekerViewer.dragmode").await,
        "select"
    );

    // Zoom in plot 2 (the second row): the axes narrow, nothing is selected.
    // The first ranges are kept in the page, to compare there.
    let before = ranges(&c, 2).await;
    js(&c, "window.firstRanges = [0, 2].map((i) => JSON.stringify(window.seekerViewer.axisRanges(i))); return null").await;
    click(&c, "mode-zoom").await;
    wait_for(
        &c,
        "document.getElementById('mode-zoom').getAttribute('aria-pressed') === 'true'",
        10,
    )
    .await;
    let note = js(
        &c,
        "return document.getElementById('mode-note').textContent",
    )
    .await;
    assert!(
        note.as_str().unwrap_or("").contains("Esc"),
        "the zoom mode does not say how to get back: {note}"
    );
    let [a, b] = screen(&c, 2, [(12.0, 30.0), (20.0, 60.0)]).await;
    drag_only(&c, &[a, mid(a, b), b]).await;
    wait_for(
        &c,
        "JSON.stringify(window.seekerViewer.axisRanges(2)) !== window.firstRanges[1]",
        20,
    )
    .await;
    let zoomed = ranges(&c, 2).await;
    let width = |r: &Value| (r["x"][1].as_f64().unwrap() - r["x"][0].as_f64().unwrap()).abs();
    assert!(
        width(&zoomed) < width(&before) / 2.0,
        "{zoomed} after {before}"
    );
    assert_eq!(
        js(&c, "return window.seekerViewer.counts()").await["selections"][0]["count"],
        0
    );

    // Escape gives selection back: the same drag now selects.
    c.execute(
        "document.dispatchEvent(new KeyboardEvent('keydown', {key: 'Escape'})); return null",
        vec![],
    )
    .await
    .expect("escape");
    assert_eq!(
        js(&c, "return window.seekerViewer.dragmode").await,
        "select"
    );
    let [a, b] = screen(&c, 2, [(13.0, 35.0), (18.0, 55.0)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    let selected = js(&c, "return window.seekerViewer.counts()").await["selections"][0]["count"]
        .as_u64()
        .expect("count");
    assert!(selected > 0, "a box drawn after Escape selected nothing");

    // Pan, then Reset axes: the plot is back to its first ranges; Box
    // select from the toolbar selects again.
    click(&c, "mode-pan").await;
    let [a, b] = screen(&c, 0, [(12.0, 1100.0), (16.0, 1200.0)]).await;
    drag_only(&c, &[a, mid(a, b), b]).await;
    wait_for(
        &c,
        "JSON.stringify(window.seekerViewer.axisRanges(0)) !== window.firstRanges[0]",
        20,
    )
    .await;
    click(&c, "reset-axes").await;
    wait_for(
        &c,
        "[0, 2].every((i, k) => JSON.stringify(window.seekerViewer.axisRanges(i)) === window.firstRanges[k])",
        20,
    )
    .await;
    click(&c, "mode-select").await;
    assert_eq!(
        js(&c, "return window.seekerViewer.dragmode").await,
        "select"
    );
    js(
        &c,
        "window.seekerViewer.newSelection('after pan'); return null",
    )
    .await;
    let [a, b] = screen(&c, 0, [(11.0, 1050.0), (25.0, 1450.0)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    let k = js(&c, "return window.seekerViewer.counts()").await;
    assert!(
        k["selections"][1]["count"].as_u64().expect("count") > 0,
        "Box select after a pan selected nothing: {k}"
    );
    c.close().await.expect("close the browser");
}

fn funnel(pending: u64, running: u64, rejected_each: [u64; 2], dominated: u64) -> Funnel {
    let rejected = rejected_each[0].max(rejected_each[1]);
    let front = 300;
    let evaluated = rejected + dominated + front;
    Funnel {
        status: None,
        total: evaluated + pending + running,
        enumeration_complete: true,
        pending,
        running,
        evaluated,
        errors: 0,
        rejected,
        constraints: ["grade60.can_move == 1", "accel.reached_30mph == 1"]
            .iter()
            .zip(rejected_each)
            .map(|(c, n)| ConstraintCount {
                constraint: c.to_string(),
                failed: n,
            })
            .collect(),
        dominated,
        front,
        search: None,
        checks: Some(seeker_store::CheckSummary {
            chosen: 40,
            agreed: 38,
            convicted: 1,
            unchecked: 1,
            notes: vec!["job 17: worker 1's result differed from worker 2's".into()],
            ..Default::default()
        }),
    }
}

async fn text(c: &Client, id: &str) -> String {
    js(
        c,
        &format!("return document.getElementById('{id}').textContent"),
    )
    .await
    .as_str()
    .unwrap_or("")
    .to_string()
}

/// The funnel and the progress are on the page and follow the run; when
/// the run finishes the page says "run finished" and stops polling, and
/// the server going away then is no error. A server that goes away while
/// its run is stopped is said so, not as an error either; one that goes
/// away while the run goes on is an error the page keeps retrying.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_funnel_and_progress_follow_the_run_to_its_end() {
    let src = source(300);
    src.set_funnel(funnel(40, 2, [50, 8], 100));
    let server = start(src.clone(), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("funnel");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url("/?poll=200"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    let list = text(&c, "funnel").await;
    for want in [
        "492 candidates",
        "450 evaluated, 42 to go",
        "50 failed the constraints",
        "50 violate grade60.can_move == 1",
        "8 violate accel.reached_30mph == 1",
        "100 dominated",
        "300 on the front",
        "spot checks: 38 of 40 agreed bit for bit, 1 worker convicted, 1 unchecked (no other worker)",
        "mismatch: job 17: worker 1's result differed from worker 2's",
    ] {
        assert!(list.contains(want), "the funnel lacks `{want}`: {list}");
    }
    assert_eq!(text(&c, "status").await, "running");
    assert_eq!(
        js(&c, "return [document.getElementById('progress').value, document.getElementById('progress').max]").await,
        json!([450, 492])
    );
    assert!(
        text(&c, "progress-text")
            .await
            .starts_with("450 of 492 settled (91 %), 2 running"),
        "{}",
        text(&c, "progress-text").await
    );

    // Progress: the live figures follow without a reload.
    src.set_funnel(funnel(10, 2, [50, 8], 130));
    wait_for(&c, "document.getElementById('progress').value === 480", 20).await;
    let line = text(&c, "progress-text").await;
    assert!(
        line.contains("/s") && line.contains("s left"),
        "no rate: {line}"
    );

    // The run finishes: "run finished", polling stops, no error once the
    // server is gone.
    src.set_funnel(funnel(0, 0, [50, 8], 142));
    src.set_status(seeker_viewer::RunStatus::Finished);
    wait_for(&c, "window.seekerViewer.pollingStopped", 20).await;
    assert_eq!(text(&c, "status").await, "run finished");
    assert!(text(&c, "funnel").await.contains("142 dominated"));
    server.stop().await.expect("viewer");
    tokio::time::sleep(std::time::Duration::from_millis(800)).await;
    assert_eq!(text(&c, "error").await, "");
    assert_eq!(text(&c, "status").await, "run finished");

    // A stopped run whose server goes away: said so, no error.
    let stopped = source(300);
    stopped.set_status(seeker_viewer::RunStatus::Stopped);
    let server = start(stopped, None).await;
    c.goto(&server.url("/?poll=200"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    assert_eq!(text(&c, "status").await, "run stopped");
    server.stop().await.expect("viewer");
    wait_for(
        &c,
        "document.getElementById('status').textContent.includes('the seeker has exited')",
        20,
    )
    .await;
    assert_eq!(text(&c, "error").await, "");

    // A running run whose server goes away: an error, and the page retries.
    let server = start(source(300), None).await;
    c.goto(&server.url("/?poll=200"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    server.stop().await.expect("viewer");
    wait_for(
        &c,
        "document.getElementById('error').textContent.includes('the seeker is not answering')",
        20,
    )
    .await;
    // The header no longer says it runs (issue #30).
    let status = text(&c, "status").await;
    assert!(status.starts_with("not answering since "), "{status}");
    assert!(
        !js(&c, "return window.seekerViewer.pollingStopped")
            .await
            .as_bool()
            .unwrap_or(true)
    );
    c.close().await.expect("close the browser");
}

/// The titles of plot `plot`'s axes, as plotly draws them.
async fn titles(c: &Client, plot: usize) -> Value {
    js(
        c,
        &format!(
            "const gd = window.seekerViewer.plotDivs()[Math.floor({plot} / 2)];
             const n = {plot} % 2 === 0 ? '' : '2';
             const fl = gd._fullLayout;
             return [fl['xaxis' + n].title.text, fl['yaxis' + n].title.text]"
        ),
    )
    .await
}

/// Picks column `name` for axis `axis` ("x" or "y") of plot 0 in its
/// drop-down, as a user does, and waits for the plot to be drawn again.
async fn pick(c: &Client, axis: &str, name: &str) {
    let before = js(c, "return window.seekerViewer.renders").await;
    js(
        c,
        &format!(
            "const s = document.querySelector('#plot-controls .plot-ctl .axis-{axis}');
             s.value = '{name}'; s.dispatchEvent(new Event('change')); return null"
        ),
    )
    .await;
    wait_for(c, &format!("window.seekerViewer.renders > {before}"), 30).await;
}

async fn reversed(c: &Client, plot: usize) -> Value {
    js(
        c,
        &format!(
            "const r = window.seekerViewer.axisRanges({plot}); return [r.x[0] > r.x[1], r.y[0] > r.y[1]]"
        ),
    )
    .await
}

/// Axis titles are the columns in words with their units, a criterion's
/// axis runs with its better end first (left, or down) and says so, for
/// whatever column is picked; the drop-downs list the criteria first.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn axes_say_what_they_show_and_which_way_is_better() {
    let server = start(source(300), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("axes");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url("/?poll=60000"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;

    // The default: fuel (less is better) across, top speed (more is
    // better) up, drawn high to low so that better is down.
    assert_eq!(
        titles(&c, 0).await,
        json!(["Fuel [gal]  ◀ better", "Top speed [mph]  ◀ better"])
    );
    assert_eq!(reversed(&c, 0).await, json!([false, true]));
    assert_eq!(
        titles(&c, 1).await,
        json!([
            "Energy recovered [%]  ◀ better",
            "Powertrain mass [kg]  ◀ better"
        ])
    );
    assert_eq!(reversed(&c, 1).await, json!([true, false]));

    // The drop-down: criteria first, then the design variables, by label.
    let groups = js(
        &c,
        "return [...document.querySelector('#plot-controls .axis-x').children].map((g) =>
           [g.label, [...g.children].map((o) => o.value)])",
    )
    .await;
    assert_eq!(
        groups,
        json!([
            [
                "Criteria",
                [
                    "fuel_gal",
                    "top_speed_mph",
                    "energy_recovered_pct",
                    "powertrain_mass_kg"
                ]
            ],
            [
                "Design variables",
                [
                    "axle_ratio",
                    "engine_hp",
                    "storage_type",
                    "motor_peak_torque_nm"
                ]
            ],
            ["Other metrics", ["tmtsf"]],
        ])
    );
    let label = js(
        &c,
        "return document.querySelector('#plot-controls .axis-x option[value=engine_hp]').textContent",
    )
    .await;
    assert_eq!(label, "Engine maximum power [hp]");

    // Picking columns: each criterion comes out better-first, whichever
    // axis it is on; a design variable has no mark.
    pick(&c, "y", "powertrain_mass_kg").await;
    assert_eq!(reversed(&c, 0).await, json!([false, false]));
    assert_eq!(titles(&c, 0).await[1], "Powertrain mass [kg]  ◀ better");
    pick(&c, "x", "energy_recovered_pct").await;
    assert_eq!(reversed(&c, 0).await, json!([true, false]));
    pick(&c, "y", "top_speed_mph").await;
    assert_eq!(reversed(&c, 0).await, json!([true, true]));
    pick(&c, "x", "engine_hp").await;
    assert_eq!(
        titles(&c, 0).await,
        json!(["Engine maximum power [hp]", "Top speed [mph]  ◀ better"])
    );
    assert_eq!(reversed(&c, 0).await, json!([false, true]));

    // Flipping a criterion by hand turns the mark with it.
    js(
        &c,
        "document.querySelector('#plot-controls .plot-ctl .flipY').click(); return null",
    )
    .await;
    wait_for(
        &c,
        "window.seekerViewer.plotDivs()[0]._fullLayout.yaxis.title.text === 'Top speed [mph]  better ▶'",
        30,
    )
    .await;
    c.close().await.expect("close the browser");
}

/// Clicks screen point `p` with the mouse, without moving while pressed.
async fn click_at(c: &Client, p: (f64, f64)) {
    use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
    let mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveTo {
            duration: None,
            x: p.0,
            y: p.1,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    c.perform_actions(mouse).await.expect("click");
    c.release_actions().await.expect("release");
}

/// The inspector's table: its candidates' headers and, by row label, each
/// candidate's value.
async fn inspector(c: &Client) -> Value {
    js(
        c,
        "const t = document.getElementById('inspector');
         const heads = [...t.querySelectorAll('thead th[data-id]')].map((th) => Number(th.dataset.id));
         const rows = {};
         for (const tr of t.querySelectorAll('tbody tr[data-col]')) {
           rows[tr.dataset.col] = [...tr.querySelectorAll('td')].map((td) => td.textContent);
         }
         const labels = [...t.querySelectorAll('tbody th.row-label')].map((th) => th.textContent);
         return {heads, rows, labels};",
    )
    .await
}

/// A click on a point or a table row shows every variable and metric of
/// the candidate with units; pinned candidates stay side by side. The
/// preferred designs of a selection are a table with chosen columns,
/// design variables first, and both CSVs say which selections hold a row.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_candidate_is_inspected_pinned_and_exported_with_its_selections() {
    let server = start(source(300), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("inspect");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url("/?poll=60000"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;

    // Plot 0 is fuel against top speed: survivor i sits at (10 + i % 20,
    // 50 + i / 20), so (10, 50) is id 1 and (11, 50) is id 2.
    let [p1, p2] = screen(&c, 0, [(10.0, 50.0), (11.0, 50.0)]).await;
    click_at(&c, p1).await;
    wait_for(&c, "window.seekerViewer.inspected === 1", 10).await;
    let view = inspector(&c).await;
    assert_eq!(view["heads"], json!([1]));
    // survivor(0): axle 9.0, 280 hp, ultracapacitor, 748 N m; fuel 10 gal.
    assert_eq!(view["rows"]["engine_hp"], json!(["280"]));
    assert_eq!(view["rows"]["storage_type"], json!(["ultracapacitor"]));
    assert_eq!(view["rows"]["fuel_gal"], json!(["10"]));
    assert_eq!(
        view["rows"]["tmtsf"],
        json!([""]),
        "a non-finite metric is empty"
    );
    let labels = view["labels"].as_array().expect("labels");
    assert_eq!(labels.len(), 9, "every variable and metric: {labels:?}");
    assert_eq!(
        labels[0],
        "Axle ratio (final drive of the conventional truck)"
    );
    assert_eq!(labels[1], "Engine maximum power [hp]");
    assert_eq!(labels[4], "Fuel [gal]");
    assert_eq!(
        js(&c, "return window.seekerViewer.counts()").await["selections"][0]["count"],
        0,
        "a click is no selection"
    );

    // Pin it, click another point: both side by side.
    js(
        &c,
        "document.querySelector('#inspector button.pin').click(); return null",
    )
    .await;
    click_at(&c, p2).await;
    wait_for(&c, "window.seekerViewer.inspected === 2", 10).await;
    let view = inspector(&c).await;
    assert_eq!(view["heads"], json!([1, 2]));
    assert_eq!(view["rows"]["fuel_gal"], json!(["10", "11"]));
    assert_eq!(view["rows"]["engine_hp"], json!(["280", "330"]));

    // A row of the candidates' table is inspected too.
    js(
        &c,
        "document.querySelector('#table tbody tr[data-id=\"7\"] td:nth-child(3)').click(); return null",
    )
    .await;
    wait_for(&c, "window.seekerViewer.inspected === 7", 10).await;
    assert_eq!(inspector(&c).await["heads"], json!([1, 7]));

    // Preferred designs of a selection: design variables first, then the
    // criteria; the column chooser narrows them; the CSV carries a column
    // per selection.
    js(&c, "window.seekerViewer.selectIds([3, 4, 5]); return null").await;
    js(
        &c,
        "window.seekerViewer.newSelection('second'); return null",
    )
    .await;
    js(&c, "window.seekerViewer.selectIds([4, 9]); return null").await;
    js(
        &c,
        "const s = document.getElementById('preferred-selection'); s.value = '0';
         s.dispatchEvent(new Event('change')); return null",
    )
    .await;
    wait_for(
        &c,
        "document.querySelectorAll('#preferred tbody tr').length === 3",
        10,
    )
    .await;
    let heads = js(
        &c,
        "return [...document.querySelectorAll('#preferred thead th')].map((th) => th.dataset.col || 'id')",
    )
    .await;
    assert_eq!(
        heads,
        json!([
            "id",
            "axle_ratio",
            "engine_hp",
            "storage_type",
            "motor_peak_torque_nm",
            "fuel_gal",
            "top_speed_mph",
            "energy_recovered_pct",
            "powertrain_mass_kg"
        ])
    );
    js(
        &c,
        "const cb = document.querySelector('#preferred-columns input[value=\"axle_ratio\"]');
         cb.checked = false; cb.dispatchEvent(new Event('change'));
         const t = document.querySelector('#preferred-columns input[value=\"tmtsf\"]');
         t.checked = true; t.dispatchEvent(new Event('change')); return null",
    )
    .await;
    let csv = js(&c, "return window.seekerViewer.preferredCsv()").await;
    let (header, rows) = parse_csv(csv.as_str().expect("csv"));
    assert_eq!(
        header,
        [
            "id",
            "engine_hp",
            "storage_type",
            "motor_peak_torque_nm",
            "fuel_gal",
            "top_speed_mph",
            "energy_recovered_pct",
            "powertrain_mass_kg",
            "tmtsf",
            "in Selection 1",
            "in second"
        ]
    );
    assert_eq!(rows.keys().copied().collect::<Vec<_>>(), vec![3, 4, 5]);
    assert_eq!(rows[&4][9..], ["1".to_string(), "1".to_string()]);
    assert_eq!(rows[&3][9..], ["1".to_string(), "0".to_string()]);

    let all = js(&c, "return window.seekerViewer.csv()").await;
    let (header, rows) = parse_csv(all.as_str().expect("csv"));
    assert_eq!(header[header.len() - 2..], ["in Selection 1", "in second"]);
    let marks = |id: u64| rows[&id][header.len() - 2..].to_vec();
    assert_eq!(marks(9), ["0", "1"]);
    assert_eq!(marks(5), ["1", "0"]);
    assert_eq!(marks(100), ["0", "0"]);
    c.close().await.expect("close the browser");
}

async fn counts(c: &Client) -> Value {
    js(c, "return window.seekerViewer.counts()").await
}

/// Survivor `i` moved to (fuel, top speed) with a new id.
fn survivor_at(id: u64, fuel_gal: f64, top_speed_mph: f64) -> seeker_viewer::Survivor {
    let mut s = survivor(0);
    s.id = id;
    s.metrics[0] = fuel_gal;
    s.metrics[1] = top_speed_mph;
    s
}

/// A selection is the box drawn, not the ids it held: a design arriving
/// inside it joins it, an evicted one leaves, and the history's counts
/// follow. A constraint that matches nothing is refused, saying so;
/// narrowing to the intersection does not turn everything gold; a deleted
/// selection's outline goes; a reload restores selections and history.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn selections_are_predicates_that_follow_the_survivors_and_a_reload() {
    const N: u64 = 300;
    let src = source(N);
    let server = start(src.clone(), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("predicates");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url("/?poll=200"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;

    // Fuel 13..=17 by top speed 53..=57: 25 survivors (see `survivor`).
    let [a, b] = screen(&c, 0, [(12.5, 52.5), (17.5, 57.5)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    assert_eq!(counts(&c).await["selections"][0]["count"], 25);
    let pred = js(&c, "return window.seekerViewer.selectionPredicate(0)").await;
    assert_eq!(pred["kind"], "box", "{pred}");
    assert!(
        js(
            &c,
            "return window.seekerViewer.plotDivs()[0].layout.selections.length"
        )
        .await
            == 1,
        "the box's outline is drawn"
    );

    // An arrival inside the box joins it; an eviction leaves it.
    src.insert(survivor_at(5000, 15.0, 55.0)).expect("insert");
    wait_for(
        &c,
        "window.seekerViewer.counts().selections[0].count === 26",
        20,
    )
    .await;
    assert!(
        js(
            &c,
            "return window.seekerViewer.selectionIds(0).includes(5000)"
        )
        .await
        .as_bool()
        .unwrap_or(false)
    );
    // Survivor 63 (id 64) sits at fuel 13, top speed 53.
    assert!(src.evict(64));
    wait_for(
        &c,
        "window.seekerViewer.counts().selections[0].count === 25 && !window.seekerViewer.selectionIds(0).includes(64)",
        20,
    )
    .await;

    // A second selection over fuel 15..=19 by 55..=59, then narrow to the
    // intersection: 3 x 3 = 9 designs less none evicted; neither selection
    // is then everything.
    js(
        &c,
        "window.seekerViewer.newSelection('second'); return null",
    )
    .await;
    let [a, b] = screen(&c, 0, [(14.5, 54.5), (19.5, 59.5)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    let k = counts(&c).await;
    assert_eq!(k["intersection"], 9 + 1, "{k}");
    js(
        &c,
        "window.seekerViewer.narrowToIntersection(); return null",
    )
    .await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 10", 20).await;
    let k = counts(&c).await;
    assert_eq!(k["intersection"], 0, "after narrowing all is gold: {k}");
    assert_eq!(k["selections"][0]["count"], 0);
    assert_eq!(k["selections"][1]["count"], 0);
    let labels = js(&c, "return window.seekerViewer.historyLabels()").await;
    assert_eq!(labels, json!(["all survivors (300)", "intersection (10)"]));

    // An eviction inside the step: the history's count follows.
    assert!(src.evict(5000));
    wait_for(
        &c,
        "window.seekerViewer.historyLabels()[1] === 'intersection (9)'",
        20,
    )
    .await;
    assert_eq!(counts(&c).await["candidates"], 9);

    // A constraint that matches nothing is refused and said so.
    c.execute(
        "document.getElementById('constraint-column').value = 'engine_hp';
         document.getElementById('constraint-column').dispatchEvent(new Event('change'));
         document.getElementById('constraint-min').value = '1000';
         document.getElementById('constraint-apply').click(); return null",
        vec![],
    )
    .await
    .expect("constraint form");
    let err = js(&c, "return document.getElementById('error').textContent").await;
    assert!(
        err.as_str()
            .unwrap_or("")
            .contains("the constraint is not applied"),
        "{err}"
    );
    assert_eq!(counts(&c).await["historyLength"], 1);

    // Deleting a selection takes its outline away.
    // The axes now span the 9 candidates, fuel 15..=17 by 55..=57.
    let [a, b] = screen(&c, 0, [(14.95, 54.95), (16.5, 56.5)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    assert_eq!(counts(&c).await["selections"][1]["count"], 4);
    js(
        &c,
        "document.getElementById('delete-selection').click(); return null",
    )
    .await;
    wait_for(
        &c,
        "window.seekerViewer.counts().selections.length === 1 && window.seekerViewer.plotDivs().every((gd) => !(gd.layout.selections || []).length)",
        20,
    )
    .await;

    // A reload restores the selections and the history, applied to the
    // survivors as they are.
    js(
        &c,
        "window.seekerViewer.selectIds([101, 102, 103]); return null",
    )
    .await;
    js(
        &c,
        "window.seekerViewer.setActive(0); window.seekerViewer.undo(); return null",
    )
    .await;
    // 300 less id 64, 5000 in and out again.
    wait_for(&c, "window.seekerViewer.counts().candidates === 299", 20).await;
    c.refresh().await.expect("reload");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    let k = counts(&c).await;
    assert_eq!(k["historyLength"], 1, "{k}");
    assert_eq!(k["historyPos"], 0, "{k}");
    assert_eq!(k["selections"][0]["name"], "Selection 1");
    js(&c, "window.seekerViewer.redo(); return null").await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 9", 20).await;
    // The keys do what the buttons do (issue #30): Ctrl+Z, then Ctrl+Y and
    // Ctrl+Shift+Z, pressed on the keyboard; in a text field they are the
    // field's own.
    js(&c, "document.activeElement.blur(); return null").await;
    ctrl_key(&c, 'z', false).await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 299", 20).await;
    ctrl_key(&c, 'y', false).await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 9", 20).await;
    ctrl_key(&c, 'z', false).await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 299", 20).await;
    ctrl_key(&c, 'z', true).await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 9", 20).await;
    js(
        &c,
        "(document.getElementById('constraint-min') || document.querySelector('input')).focus(); return null",
    )
    .await;
    ctrl_key(&c, 'z', false).await;
    // A redraw the key had asked for would be over by now.
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    assert_eq!(counts(&c).await["candidates"], 9);
    c.close().await.expect("close the browser");
}

/// Presses Ctrl (and Shift) with `key` on the keyboard, as a person does.
async fn ctrl_key(c: &Client, key: char, shift: bool) {
    use fantoccini::actions::{InputSource, KeyAction, KeyActions};
    use fantoccini::key::Key;
    let mut keys = KeyActions::new("keyboard".into()).then(KeyAction::Down {
        value: Key::Control.into(),
    });
    if shift {
        keys = keys.then(KeyAction::Down {
            value: Key::Shift.into(),
        });
    }
    keys = keys
        .then(KeyAction::Down { value: key })
        .then(KeyAction::Up { value: key });
    if shift {
        keys = keys.then(KeyAction::Up {
            value: Key::Shift.into(),
        });
    }
    keys = keys.then(KeyAction::Up {
        value: Key::Control.into(),
    });
    c.perform_actions(keys).await.expect("keys");
    c.release_actions().await.expect("release");
}

/// The page over `source` in a fresh browser profile `profile`, once its
/// parallel coordinates are drawn on `axes` axes; the guard keeps the other
/// browser tests out while it lives.
async fn parcoords_page(
    source: seeker_viewer::MemorySource,
    profile: &str,
    axes: usize,
) -> (Server, tokio::sync::MutexGuard<'static, ()>, Driver, Client) {
    let server = start(source, None).await;
    let one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let c = browser(&driver, &fresh_profile(profile)).await;
    c.goto(&server.url("/?poll=60000"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    wait_for(
        &c,
        &format!(
            "window.seekerViewer.parcoordsDiv().data && window.seekerViewer.parcoordsDiv().data[0].dimensions.length === {axes}"
        ),
        60,
    )
    .await;
    (server, one, driver, c)
}

/// The parallel coordinates show every candidate on the criteria and
/// design variables; ranges on its axes make the active selection, linked
/// to the plots, and it colours by any column.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parallel_coordinates_brush_the_active_selection_and_colour_by_any_column() {
    let (_server, _one, _driver, c) = parcoords_page(source(300), "parcoords", 8).await;
    let labels = js(
        &c,
        "return window.seekerViewer.parcoordsDiv().data[0].dimensions.map((d) => d.label)",
    )
    .await;
    assert_eq!(labels[0], "Fuel [gal]");
    assert_eq!(
        labels[4],
        "Axle ratio (final drive of the conventional truck)"
    );
    assert_eq!(
        js(
            &c,
            "return window.seekerViewer.parcoordsDiv().data[0].dimensions[0].values.length"
        )
        .await,
        300
    );

    // A range on the fuel axis, then one on top speed, as a drag along the
    // axes leaves them: the active selection follows, and the plots show it.
    js(
        &c,
        "Plotly.restyle(window.seekerViewer.parcoordsDiv(), {'dimensions[0].constraintrange': [[12.5, 17.5]]}); return null",
    )
    .await;
    wait_for(
        &c,
        "window.seekerViewer.counts().selections[0].count === 75",
        20,
    )
    .await;
    js(
        &c,
        "Plotly.restyle(window.seekerViewer.parcoordsDiv(), {'dimensions[1].constraintrange': [[52.5, 57.5]]}); return null",
    )
    .await;
    wait_for(
        &c,
        "window.seekerViewer.counts().selections[0].count === 25 && window.seekerViewer.highlighted(0).selections[0] === 25",
        20,
    )
    .await;

    // A box in a plot replaces the selection, and the axes' ranges go.
    let [a, b] = screen(&c, 0, [(19.5, 49.5), (29.5, 52.5)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    wait_for(
        &c,
        "window.seekerViewer.parcoordsDiv().data[0].dimensions.every((d) => !d.constraintrange)",
        20,
    )
    .await;
    assert_eq!(counts(&c).await["selections"][0]["count"], 30);

    // Colour by the engine's power: the lines take its values.
    js(
        &c,
        "const s = document.getElementById('parcoords-color'); s.value = 'engine_hp';
         s.dispatchEvent(new Event('change')); return null",
    )
    .await;
    wait_for(
        &c,
        "window.seekerViewer.parcoordsDiv().data[0].line.colorbar.title.text === 'Engine maximum power [hp]'",
        20,
    )
    .await;
    let colours = js(
        &c,
        "return window.seekerViewer.parcoordsDiv().data[0].line.color.slice(0, 4)",
    )
    .await;
    assert_eq!(colours, json!([280, 330, 355, 280]));
    c.close().await.expect("close the browser");
}

/// Issue #30: a design without a variable (a NiMH design has no cell
/// resistance) keeps its line, drawn at "n/a" on that axis, where plotly
/// dropped it; an axis on which every candidate is the same is named in
/// the note and not drawn.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parallel_coordinates_keep_every_design_and_leave_out_constant_axes() {
    let mut meta = meta();
    for name in ["cell_resistance_ohm", "storage_series"] {
        meta.variables.push(seeker_viewer::VariableInfo::from(
            seeker_model::design::variable(name).expect("known variable"),
        ));
    }
    let source = seeker_viewer::MemorySource::new(meta);
    let survivors = (0..40)
        .map(|i| {
            let mut s = survivor(i);
            // The even designs are ultracapacitors (see `survivor`).
            let resistance = if i % 2 == 0 {
                [7e-4, 1e-3][(i / 2 % 2) as usize]
            } else {
                f64::NAN
            };
            s.design
                .push(seeker_viewer::DesignValue::Number(resistance));
            s.design.push(seeker_viewer::DesignValue::Number(250.0));
            s
        })
        .collect();
    source.replace_all(survivors).expect("consistent survivors");
    // Four criteria and five of the six variables: the string length is
    // 250 for every design.
    let (_server, _one, _driver, c) = parcoords_page(source, "parcoords-missing", 9).await;
    let dims = js(
        &c,
        "return window.seekerViewer.parcoordsDiv().data[0].dimensions.map((d) => ({
           label: d.label, n: d.values.length, finite: d.values.every(Number.isFinite),
           first: d.ticktext ? d.ticktext[0] : null }))",
    )
    .await;
    let dims = dims.as_array().expect("dimensions");
    for d in dims {
        assert_eq!(d["n"], 40, "{d}");
        assert_eq!(d["finite"], true, "every line is drawn on every axis: {d}");
    }
    let cell = dims
        .iter()
        .find(|d| {
            d["label"]
                .as_str()
                .is_some_and(|l| l.starts_with("Ultracapacitor cell resistance"))
        })
        .expect("the cell resistance axis");
    assert_eq!(cell["first"], "n/a", "{cell}");
    assert!(
        !dims.iter().any(|d| d["label"]
            .as_str()
            .is_some_and(|l| l.starts_with("Storage cells in series"))),
        "{dims:?}"
    );
    let note = text(&c, "parcoords-note").await;
    assert!(
        note.contains(
            "the same for every candidate, so not drawn: Storage cells in series per string"
        ) && note.contains("= 250"),
        "{note}"
    );
    c.close().await.expect("close the browser");
}

/// Above 1,000 candidates the parallel coordinates are closed at first and
/// not drawn (their lines would keep a page without a GPU busy for many
/// seconds); opening the panel draws them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn parallel_coordinates_of_many_candidates_wait_to_be_opened() {
    let server = start(source(1500), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("parcoords-many");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url("/?poll=60000"))
        .await
        .expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 120).await;
    // Long enough for the table, drawn after the plots, to be there.
    wait_for(
        &c,
        "document.querySelectorAll('#table tbody tr').length > 0",
        60,
    )
    .await;
    assert_eq!(
        js(&c, "return [document.getElementById('parcoords-box').open, !!window.seekerViewer.parcoordsDiv().data]").await,
        json!([false, false])
    );
    let note = text(&c, "parcoords-note").await;
    assert!(note.contains("1000"), "{note}");
    js(
        &c,
        "document.querySelector('#parcoords-box summary').click(); return null",
    )
    .await;
    wait_for(
        &c,
        "window.seekerViewer.parcoordsDiv().data && window.seekerViewer.parcoordsDiv().data[0].dimensions[0].values.length === 1500",
        120,
    )
    .await;
    c.close().await.expect("close the browser");
}

/// The paper's Table 3 path: the preferred designs follow the active
/// selection, and offer the intersection and the current candidates, so
/// after narrowing to the intersection the designs left are one choice
/// away; an export of nothing says so instead of saving a bare header.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_preferred_designs_follow_the_active_selection_and_offer_the_intersection() {
    let src = source(300);
    let server = start(src.clone(), None).await;
    let _one = ONE_BROWSER.lock().await;
    let driver = start_driver().await;
    let profile = fresh_profile("preferred");
    let c = browser(&driver, &profile).await;
    c.goto(&server.url("/")).await.expect("open the page");
    wait_for(&c, "window.seekerViewer && window.seekerViewer.ready", 60).await;
    let rows = "document.querySelectorAll('#preferred tbody tr').length";
    let note = "return document.getElementById('preferred-note').textContent";
    let choose = |v: &str| {
        format!(
            "const s = document.getElementById('preferred-selection'); s.value = '{v}';
             s.dispatchEvent(new Event('change')); return s.value"
        )
    };

    // Fuel 13..=17 by top speed 53..=57, then a second selection over
    // 15..=19 by 55..=59: 25 designs each, 9 in both (see `survivor`).
    let [a, b] = screen(&c, 0, [(12.5, 52.5), (17.5, 57.5)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    wait_for(&c, &format!("{rows} === 25"), 10).await;
    js(
        &c,
        "window.seekerViewer.newSelection('second'); return null",
    )
    .await;
    // Drawn from the corner outside the first box: a drag that starts
    // inside the first box's outline moves that outline instead.
    let [a, b] = screen(&c, 0, [(19.5, 59.5), (14.5, 54.5)]).await;
    drag(&c, &[a, mid(a, b), b]).await;
    // The table follows the active selection, not the one it showed first.
    wait_for(&c, &format!("{rows} === 25"), 10).await;
    let said = js(&c, note).await;
    assert_eq!(
        said, "25 designs in second (the active selection)",
        "{said}"
    );

    assert_eq!(js(&c, &choose("intersection")).await, "intersection");
    wait_for(&c, &format!("{rows} === 9"), 10).await;

    // Narrowed to the intersection, the selections and the intersection
    // are empty; exporting it says so, and the current candidates are the
    // nine designs, in the CSV too.
    js(
        &c,
        "window.seekerViewer.narrowToIntersection(); return null",
    )
    .await;
    wait_for(&c, "window.seekerViewer.counts().candidates === 9", 20).await;
    wait_for(&c, &format!("{rows} === 0"), 10).await;
    c.find(fantoccini::Locator::Id("export-preferred"))
        .await
        .expect("export button")
        .click()
        .await
        .expect("click export");
    let said = js(&c, note).await;
    assert!(
        said.as_str()
            .unwrap_or("")
            .starts_with("nothing exported: the intersection of the selections holds no designs"),
        "{said}"
    );
    assert_eq!(js(&c, &choose("candidates")).await, "candidates");
    wait_for(&c, &format!("{rows} === 9"), 10).await;
    let csv = js(&c, "return window.seekerViewer.preferredCsv()").await;
    let (_, data) = parse_csv(csv.as_str().expect("csv"));
    assert_eq!(data.len(), 9);
    assert_eq!(
        js(&c, "return window.seekerViewer.exportPreferred()").await,
        true
    );

    // A new selection becomes the active one the picker names.
    js(&c, &choose("active")).await;
    js(&c, "window.seekerViewer.newSelection('third'); return null").await;
    wait_for(
        &c,
        "document.getElementById('preferred-selection').options[0].textContent === 'the active selection (third)'",
        10,
    )
    .await;
    c.close().await.expect("close");
}
