//! Reading a run's results back: the survivors (or, for an export, every
//! result) of a finished or running run, from the space's default database,
//! any database URL, or a running seeker over gRPC; written as a table, CSV
//! or JSON with design variables and metrics in user units.

use std::collections::BTreeSet;
use std::path::PathBuf;

use seeker_client::control::ControlClient;
use seeker_model::job::{Design, DesignValue, Metrics};
use seeker_model::space::Space;
use seeker_store::{AnyStore, JobState, Store, StoreError};
use seeker_viewer::source::{RunView, SeekerSource, StoreSource, ViewSourceError};
use unicode_width::UnicodeWidthStr;

/// Where a run's results are read from.
#[derive(Debug, Clone)]
pub enum RunSource {
    /// A space file: its default database, beside it.
    Space(PathBuf),
    /// A database URL (`sqlite://PATH`, `postgres://...`).
    Db(String),
    /// A running seeker's gRPC address, with the token if one is needed and
    /// the TLS settings for an `https://` one.
    Seeker {
        url: String,
        token: Option<String>,
        tls: seeker_proto::transport::ClientTls,
    },
}

/// One result as the read commands show it.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub job_id: u64,
    /// `done`, `rejected` (by a constraint) or `survivor`.
    pub state: String,
    pub design: Design,
    pub metrics: Metrics,
}

#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error("the database: {0}")]
    Store(#[from] StoreError),
    #[error(transparent)]
    Client(#[from] seeker_client::control::ClientError),
    #[error("{0} holds no run")]
    NoRun(String),
    /// A `--space` that names no file, and no run's database beside it.
    #[error("the space file {0} does not exist; give the one the run was started with")]
    NoSpace(String),
    #[error("a survivor from the seeker has a malformed design: {0}")]
    Malformed(String),
    #[error("{0}")]
    Spec(String),
    #[error(transparent)]
    View(#[from] ViewSourceError),
}

/// Where a read command reads: a run's database, opened, with its URL, or
/// a running seeker to ask.
enum Opened<'a> {
    Store(AnyStore, String),
    Seeker {
        url: &'a str,
        token: Option<&'a str>,
        tls: &'a seeker_proto::transport::ClientTls,
    },
}

async fn open(source: &RunSource) -> Result<Opened<'_>, ResultsError> {
    let url = match source {
        RunSource::Space(p) => space_db(p)?,
        RunSource::Db(u) => u.clone(),
        RunSource::Seeker { url, token, tls } => {
            return Ok(Opened::Seeker {
                url,
                token: token.as_deref(),
                tls,
            });
        }
    };
    Ok(Opened::Store(open_db(&url).await?, url))
}

/// The database beside the space `p`; a space file that is missing is
/// said to be, unless its database is there all the same.
fn space_db(p: &std::path::Path) -> Result<String, ResultsError> {
    let url = seeker_model::spec::default_db(p);
    let db_missing = url
        .strip_prefix("sqlite://")
        .is_some_and(|path| !std::path::Path::new(path).exists());
    if db_missing && !p.exists() {
        return Err(ResultsError::NoSpace(p.display().to_string()));
    }
    Ok(url)
}

/// Opens the database at `url`, which must hold a run.
pub async fn open_db(url: &str) -> Result<AnyStore, ResultsError> {
    // Opening a SQLite file that does not exist would create an empty one.
    if let Some(path) = url.strip_prefix("sqlite://")
        && !std::path::Path::new(path).exists()
    {
        return Err(ResultsError::NoRun(path.to_string()));
    }
    let store = AnyStore::open_existing(url).await?;
    if store.run_info().await?.is_none() {
        return Err(ResultsError::NoRun(url.to_string()));
    }
    Ok(store)
}

/// A run's status: from a running seeker over gRPC (`live` true), or from
/// its database alone, which tells counts, survivors and state but no rate.
pub async fn status(
    source: &RunSource,
) -> Result<(seeker_proto::StatusResponse, bool), ResultsError> {
    let (store, url) = match open(source).await? {
        Opened::Store(store, url) => (store, url),
        Opened::Seeker { url, token, tls } => {
            let s = ControlClient::connect_with(url, token, tls)
                .await?
                .status()
                .await?;
            return Ok((s, true));
        }
    };
    let info = store.run_info().await?.ok_or(ResultsError::NoRun(url))?;
    let counts = store.counts().await?;
    let state =
        seeker_coordinator::run_state(info.control, info.enumeration_complete, Some(&counts));
    let workers = store.workers().await?;
    let quarantined = seeker_store::Isolation::quarantined_workers(&store).await?;
    Ok((
        seeker_proto::StatusResponse {
            run_state: state as i32,
            counts: Some(seeker_proto::Counts {
                pending: counts.pending,
                leased: counts.leased,
                done: counts.done,
                failed: counts.failed,
                rejected: counts.rejected,
            }),
            survivors: store.survivor_count().await?,
            rate_per_s: 0.0,
            workers: workers
                .into_iter()
                .map(|w| seeker_proto::WorkerInfo {
                    worker_id: w.worker_id,
                    name: w.name,
                    threads: w.threads,
                    last_heartbeat_ms: w.last_heartbeat_ms,
                    quarantine_reason: quarantined
                        .iter()
                        .find(|q| q.worker_id == w.worker_id)
                        .map(|q| q.reason.clone())
                        .unwrap_or_default(),
                })
                .collect(),
            enumeration_complete: info.enumeration_complete,
            candidates: 0,
            search: None,
            // Kept by the seeker that refused them, not in the database.
            refused_workers: Vec::new(),
        },
        false,
    ))
}

/// The names of the run's criteria (`test.metric`), in the space's order:
/// the columns a table of survivors shows beside the design variables. They
/// come from the spec recorded with the run (or served by the seeker), so
/// they are the run's even if the space file changed since.
pub async fn criteria(source: &RunSource) -> Result<Vec<String>, ResultsError> {
    let (spec, origin) = match open(source).await? {
        Opened::Store(store, url) => {
            let info = store
                .run_info()
                .await?
                .ok_or_else(|| ResultsError::NoRun(url.clone()))?;
            (info.meta.spec, url)
        }
        Opened::Seeker { url, token, tls } => {
            let client = ControlClient::connect_with(url, token, tls).await?;
            (client.spec().await?, url.to_string())
        }
    };
    let space = seeker_model::spec::space_from_spec(&spec, &origin)
        .map_err(|e| ResultsError::Spec(e.to_string()))?;
    Ok(space.criteria.iter().map(|c| c.metric.clone()).collect())
}

/// The current survivors.
pub async fn survivors(source: &RunSource) -> Result<Vec<Row>, ResultsError> {
    match open(source).await? {
        Opened::Store(store, _) => Ok(store
            .survivors()
            .await?
            .into_iter()
            .map(|r| Row {
                job_id: r.job_id,
                state: "survivor".into(),
                design: r.design,
                metrics: r.metrics,
            })
            .collect()),
        Opened::Seeker { url, token, tls } => {
            let reply = ControlClient::connect_with(url, token, tls)
                .await?
                .survivors()
                .await?;
            let mut rows = vec![];
            for s in reply.survivors {
                let design = seeker_model::job::design_from_proto(&s.design)
                    .map_err(ResultsError::Malformed)?;
                rows.push(Row {
                    job_id: s.job_id,
                    state: "survivor".into(),
                    design,
                    metrics: s.metrics.into_iter().collect(),
                });
            }
            rows.sort_by_key(|r| r.job_id);
            Ok(rows)
        }
    }
}

/// Every stored result, with whether it survives.
pub async fn all_results(source: &RunSource) -> Result<Vec<Row>, ResultsError> {
    let store = match open(source).await? {
        Opened::Store(store, _) => store,
        Opened::Seeker { url, token, tls } => {
            let survivors: BTreeSet<u64> =
                survivors(source).await?.iter().map(|r| r.job_id).collect();
            let results = ControlClient::connect_with(url, token, tls)
                .await?
                .results()
                .await?;
            let mut rows = vec![];
            for r in results {
                rows.push(Row {
                    job_id: r.job_id,
                    state: if survivors.contains(&r.job_id) {
                        "survivor".into()
                    } else {
                        r.state
                    },
                    design: seeker_model::job::design_from_proto(&r.design)
                        .map_err(ResultsError::Malformed)?,
                    metrics: r.metrics.into_iter().collect(),
                });
            }
            return Ok(rows);
        }
    };
    let survivors: BTreeSet<u64> = store.survivors().await?.iter().map(|r| r.job_id).collect();
    let mut rows = vec![];
    let mut after = None;
    loop {
        let page = store.results_page(after, 10_000).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.job_id);
        rows.extend(page.into_iter().map(|r| Row {
            job_id: r.job_id,
            state: if survivors.contains(&r.job_id) {
                "survivor".into()
            } else if r.state == JobState::Rejected {
                "rejected".into()
            } else {
                "done".into()
            },
            design: r.design,
            metrics: r.metrics,
        }));
    }
    Ok(rows)
}

fn columns(rows: &[Row]) -> (Vec<String>, Vec<String>) {
    let vars: BTreeSet<&String> = rows.iter().flat_map(|r| r.design.keys()).collect();
    // Design variables in the order tables show them.
    let mut vars: Vec<String> = vars.into_iter().cloned().collect();
    vars.sort_by_key(|n| {
        seeker_model::design::VARIABLES
            .iter()
            .position(|v| v.name == n)
            .unwrap_or(usize::MAX)
    });
    let metrics: BTreeSet<&String> = rows.iter().flat_map(|r| r.metrics.keys()).collect();
    (vars, metrics.into_iter().cloned().collect())
}

fn cell(v: Option<&DesignValue>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// CSV with a header: `job_id,state,<design variables>,<metrics>`; a
/// variable a candidate does not set is left empty.
pub fn to_csv(rows: &[Row]) -> String {
    let (vars, metrics) = columns(rows);
    let mut w = csv::Writer::from_writer(vec![]);
    let mut header = vec!["job_id".to_string(), "state".to_string()];
    header.extend(vars.iter().cloned());
    header.extend(metrics.iter().cloned());
    // Writing into a Vec cannot fail.
    let _ = w.write_record(&header);
    for r in rows {
        let mut rec = vec![r.job_id.to_string(), r.state.clone()];
        rec.extend(vars.iter().map(|v| cell(r.design.get(v))));
        rec.extend(
            metrics
                .iter()
                .map(|m| r.metrics.get(m).map_or(String::new(), |x| x.to_string())),
        );
        let _ = w.write_record(&rec);
    }
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

/// One JSON object per row, in an array.
pub fn to_json(rows: &[Row]) -> String {
    let list: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "job_id": r.job_id,
                "state": r.state,
                "design": r.design,
                "metrics": r.metrics,
            })
        })
        .collect();
    serde_json::Value::Array(list).to_string()
}

/// An aligned table of the design variables and the chosen metrics (all
/// metrics if `metrics` is empty).
pub fn to_table(rows: &[Row], metrics: &[String]) -> String {
    let (vars, all) = columns(rows);
    let metrics = if metrics.is_empty() {
        all
    } else {
        metrics.to_vec()
    };
    let mut table: Vec<Vec<String>> = vec![];
    let mut header = vec!["job".to_string()];
    header.extend(vars.iter().cloned());
    header.extend(metrics.iter().cloned());
    table.push(header);
    for r in rows {
        let mut row = vec![r.job_id.to_string()];
        row.extend(vars.iter().map(|v| {
            let c = cell(r.design.get(v));
            if c.is_empty() { "-".into() } else { c }
        }));
        row.extend(
            metrics
                .iter()
                .map(|m| r.metrics.get(m).map_or("-".into(), |x| format!("{x:.4}"))),
        );
        table.push(row);
    }
    // Columns line up on a terminal by display width: a byte count
    // misaligns `µ` or `Ä`, a char count wide (CJK) characters.
    let widths: Vec<usize> = (0..table[0].len())
        .map(|i| table.iter().map(|r| r[i].width()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for r in &table {
        let line: Vec<String> = r
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{}{c}", " ".repeat(w.saturating_sub(c.width()))))
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
    }
    out
}

/// Opens the viewer's source for a run: for a space, its default database described by the
/// space file; for a database, the run it holds described by the spec
/// recorded with it; for a seeker, its control service. Returns the
/// source and what it reads, for the operator.
pub async fn open_view(source: &RunSource) -> Result<(RunView, String), ResultsError> {
    match source {
        RunSource::Space(path) => {
            let space = Space::load(path).map_err(|e| ResultsError::Spec(e.to_string()))?;
            let db = seeker_model::spec::default_db(path);
            let store = open_db(&db).await?;
            Ok((RunView::Store(StoreSource::new(store, &space)), db))
        }
        RunSource::Db(db) => {
            let store = open_db(db).await?;
            let view = StoreSource::from_run(store, db).await?;
            Ok((RunView::Store(view), db.clone()))
        }
        RunSource::Seeker { url, token, tls } => {
            let client = ControlClient::connect_with(url, token.as_deref(), tls).await?;
            let view = SeekerSource::from_client(client).await?;
            Ok((
                RunView::Seeker(Box::new(view)),
                format!("the seeker at {url}"),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(job_id: u64, storage: &str, fuel: f64) -> Row {
        Row {
            job_id,
            state: "survivor".into(),
            design: Design::from([("storage".into(), DesignValue::Text(storage.into()))]),
            metrics: Metrics::from([("fuel_gal".into(), fuel)]),
        }
    }

    #[test]
    fn a_table_aligns_non_ascii_values_by_display_width() {
        // `µcap` is 5 bytes and 4 columns wide, `超级电容` 12 bytes and 8.
        let rows = [
            row(1, "µcap", 5.41),
            row(2, "nimh", 5.86),
            row(3, "超级电容", 5.5),
        ];
        let table = to_table(&rows, &[]);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines.len(), 4, "{table}");
        // Every line ends at the same column, the fuel's last digit.
        let ends: Vec<usize> = lines.iter().map(|l| l.width()).collect();
        assert!(ends.iter().all(|&w| w == ends[0]), "{ends:?}\n{table}");
        // And the storage column's right edge is the same on every row.
        let edge = |l: &str| l[..l.find(" 5.").unwrap_or(l.len())].width();
        assert_eq!(edge(lines[1]), edge(lines[2]), "{table}");
        assert_eq!(edge(lines[1]), edge(lines[3]), "{table}");
    }
}
