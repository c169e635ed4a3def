//! The viewer's HTTP API against a server on a free port: it returns exactly
//! the survivors the source holds, its CSV matches its JSON, it enforces the
//! token and refuses unknown paths, methods and parameters; it serves the
//! page's assets with entity tags (304 on a match) and compressed on request.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod viewer_common;

use seeker_viewer::{DesignValue, RunStatus};
use serde_json::Value;
use viewer_common::*;

#[tokio::test]
async fn survivors_are_exactly_those_of_the_source() {
    let src = source(120);
    let server = start(src.clone(), None).await;

    let reply = get(server.addr, "/api/survivors").await;
    assert_eq!(reply.status, 200);
    assert!(
        reply
            .header("content-type")
            .unwrap_or("")
            .starts_with("application/json")
    );
    let body = reply.json();
    assert_eq!(body["version"], src.current_version());
    assert_eq!(
        body["variables"],
        serde_json::json!([
            "axle_ratio",
            "engine_hp",
            "storage_type",
            "motor_peak_torque_nm"
        ])
    );
    assert_eq!(
        body["metrics"],
        serde_json::json!([
            "fuel_gal",
            "top_speed_mph",
            "energy_recovered_pct",
            "powertrain_mass_kg",
            "tmtsf"
        ])
    );
    let list = body["survivors"].as_array().expect("survivors array");
    assert_eq!(list.len(), 120);
    for (i, s) in list.iter().enumerate() {
        let want = survivor(i as u64);
        assert_eq!(s["id"], want.id);
        let design: Vec<Value> = want
            .design
            .iter()
            .map(|d| match d {
                DesignValue::Number(x) => serde_json::json!(x),
                DesignValue::Text(t) => serde_json::json!(t),
            })
            .collect();
        assert_eq!(s["design"], Value::Array(design), "survivor {}", want.id);
        for (k, m) in want.metrics.iter().enumerate() {
            if m.is_finite() {
                assert_eq!(
                    s["metrics"][k].as_f64(),
                    Some(*m),
                    "survivor {} metric {k}",
                    want.id
                );
            } else {
                // A non-finite metric has no JSON number: it is sent as null.
                assert!(s["metrics"][k].is_null(), "survivor {} metric {k}", want.id);
            }
        }
    }

    // Evicting and inserting shows up at once, under a new version.
    assert!(src.evict(5));
    assert!(!src.evict(5), "a second eviction finds nothing");
    src.insert(survivor(500)).expect("insert");
    let body = get(server.addr, "/api/survivors").await.json();
    let ids: Vec<u64> = body["survivors"]
        .as_array()
        .expect("array")
        .iter()
        .map(|s| s["id"].as_u64().expect("id"))
        .collect();
    assert_eq!(ids.len(), 120);
    assert!(!ids.contains(&5));
    assert!(ids.contains(&501));
    assert_eq!(body["version"], src.current_version());
    server.stop().await.expect("clean stop");
}

#[tokio::test]
async fn polling_with_the_version_is_not_modified_until_a_change() {
    let src = source(10);
    let server = start(src.clone(), None).await;
    let first = get(server.addr, "/api/survivors").await;
    let v = src.current_version();
    assert_eq!(first.header("etag"), Some(format!("\"{v}\"").as_str()));

    let same = get(server.addr, &format!("/api/survivors?since={v}")).await;
    assert_eq!(same.status, 304);
    assert!(same.body.is_empty());
    let tag = format!("\"{v}\"");
    let same = request(
        server.addr,
        "GET",
        "/api/survivors",
        &[("if-none-match", &tag)],
    )
    .await;
    assert_eq!(same.status, 304);

    src.evict(1);
    let changed = get(server.addr, &format!("/api/survivors?since={v}")).await;
    assert_eq!(changed.status, 200);
    assert_eq!(
        changed.json()["survivors"].as_array().map(Vec::len),
        Some(9)
    );
    assert_eq!(changed.json()["version"], v + 1);
}

#[tokio::test]
async fn csv_matches_json() {
    let src = source(60);
    let server = start(src, None).await;
    let json = get(server.addr, "/api/survivors").await.json();
    let csv_reply = get(server.addr, "/api/survivors.csv").await;
    assert_eq!(csv_reply.status, 200);
    assert!(
        csv_reply
            .header("content-type")
            .unwrap_or("")
            .starts_with("text/csv")
    );
    let (header, rows) = parse_csv(&csv_reply.body);
    let mut want_header = vec!["id".to_string()];
    for k in ["variables", "metrics"] {
        for n in json[k].as_array().expect("names") {
            want_header.push(n.as_str().expect("name").to_string());
        }
    }
    assert_eq!(header, want_header);
    let list = json["survivors"].as_array().expect("survivors");
    assert_eq!(rows.len(), list.len());
    for s in list {
        let id = s["id"].as_u64().expect("id");
        let row = &rows[&id];
        let mut want = vec![id.to_string()];
        for v in s["design"].as_array().expect("design") {
            want.push(match v {
                Value::String(t) => t.clone(),
                other => other.to_string(),
            });
        }
        for v in s["metrics"].as_array().expect("metrics") {
            want.push(if v.is_null() {
                String::new()
            } else {
                v.to_string()
            });
        }
        assert_eq!(row.len(), want.len());
        for (a, b) in row.iter().zip(&want) {
            assert!(same_field(a, b), "survivor {id}: csv {a:?} vs json {b:?}");
        }
    }
}

#[tokio::test]
async fn meta_describes_the_run() {
    let src = source(3);
    let server = start(src.clone(), None).await;
    let meta = get(server.addr, "/api/meta").await.json();
    assert_eq!(meta["run"], "fmtv-test");
    assert_eq!(meta["status"], "running");
    assert_eq!(meta["variables"][2]["name"], "storage_type");
    assert_eq!(meta["variables"][2]["textual"], true);
    assert_eq!(meta["variables"][1]["unit"], "hp");
    assert_eq!(meta["metrics"][0]["sense"], "min");
    assert_eq!(meta["metrics"][1]["sense"], "max");
    assert!(meta["metrics"][4]["sense"].is_null());
    src.set_status(RunStatus::Finished);
    let meta = get(server.addr, "/api/meta").await.json();
    assert_eq!(meta["status"], "finished");
}

#[tokio::test]
async fn unknown_paths_methods_and_parameters_are_refused_clearly() {
    let server = start(source(3), None).await;
    let r = get(server.addr, "/api/nothing").await;
    assert_eq!(r.status, 404);
    assert_eq!(r.json()["error"], "no such path: /api/nothing");

    let r = request(server.addr, "POST", "/api/survivors", &[]).await;
    assert_eq!(r.status, 405);
    assert!(r.json()["error"].as_str().unwrap_or("").contains("POST"));

    let r = get(server.addr, "/api/survivors?since=abc").await;
    assert_eq!(r.status, 400);
    assert!(r.json()["error"].as_str().unwrap_or("").contains("since"));

    let r = get(server.addr, "/api/survivors?limit=3").await;
    assert_eq!(r.status, 400);
    assert!(r.json()["error"].as_str().unwrap_or("").contains("limit"));

    let r = get(server.addr, "/api/meta?x=1").await;
    assert_eq!(r.status, 400);
}

#[tokio::test]
async fn the_token_guards_page_assets_and_api() {
    let token = "s3cr et/+";
    let server = start(source(4), Some(token)).await;
    let paths = [
        "/",
        "/assets/main.js",
        "/assets/state.js",
        "/assets/app.css",
        "/assets/plotly.min.js",
        "/api/meta",
        "/api/survivors",
        "/api/survivors.csv",
        "/api/nothing",
    ];
    for p in paths {
        let r = get(server.addr, p).await;
        assert_eq!(r.status, 401, "{p} without token");
        assert!(r.json()["error"].as_str().unwrap_or("").contains("token"));
        let r = request(server.addr, "GET", p, &[("authorization", "Bearer wrong")]).await;
        assert_eq!(r.status, 401, "{p} with a wrong token");
        let r = request(
            server.addr,
            "GET",
            p,
            &[("authorization", "Bearer s3cr et/+x")],
        )
        .await;
        assert_eq!(r.status, 401, "{p} with a longer token");
        let r = request(
            server.addr,
            "GET",
            p,
            &[("authorization", &format!("Bearer {token}"))],
        )
        .await;
        let want = if p == "/api/nothing" { 404 } else { 200 };
        assert_eq!(r.status, want, "{p} with the token");
    }
    // In the query, URL-encoded, as the page passes it on.
    let encoded = "s3cr%20et%2F%2B";
    let r = get(server.addr, &format!("/api/survivors?token={encoded}")).await;
    assert_eq!(r.status, 200);
    let r = get(server.addr, "/api/survivors?token=s3cr").await;
    assert_eq!(r.status, 401);
    // The page hands its token on to the asset URLs.
    let page = get(server.addr, &format!("/?token={encoded}")).await;
    assert_eq!(page.status, 200);
    assert!(
        page.body
            .contains(&format!("assets/main.js?token={encoded}")),
        "{}",
        page.body
    );
    // And the import map hands it on to the modules' imports of each other.
    assert!(
        page.body.contains(&format!(
            "\"./assets/state.js\":\"./assets/state.js?token={encoded}\""
        )),
        "{}",
        page.body
    );
}

#[tokio::test]
async fn page_and_assets_are_served_without_a_network() {
    let server = start(source(1), None).await;
    let page = get(server.addr, "/").await;
    assert_eq!(page.status, 200);
    assert!(
        page.header("content-type")
            .unwrap_or("")
            .starts_with("text/html")
    );
    assert!(page.body.contains("assets/plotly.min.js\""));
    assert!(!page.body.contains("{{TOKEN_QUERY}}"));
    assert!(!page.body.contains("http://") && !page.body.contains("https://"));
    let js = get(server.addr, "/assets/plotly.min.js").await;
    assert_eq!(js.status, 200);
    assert!(js.body.starts_with("/**\n* plotly.js v3"));
    assert!(
        page.body
            .contains("<script type=\"module\" src=\"assets/main.js\"")
    );
    assert!(page.body.contains("<link rel=\"icon\" href=\"data:,\">"));
    assert!(!page.body.contains("{{IMPORT_MAP}}"));
    let api = get(server.addr, "/assets/api.js").await;
    assert!(api.body.contains("window.seekerViewer"));
    for a in seeker_viewer::ASSETS.iter().filter(|a| a.module) {
        let r = get(server.addr, &format!("/assets/{}", a.name)).await;
        assert_eq!(r.status, 200, "{}", a.name);
        assert_eq!(
            r.header("content-type"),
            Some("text/javascript; charset=utf-8"),
            "{}",
            a.name
        );
        assert_eq!(r.bytes, a.body, "{}", a.name);
    }
}

/// The vendored plotly.js as committed, which the server must serve as is.
fn vendored_plotly() -> Vec<u8> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/src/assets/vendor/plotly.min.js"
    );
    std::fs::read(path).expect("vendored plotly.min.js")
}

#[tokio::test]
async fn assets_carry_a_tag_and_a_matching_request_gets_304() {
    let server = start(source(1), None).await;
    for a in seeker_viewer::ASSETS {
        let path = format!("/assets/{}", a.name);
        let first = get(server.addr, &path).await;
        assert_eq!(first.status, 200, "{path}");
        assert_eq!(first.header("cache-control"), Some("no-cache"), "{path}");
        let tag = first.header("etag").expect("etag").to_string();
        assert!(tag.starts_with('"') && tag.ends_with('"'), "{path}: {tag}");
        let again = request(server.addr, "GET", &path, &[("if-none-match", &tag)]).await;
        assert_eq!(again.status, 304, "{path}");
        assert!(again.bytes.is_empty(), "{path}: a 304 has no body");
        assert_eq!(again.header("etag"), Some(tag.as_str()), "{path}");
        let other = request(server.addr, "GET", &path, &[("if-none-match", "\"stale\"")]).await;
        assert_eq!(other.status, 200, "{path}");
        assert_eq!(other.bytes, a.body, "{path}");
    }
    let plotly = get(server.addr, "/assets/plotly.min.js").await;
    assert_eq!(plotly.bytes, vendored_plotly());
}

#[tokio::test]
async fn assets_are_compressed_for_a_client_that_accepts_it() {
    use std::io::Read as _;
    let server = start(source(1), None).await;
    let raw = vendored_plotly();
    let gz = request(
        server.addr,
        "GET",
        "/assets/plotly.min.js",
        &[("accept-encoding", "gzip")],
    )
    .await;
    assert_eq!(gz.status, 200);
    assert_eq!(gz.header("content-encoding"), Some("gzip"));
    assert!(
        gz.bytes.len() < raw.len() / 2,
        "{} bytes gzip of {}",
        gz.bytes.len(),
        raw.len()
    );
    let mut decoded = Vec::new();
    flate2::read::GzDecoder::new(gz.bytes.as_slice())
        .read_to_end(&mut decoded)
        .expect("gzip body");
    assert!(decoded == raw, "the gzip body decodes to the vendored file");
    // The compressed body is another body, with a tag of its own, which a
    // revalidation names.
    let tag = gz.header("etag").expect("etag").to_string();
    assert!(tag.ends_with("-gzip\""), "{tag}");
    let plain = get(server.addr, "/assets/plotly.min.js").await;
    assert_ne!(plain.header("etag"), Some(tag.as_str()));
    let again = request(
        server.addr,
        "GET",
        "/assets/plotly.min.js",
        &[("accept-encoding", "gzip"), ("if-none-match", &tag)],
    )
    .await;
    assert_eq!(again.status, 304);
    assert!(again.bytes.is_empty());

    let br = request(
        server.addr,
        "GET",
        "/assets/main.js",
        &[("accept-encoding", "br")],
    )
    .await;
    assert_eq!(br.status, 200);
    assert_eq!(br.header("content-encoding"), Some("br"));
    let main = seeker_viewer::ASSETS
        .iter()
        .find(|a| a.name == "main.js")
        .expect("main.js");
    assert!(br.bytes.len() < main.body.len());

    // Assets are GET only, with the same JSON error as every other route.
    let r = request(server.addr, "POST", "/assets/main.js", &[]).await;
    assert_eq!(r.status, 405);
    assert!(r.json()["error"].as_str().unwrap_or("").contains("POST"));
}

#[test]
fn memory_source_refuses_inconsistent_survivors() {
    let src = seeker_viewer::MemorySource::new(meta());
    let mut bad = survivor(0);
    bad.metrics.pop();
    let err = src.insert(bad).expect_err("short metrics");
    assert!(err.to_string().contains("4 metrics"), "{err}");
    let err = src
        .replace_all(vec![survivor(0), survivor(0)])
        .expect_err("duplicate id");
    assert!(err.to_string().contains("id 1 appears twice"), "{err}");
    assert!(src.is_empty());
    assert_eq!(src.current_version(), 0);
}

/// `/api/survivors` is compressed for a client that accepts it (the one big
/// answer: 23.5 MB for 20,000 survivors), decodes to the plain body, and a
/// poll with the compressed body's tag or `?since=` still gets a 304.
#[tokio::test]
async fn the_survivors_are_compressed_and_still_revalidate() {
    use std::io::Read as _;
    let server = start(source(2000), None).await;
    let plain = get(server.addr, "/api/survivors").await;
    assert_eq!(plain.status, 200);
    assert_eq!(plain.header("content-encoding"), None);
    let gz = request(
        server.addr,
        "GET",
        "/api/survivors",
        &[("accept-encoding", "gzip")],
    )
    .await;
    assert_eq!(gz.status, 200);
    assert_eq!(gz.header("content-encoding"), Some("gzip"));
    assert!(
        gz.bytes.len() * 3 < plain.bytes.len(),
        "{} bytes gzip of {}",
        gz.bytes.len(),
        plain.bytes.len()
    );
    let mut decoded = Vec::new();
    flate2::read::GzDecoder::new(gz.bytes.as_slice())
        .read_to_end(&mut decoded)
        .expect("gzip body");
    assert!(
        decoded == plain.bytes,
        "the gzip body decodes to the plain one"
    );
    let tag = gz.header("etag").expect("etag").to_string();
    let plain_tag = plain.header("etag").expect("etag").to_string();
    assert_eq!(
        tag,
        format!("{}-gzip\"", plain_tag.trim_end_matches('"')),
        "the compressed body has a tag of its own"
    );
    let again = request(
        server.addr,
        "GET",
        "/api/survivors",
        &[("accept-encoding", "gzip"), ("if-none-match", &tag)],
    )
    .await;
    assert_eq!(again.status, 304);
    assert!(again.bytes.is_empty());
    let version = plain_tag.trim_matches('"');
    let since = request(
        server.addr,
        "GET",
        &format!("/api/survivors?since={version}"),
        &[("accept-encoding", "gzip")],
    )
    .await;
    assert_eq!(since.status, 304);
    let csv = request(
        server.addr,
        "GET",
        "/api/survivors.csv",
        &[("accept-encoding", "gzip")],
    )
    .await;
    assert_eq!(csv.header("content-encoding"), Some("gzip"));
}
