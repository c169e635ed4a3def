//! The Viewer: a web page and a small JSON API for exploring the surviving
//! designs interactively (the paper's "Seeker-Filter-Viewer architecture").
//!
//! The page (scatter-plot grid, linked box/lasso selections, histograms,
//! narrowing with undo/redo, table and CSV export, live updates) is compiled
//! into the binary: `assets/index.html`, `app.css`, the page's script as ES
//! modules (`main.js` and the modules it imports, one job each) and plotly.js,
//! vendored in `assets/vendor/` at a pinned version whose SHA-256 the build
//! script checks (`vendor_check.rs`), so nothing is fetched at run time.
//!
//! The data comes through the [`SurvivorSource`] trait: the run's job table
//! (`seeker_viewer::source::StoreSource`) and a running seeker over gRPC
//! (`seeker::source::SeekerSource`) implement it, and [`MemorySource`] is
//! an in-memory implementation for tests and notebooks. [`serve`] runs the server until a shutdown future
//! resolves; [`router`] gives the same routes to be merged into another server.
//!
//! # HTTP API
//!
//! Every response body is JSON unless said otherwise; every error is
//! `{"error": "message"}` with a 4xx/5xx status.
//!
//! - `GET /api/meta` — the run: `{"run": name, "status": "running"|"finished"|
//!   "stopped", "variables": [{"name", "unit", "textual", "description"}],
//!   "metrics": [{"name", "unit", "sense": "min"|"max"|null}]}`. Names carry
//!   their unit (`fuel_gal`, `top_speed_mph`).
//! - `GET /api/survivors` — `{"version": V, "variables": [names], "metrics":
//!   [names], "survivors": [{"id": u64, "design": [number|string, ...],
//!   "metrics": [number|null, ...]}]}`; `design` and `metrics` are in the order
//!   of the name lists. A metric that is not finite is `null`. `V` names
//!   exactly the set it comes with and changes with every change of it (see
//!   [`SurvivorSource::survivors`]). The response
//!   carries `ETag: "V"`; a request with `If-None-Match: "V"` or `?since=V`
//!   for the current version gets `304 Not Modified` with no body, so a page
//!   or notebook can poll cheaply. A client that accepts gzip or brotli gets
//!   the body so compressed, tagged `"V-gzip"` or `"V-br"`.
//! - `GET /api/survivors.csv` — the same survivors as CSV: a header
//!   `id,<variables>,<metrics>` and one row per survivor; a non-finite metric
//!   is an empty field.
//! - `GET /api/funnel` — how the run's jobs went: `{"status", "total",
//!   "enumeration_complete", "pending", "running", "evaluated", "errors",
//!   "rejected", "constraints": [{"constraint", "failed"}], "dominated",
//!   "front"}` (see [`Funnel`]); the page shows it with the run's progress.
//! - `GET /` — the page (`?poll=MS` sets how often it polls, default 2000);
//!   `GET /assets/NAME` — its assets: `app.css`, `plotly.min.js` and the
//!   modules listed in [`ASSETS`]. Each carries a strong `ETag` (from its
//!   SHA-256, computed once) and `Cache-Control: no-cache`, so the browser
//!   keeps it and revalidates: a request whose `If-None-Match` names the
//!   current tag gets `304 Not Modified` with no body. A client that accepts
//!   gzip or brotli gets the asset compressed, with the coding appended to
//!   its tag (`"HASH-gzip"`), since a strong tag names one exact body.
//!
//! The page keeps its state in `window.seekerViewer` (counts of survivors,
//! candidates, selections and intersection; the narrowing history; the
//! layout; `csv()`), which the browser tests query and drive.
//!
//! Unknown paths get 404, other methods than GET 405, unknown or malformed
//! query parameters 400. When a token is configured every request (page,
//! assets and API) must carry it, as `Authorization: Bearer TOKEN` or as the
//! query parameter `token=TOKEN` (the page passes the one it was opened with
//! on to its assets and API calls); otherwise the answer is 401. The token is
//! compared in constant time.

pub mod source;

use std::future::Future;
use std::io;
use std::sync::{Arc, LazyLock, RwLock};

use axum::Router;
use axum::extract::{Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::{Deserialize, Serialize};
use sha2::Digest as _;
use subtle::ConstantTimeEq;
use tokio::net::TcpListener;
use tower_http::compression::CompressionLayer;

const INDEX_HTML: &str = include_str!("assets/index.html");

/// The placeholder in `index.html` where the token query (`?token=...`) of
/// the asset URLs goes.
const TOKEN_QUERY_PLACEHOLDER: &str = "{{TOKEN_QUERY}}";

/// The placeholder in `index.html` for the import map that carries the token
/// query to the modules' imports of each other.
const IMPORT_MAP_PLACEHOLDER: &str = "{{IMPORT_MAP}}";

const JAVASCRIPT: &str = "text/javascript; charset=utf-8";

/// A file of the page, compiled into the binary.
pub struct Asset {
    /// Its name under `/assets/`.
    pub name: &'static str,
    pub content_type: &'static str,
    /// Whether it is an ES module of the page's script, which the import map
    /// lists.
    pub module: bool,
    pub body: &'static [u8],
}

macro_rules! asset {
    (module $name:literal) => {
        asset!($name, $name, JAVASCRIPT, true)
    };
    ($name:literal, $file:literal, $type:expr, $module:expr) => {
        Asset {
            name: $name,
            content_type: $type,
            module: $module,
            body: include_bytes!(concat!("assets/", $file)),
        }
    };
}

/// Every asset the page loads. `main.js` is the page's entry point; the
/// other modules are what it imports (directly or not), each owning one job.
pub static ASSETS: &[Asset] = &[
    asset!("app.css", "app.css", "text/css; charset=utf-8", false),
    asset!("plotly.min.js", "vendor/plotly.min.js", JAVASCRIPT, false),
    asset!(module "main.js"),
    asset!(module "state.js"),
    asset!(module "dom.js"),
    asset!(module "transport.js"),
    asset!(module "layout.js"),
    asset!(module "narrowing.js"),
    asset!(module "selections.js"),
    asset!(module "grid.js"),
    asset!(module "plots.js"),
    asset!(module "overlay.js"),
    asset!(module "brush.js"),
    asset!(module "table.js"),
    asset!(module "controls.js"),
    asset!(module "api.js"),
    asset!(module "modes.js"),
    asset!(module "funnel.js"),
    asset!(module "inspector.js"),
    asset!(module "predicates.js"),
    asset!(module "persist.js"),
    asset!(module "parcoords.js"),
];

/// The entity tag of each of [`ASSETS`], in the same order: the first half
/// of its SHA-256, quoted. Computed once, when the first router is built.
static ASSET_TAGS: LazyLock<Vec<String>> = LazyLock::new(|| {
    ASSETS
        .iter()
        .map(|a| {
            let digest = sha2::Sha256::digest(a.body);
            let hex: String = digest[..16].iter().map(|b| format!("{b:02x}")).collect();
            format!("\"{hex}\"")
        })
        .collect()
});

/// A failure of the data source, reported to the client as 503.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("survivor source unavailable: {0}")]
    Unavailable(String),
    #[error("survivor source inconsistent: {0}")]
    Inconsistent(String),
}

/// The state of the run that produces the survivors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    Running,
    Finished,
    Stopped,
}

/// Whether a smaller or a larger value of a criterion is better: the
/// space's (and the Filter's) own type, written `"min"` or `"max"` for the
/// page.
pub use seeker_model::space::Sense;

fn sense_name<S: serde::Serializer>(sense: &Option<Sense>, s: S) -> Result<S::Ok, S::Error> {
    match sense {
        None => s.serialize_none(),
        Some(Sense::Minimize) => s.serialize_some("min"),
        Some(Sense::Maximize) => s.serialize_some("max"),
    }
}

/// A design variable as the viewer shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariableInfo {
    /// The name with its unit, as in [`seeker_model::design::VARIABLES`].
    pub name: String,
    pub unit: String,
    /// Names a choice (e.g. `storage_type`) rather than a number.
    pub textual: bool,
    pub description: String,
}

impl From<&seeker_model::design::Variable> for VariableInfo {
    fn from(v: &seeker_model::design::Variable) -> Self {
        VariableInfo {
            name: v.name.to_string(),
            unit: v.unit.to_string(),
            textual: v.textual,
            description: v.description.to_string(),
        }
    }
}

/// A metric as the viewer shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricInfo {
    /// The name with its unit, as in [`seeker_model::metrics`].
    pub name: String,
    pub unit: String,
    /// The criterion sense, or `None` for a metric that is only shown.
    #[serde(serialize_with = "sense_name")]
    pub sense: Option<Sense>,
}

/// What the run looks at: its variables, metrics and status.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewMeta {
    pub run: String,
    pub status: RunStatus,
    pub variables: Vec<VariableInfo>,
    pub metrics: Vec<MetricInfo>,
}

/// The value of a design variable: a number or a name, the model's type.
pub use seeker_model::job::DesignValue;

/// One surviving design: its design values in the order of
/// [`ViewMeta::variables`] and its metrics in the order of
/// [`ViewMeta::metrics`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Survivor {
    pub id: u64,
    pub design: Vec<DesignValue>,
    #[serde(serialize_with = "finite_or_null")]
    pub metrics: Vec<f64>,
}

/// The survivors at one moment, with a version that changes whenever the set
/// (or any survivor in it) changes.
#[derive(Debug, Clone, PartialEq)]
pub struct SurvivorSet {
    pub version: u64,
    pub survivors: Vec<Survivor>,
}

/// How many jobs of the run went which way: the funnel from the candidates
/// to the survivors (evaluated, failed each constraint, dominated, on the
/// front), and the progress of the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Funnel {
    /// The run's state, as in [`ViewMeta::status`].
    pub status: Option<RunStatus>,
    /// Jobs in the table.
    pub total: u64,
    /// Whether every candidate is in the table (else `total` still grows).
    pub enumeration_complete: bool,
    /// Waiting to be leased.
    pub pending: u64,
    /// Held by workers now.
    pub running: u64,
    /// Evaluated: feasible or rejected by a constraint.
    pub evaluated: u64,
    /// Failed to evaluate on every attempt.
    pub errors: u64,
    /// Evaluated and rejected by at least one constraint.
    pub rejected: u64,
    /// Each constraint with how many of the rejected designs violate it (a
    /// design may violate several), in the space's order.
    pub constraints: Vec<ConstraintCount>,
    /// Feasible but dominated by another feasible design.
    pub dominated: u64,
    /// On the Pareto front: the survivors.
    pub front: u64,
    /// A guided search's progress; absent for a grid run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub search: Option<SearchView>,
    /// The spot checks (results evaluated again by another worker), as
    /// `seeker status` counts them; absent where the source does not know
    /// them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checks: Option<seeker_store::CheckSummary>,
}

/// A guided search as the page shows it: the strategy, the evaluations
/// proposed of the budget, and the front's hypervolume over time as
/// `[evaluations, hypervolume]` pairs (the scale of `seeker status`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SearchView {
    pub strategy: String,
    pub budget: u64,
    pub proposed: u64,
    pub generations: u64,
    pub hypervolume: Vec<[f64; 2]>,
}

impl From<&seeker_proto::SearchStatus> for SearchView {
    fn from(s: &seeker_proto::SearchStatus) -> Self {
        Self {
            strategy: s.strategy.clone(),
            budget: s.budget,
            proposed: s.proposed,
            generations: s.generations,
            hypervolume: s
                .hypervolume
                .iter()
                .map(|p| [p.evaluations as f64, p.hypervolume])
                .collect(),
        }
    }
}

/// One constraint of the space and the rejected designs that violate it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstraintCount {
    /// As the space states it: `grade60.can_move == 1`.
    pub constraint: String,
    /// Rejected designs that violate it (counted at most every 10 s).
    pub failed: u64,
}

/// Where the viewer reads the survivors from. The coordinator's store
/// implements it; [`MemorySource`] is the in-memory implementation.
pub trait SurvivorSource: Send + Sync + 'static {
    /// Describes the run: design variables, metrics and status.
    fn meta(&self) -> impl Future<Output = Result<ViewMeta, ViewerError>> + Send;

    /// The current survivors and the version of exactly that set: two
    /// reads under one version must hold the same survivors, or a client
    /// that polls with the version it has would keep an old set for good.
    fn survivors(&self) -> impl Future<Output = Result<SurvivorSet, ViewerError>> + Send;

    /// The current version alone, so that polling for changes is cheap. The
    /// default reads the whole set; a store should override it.
    fn version(&self) -> impl Future<Output = Result<u64, ViewerError>> + Send {
        async { Ok(self.survivors().await?.version) }
    }

    /// The run's funnel. The default knows only the survivors: every one is
    /// evaluated and on the front.
    fn funnel(&self) -> impl Future<Output = Result<Funnel, ViewerError>> + Send {
        async {
            let n = self.survivors().await?.survivors.len() as u64;
            Ok(Funnel {
                total: n,
                evaluated: n,
                front: n,
                ..Funnel::default()
            })
        }
    }
}

impl<T: SurvivorSource> SurvivorSource for Arc<T> {
    fn meta(&self) -> impl Future<Output = Result<ViewMeta, ViewerError>> + Send {
        (**self).meta()
    }
    fn survivors(&self) -> impl Future<Output = Result<SurvivorSet, ViewerError>> + Send {
        (**self).survivors()
    }
    fn version(&self) -> impl Future<Output = Result<u64, ViewerError>> + Send {
        (**self).version()
    }
    fn funnel(&self) -> impl Future<Output = Result<Funnel, ViewerError>> + Send {
        (**self).funnel()
    }
}

#[derive(Debug)]
struct MemoryInner {
    meta: ViewMeta,
    version: u64,
    /// In insertion order; ids are unique.
    survivors: Vec<Survivor>,
    /// Set by `set_funnel`; otherwise the trait's default answers.
    funnel: Option<Funnel>,
}

/// An in-memory survivor source that can be changed while it is served:
/// clones share the same data, so a test keeps one clone and serves another.
#[derive(Debug, Clone)]
pub struct MemorySource {
    inner: Arc<RwLock<MemoryInner>>,
}

impl MemorySource {
    /// A source with no survivors, at version 0.
    pub fn new(meta: ViewMeta) -> Self {
        MemorySource {
            inner: Arc::new(RwLock::new(MemoryInner {
                meta,
                version: 0,
                survivors: Vec::new(),
                funnel: None,
            })),
        }
    }

    fn write<R>(&self, f: impl FnOnce(&mut MemoryInner) -> R) -> R {
        // A panic while holding the lock cannot leave the data half-changed
        // (every change is a single push, retain or assignment), so a
        // poisoned lock is safe to keep using.
        let mut guard = self.inner.write().unwrap_or_else(|e| e.into_inner());
        f(&mut guard)
    }

    fn read<R>(&self, f: impl FnOnce(&MemoryInner) -> R) -> R {
        let guard = self.inner.read().unwrap_or_else(|e| e.into_inner());
        f(&guard)
    }

    /// Adds a survivor, or replaces the one with the same id. Fails when its
    /// design or metrics do not match the meta's lists in length.
    pub fn insert(&self, survivor: Survivor) -> Result<(), ViewerError> {
        self.write(|m| {
            check_shape(&m.meta, &survivor)?;
            match m.survivors.iter_mut().find(|s| s.id == survivor.id) {
                Some(old) => *old = survivor,
                None => m.survivors.push(survivor),
            }
            m.version += 1;
            Ok(())
        })
    }

    /// Removes the survivor with this id; true when there was one.
    pub fn evict(&self, id: u64) -> bool {
        self.write(|m| {
            let before = m.survivors.len();
            m.survivors.retain(|s| s.id != id);
            let removed = m.survivors.len() != before;
            if removed {
                m.version += 1;
            }
            removed
        })
    }

    /// Replaces every survivor at once.
    pub fn replace_all(&self, survivors: Vec<Survivor>) -> Result<(), ViewerError> {
        self.write(|m| {
            let mut seen = std::collections::HashSet::new();
            for s in &survivors {
                check_shape(&m.meta, s)?;
                if !seen.insert(s.id) {
                    return Err(ViewerError::Inconsistent(format!(
                        "survivor id {} appears twice",
                        s.id
                    )));
                }
            }
            m.survivors = survivors;
            m.version += 1;
            Ok(())
        })
    }

    /// Sets the run status.
    pub fn set_status(&self, status: RunStatus) {
        self.write(|m| m.meta.status = status);
    }

    /// Sets the funnel the source reports (its `status` is the meta's).
    pub fn set_funnel(&self, funnel: Funnel) {
        self.write(|m| m.funnel = Some(funnel));
    }

    /// The current version.
    pub fn current_version(&self) -> u64 {
        self.read(|m| m.version)
    }

    /// The number of survivors held.
    pub fn len(&self) -> usize {
        self.read(|m| m.survivors.len())
    }

    /// Whether no survivor is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn check_shape(meta: &ViewMeta, s: &Survivor) -> Result<(), ViewerError> {
    if s.design.len() != meta.variables.len() || s.metrics.len() != meta.metrics.len() {
        return Err(ViewerError::Inconsistent(format!(
            "survivor {} has {} design values and {} metrics, the run has {} variables and {} metrics",
            s.id,
            s.design.len(),
            s.metrics.len(),
            meta.variables.len(),
            meta.metrics.len()
        )));
    }
    Ok(())
}

impl SurvivorSource for MemorySource {
    fn meta(&self) -> impl Future<Output = Result<ViewMeta, ViewerError>> + Send {
        let meta = self.read(|m| m.meta.clone());
        async move { Ok(meta) }
    }

    fn survivors(&self) -> impl Future<Output = Result<SurvivorSet, ViewerError>> + Send {
        let set = self.read(|m| SurvivorSet {
            version: m.version,
            survivors: m.survivors.clone(),
        });
        async move { Ok(set) }
    }

    fn version(&self) -> impl Future<Output = Result<u64, ViewerError>> + Send {
        let v = self.current_version();
        async move { Ok(v) }
    }

    fn funnel(&self) -> impl Future<Output = Result<Funnel, ViewerError>> + Send {
        let (set, status, n) = self.read(|m| (m.funnel.clone(), m.meta.status, m.survivors.len()));
        let n = n as u64;
        let funnel = set.unwrap_or(Funnel {
            total: n,
            evaluated: n,
            front: n,
            ..Funnel::default()
        });
        async move {
            Ok(Funnel {
                status: Some(status),
                ..funnel
            })
        }
    }
}

fn finite_or_null<S: serde::Serializer>(values: &[f64], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(values.len()))?;
    for v in values {
        if v.is_finite() {
            seq.serialize_element(v)?;
        } else {
            seq.serialize_element(&None::<f64>)?;
        }
    }
    seq.end()
}

struct App<S> {
    source: S,
    token: Option<String>,
}

/// The viewer's routes (page, assets, API) over a source, with the token
/// check when a token is given. `serve` runs exactly this router.
pub fn router<S: SurvivorSource>(source: S, token: Option<String>) -> Router {
    let app = Arc::new(App { source, token });
    let mut routes = Router::new()
        .route("/", get(index::<S>))
        .route("/index.html", get(index::<S>));
    for (asset, tag) in ASSETS.iter().zip(ASSET_TAGS.iter()) {
        let serve = move |headers: HeaderMap| async move { asset_response(asset, tag, &headers) };
        // The coding's tag is set outside the compression, where the
        // response's `Content-Encoding` is known.
        let method = get(serve)
            .layer(CompressionLayer::new())
            .layer(middleware::from_fn(tag_coding));
        routes = routes.route(&format!("/assets/{}", asset.name), method);
    }
    routes
        .route("/api/meta", get(api_meta::<S>))
        // The survivors are the one big answer (23.5 MB of JSON for 20,000,
        // 9.2 MB gzipped), compressed as the assets are, with the coding in
        // the tag.
        .route(
            "/api/survivors",
            get(api_survivors::<S>)
                .layer(CompressionLayer::new())
                .layer(middleware::from_fn(tag_coding)),
        )
        .route(
            "/api/survivors.csv",
            get(api_survivors_csv::<S>).layer(CompressionLayer::new()),
        )
        .route("/api/funnel", get(api_funnel::<S>))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(middleware::from_fn_with_state(
            app.clone(),
            require_token::<S>,
        ))
        .with_state(app)
}

/// Serves the viewer on `listener` from `source` until `shutdown` resolves
/// (in-flight requests are then finished). With `token` set, every request
/// must carry it (see the module docs).
///
/// ```no_run
/// use seeker_viewer::{MemorySource, RunStatus, ViewMeta, serve};
///
/// # async fn run() -> std::io::Result<()> {
/// let source = MemorySource::new(ViewMeta {
///     run: "fmtv".into(),
///     status: RunStatus::Running,
///     variables: Vec::new(),
///     metrics: Vec::new(),
/// });
/// let listener = tokio::net::TcpListener::bind("127.0.0.1:8080").await?;
/// let shutdown = async {
///     let _ = tokio::signal::ctrl_c().await;
/// };
/// serve(listener, source, Some("secret".into()), shutdown).await
/// # }
/// ```
pub async fn serve<S, F>(
    listener: TcpListener,
    source: S,
    token: Option<String>,
    shutdown: F,
) -> io::Result<()>
where
    S: SurvivorSource,
    F: Future<Output = ()> + Send + 'static,
{
    axum::serve(listener, router(source, token))
        .with_graceful_shutdown(shutdown)
        .await
}

fn json_error(status: StatusCode, message: impl Into<String>) -> Response {
    let body = serde_json::json!({ "error": message.into() });
    (
        status,
        [(header::CACHE_CONTROL, HeaderValue::from_static("no-store"))],
        axum::Json(body),
    )
        .into_response()
}

fn source_error(e: ViewerError) -> Response {
    json_error(StatusCode::SERVICE_UNAVAILABLE, e.to_string())
}

async fn not_found(req: Request) -> Response {
    json_error(
        StatusCode::NOT_FOUND,
        format!("no such path: {}", req.uri().path()),
    )
}

async fn method_not_allowed(req: Request) -> Response {
    json_error(
        StatusCode::METHOD_NOT_ALLOWED,
        format!("method {} is not allowed here, use GET", req.method()),
    )
}

/// The token a request carries, from `Authorization: Bearer` or `?token=`.
fn presented_token(req: &Request) -> Option<String> {
    if let Some(v) = req.headers().get(header::AUTHORIZATION) {
        let v = v.to_str().ok()?;
        return v.strip_prefix("Bearer ").map(|t| t.trim().to_string());
    }
    let pairs = Query::<Vec<(String, String)>>::try_from_uri(req.uri())
        .ok()?
        .0;
    pairs
        .into_iter()
        .find(|(k, _)| k == "token")
        .map(|(_, v)| v)
}

async fn require_token<S: SurvivorSource>(
    State(app): State<Arc<App<S>>>,
    req: Request,
    next: Next,
) -> Response {
    check_token(app.token.as_deref(), req, next).await
}

/// Passes `req` on when `expected` is `None` or the request carries it
/// (`Authorization: Bearer` or `?token=`, compared in constant time), and
/// answers 401 otherwise: the check of the viewer's routes, and of any
/// route served beside them (the seeker's `/metrics`).
pub async fn check_token(expected: Option<&str>, req: Request, next: Next) -> Response {
    let Some(expected) = expected else {
        return next.run(req).await;
    };
    let ok = presented_token(&req)
        .map(|t| bool::from(t.as_bytes().ct_eq(expected.as_bytes())))
        .unwrap_or(false);
    if ok {
        next.run(req).await
    } else {
        let mut resp = json_error(
            StatusCode::UNAUTHORIZED,
            "a valid token is required: send Authorization: Bearer TOKEN or add ?token=TOKEN",
        );
        resp.headers_mut()
            .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        resp
    }
}

/// Query parameters of the assets, `/api/meta` and the CSV: only the token.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PageQuery {
    #[allow(dead_code)]
    token: Option<String>,
}

/// Query parameters of the page itself: the token and the polling period
/// in milliseconds, which the page's script reads.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct IndexQuery {
    #[allow(dead_code)]
    token: Option<String>,
    #[allow(dead_code)]
    poll: Option<u64>,
}

/// Query parameters of `/api/survivors`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SurvivorsQuery {
    since: Option<u64>,
    #[allow(dead_code)]
    token: Option<String>,
}

/// Parses the query into `T`, or answers 400 naming what was wrong.
fn parse_query<T: serde::de::DeserializeOwned>(uri: &axum::http::Uri) -> Result<T, Response> {
    Query::<T>::try_from_uri(uri).map(|q| q.0).map_err(|e| {
        json_error(
            StatusCode::BAD_REQUEST,
            format!("bad query: {}", e.body_text()),
        )
    })
}

/// Every byte outside the URL-unreserved set (RFC 3986, section 2.3).
const NOT_UNRESERVED: &percent_encoding::AsciiSet = &percent_encoding::NON_ALPHANUMERIC
    .remove(b'-')
    .remove(b'_')
    .remove(b'.')
    .remove(b'~');

/// Percent-encodes every byte outside the URL-unreserved set.
fn percent_encode(s: &str) -> String {
    percent_encoding::utf8_percent_encode(s, NOT_UNRESERVED).to_string()
}

async fn index<S: SurvivorSource>(State(app): State<Arc<App<S>>>, req: Request) -> Response {
    if let Err(resp) = parse_query::<IndexQuery>(req.uri()) {
        return resp;
    }
    // The asset URLs carry the token so that the browser's plain script and
    // stylesheet requests pass the check; the token here has just been
    // checked equal to the configured one.
    let token_query = match &app.token {
        Some(t) => format!("?token={}", percent_encode(t)),
        None => String::new(),
    };
    let html = INDEX_HTML
        .replace(IMPORT_MAP_PLACEHOLDER, &import_map(&token_query))
        .replace(TOKEN_QUERY_PLACEHOLDER, &token_query);
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        html,
    )
        .into_response()
}

/// The page's import map: each module's plain URL mapped to the same URL
/// with the token query, so that the modules' imports of each other pass the
/// token check as the page's own script and stylesheet requests do. Without
/// a token the map is empty.
fn import_map(token_query: &str) -> String {
    let imports: serde_json::Map<String, serde_json::Value> = if token_query.is_empty() {
        serde_json::Map::new()
    } else {
        ASSETS
            .iter()
            .filter(|a| a.module)
            .map(|a| {
                let url = format!("./assets/{}", a.name);
                let mapped = format!("{url}{token_query}");
                (url, serde_json::Value::String(mapped))
            })
            .collect()
    };
    serde_json::json!({ "imports": imports }).to_string()
}

/// The tag in `If-None-Match` that names this asset's current body, compressed
/// or not, if there is one: `tag` itself, or it with a coding appended.
fn matching_tag(headers: &HeaderMap, tag: &str) -> Option<String> {
    let list = headers.get(header::IF_NONE_MATCH)?.to_str().ok()?;
    let hash = tag.trim_matches('"');
    for item in list.split(',') {
        let item = item.trim();
        if item == "*" {
            return Some(tag.to_string());
        }
        // If-None-Match compares weakly (RFC 9110, 13.1.2).
        let opaque = item.strip_prefix("W/").unwrap_or(item);
        let Some(inner) = opaque.strip_prefix('"').and_then(|t| t.strip_suffix('"')) else {
            continue;
        };
        let coded = inner
            .strip_prefix(hash)
            .and_then(|rest| rest.strip_prefix('-'))
            .is_some_and(|c| !c.is_empty() && c.bytes().all(|b| b.is_ascii_alphanumeric()));
        if inner == hash || coded {
            return Some(opaque.to_string());
        }
    }
    None
}

/// An asset, or `304 Not Modified` when the client already has its current
/// body. `no-cache` lets the browser keep it but ask each time, so a changed
/// asset is picked up by the next load.
fn asset_response(asset: &'static Asset, tag: &'static str, headers: &HeaderMap) -> Response {
    let cache = [
        (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
        (header::VARY, HeaderValue::from_static("accept-encoding")),
    ];
    if let Some(have) = matching_tag(headers, tag) {
        let mut resp = (StatusCode::NOT_MODIFIED, cache).into_response();
        if let Ok(v) = HeaderValue::from_str(&have) {
            resp.headers_mut().insert(header::ETAG, v);
        }
        return resp;
    }
    let mut resp = (cache, asset.body).into_response();
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(asset.content_type),
    );
    h.insert(header::ETAG, HeaderValue::from_static(tag));
    resp
}

/// Gives a compressed asset its own entity tag, the plain one with the
/// coding appended (`"HASH-gzip"`): a strong tag names one exact body, and
/// the compressed body is another.
async fn tag_coding(req: Request, next: Next) -> Response {
    let mut resp = next.run(req).await;
    let headers = resp.headers();
    let coded = match (
        headers
            .get(header::CONTENT_ENCODING)
            .and_then(|v| v.to_str().ok()),
        headers.get(header::ETAG).and_then(|v| v.to_str().ok()),
    ) {
        (Some(coding), Some(tag)) => tag
            .strip_suffix('"')
            .map(|inner| format!("{inner}-{coding}\"")),
        _ => None,
    };
    if let Some(v) = coded.and_then(|t| HeaderValue::from_str(&t).ok()) {
        resp.headers_mut().insert(header::ETAG, v);
    }
    resp
}

async fn api_meta<S: SurvivorSource>(State(app): State<Arc<App<S>>>, req: Request) -> Response {
    if let Err(resp) = parse_query::<PageQuery>(req.uri()) {
        return resp;
    }
    match app.source.meta().await {
        Ok(meta) => ([(header::CACHE_CONTROL, "no-store")], axum::Json(meta)).into_response(),
        Err(e) => source_error(e),
    }
}

async fn api_funnel<S: SurvivorSource>(State(app): State<Arc<App<S>>>, req: Request) -> Response {
    if let Err(resp) = parse_query::<PageQuery>(req.uri()) {
        return resp;
    }
    match app.source.funnel().await {
        Ok(f) => ([(header::CACHE_CONTROL, "no-store")], axum::Json(f)).into_response(),
        Err(e) => source_error(e),
    }
}

fn etag(version: u64) -> String {
    format!("\"{version}\"")
}

/// Whether the client already has `version`: `?since=V`, or an
/// `If-None-Match` naming its tag, plain or with a coding (`"V-gzip"`),
/// matched as the assets' tags are.
fn client_has(query: &SurvivorsQuery, headers: &HeaderMap, version: u64) -> bool {
    match query.since {
        Some(since) => since == version,
        None => matching_tag(headers, &etag(version)).is_some(),
    }
}

fn not_modified(version: u64) -> Response {
    let mut resp = StatusCode::NOT_MODIFIED.into_response();
    if let Ok(v) = HeaderValue::from_str(&etag(version)) {
        resp.headers_mut().insert(header::ETAG, v);
    }
    resp
}

/// Reads meta and survivors consistently: every survivor must match the
/// meta's variable and metric lists.
async fn read_all<S: SurvivorSource>(source: &S) -> Result<(ViewMeta, SurvivorSet), ViewerError> {
    let meta = source.meta().await?;
    let set = source.survivors().await?;
    for s in &set.survivors {
        check_shape(&meta, s)?;
    }
    Ok((meta, set))
}

#[derive(Serialize)]
struct SurvivorsBody<'a> {
    version: u64,
    variables: Vec<&'a str>,
    metrics: Vec<&'a str>,
    survivors: &'a [Survivor],
}

async fn api_survivors<S: SurvivorSource>(
    State(app): State<Arc<App<S>>>,
    req: Request,
) -> Response {
    let query = match parse_query::<SurvivorsQuery>(req.uri()) {
        Ok(q) => q,
        Err(resp) => return resp,
    };
    if query.since.is_some() || req.headers().contains_key(header::IF_NONE_MATCH) {
        match app.source.version().await {
            Ok(v) if client_has(&query, req.headers(), v) => return not_modified(v),
            Ok(_) => {}
            Err(e) => return source_error(e),
        }
    }
    let (meta, set) = match read_all(&app.source).await {
        Ok(x) => x,
        Err(e) => return source_error(e),
    };
    let body = SurvivorsBody {
        version: set.version,
        variables: meta.variables.iter().map(|v| v.name.as_str()).collect(),
        metrics: meta.metrics.iter().map(|m| m.name.as_str()).collect(),
        survivors: &set.survivors,
    };
    let mut resp = (
        [
            (header::CACHE_CONTROL, "no-cache"),
            (header::VARY, "accept-encoding"),
        ],
        axum::Json(body),
    )
        .into_response();
    if let Ok(v) = HeaderValue::from_str(&etag(set.version)) {
        resp.headers_mut().insert(header::ETAG, v);
    }
    resp
}

/// The survivors as CSV: header `id,<variables>,<metrics>`, one row each.
pub fn survivors_csv(meta: &ViewMeta, set: &SurvivorSet) -> Result<String, ViewerError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let header: Vec<&str> = std::iter::once("id")
        .chain(meta.variables.iter().map(|v| v.name.as_str()))
        .chain(meta.metrics.iter().map(|m| m.name.as_str()))
        .collect();
    let fail = |e: csv::Error| ViewerError::Inconsistent(format!("csv: {e}"));
    w.write_record(&header).map_err(fail)?;
    for s in &set.survivors {
        check_shape(meta, s)?;
        let row: Vec<String> = std::iter::once(s.id.to_string())
            .chain(s.design.iter().map(|d| d.to_string()))
            .chain(s.metrics.iter().map(|m| {
                if m.is_finite() {
                    m.to_string()
                } else {
                    String::new()
                }
            }))
            .collect();
        w.write_record(&row).map_err(fail)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ViewerError::Inconsistent(format!("csv: {e}")))?;
    String::from_utf8(bytes).map_err(|e| ViewerError::Inconsistent(format!("csv: {e}")))
}

async fn api_survivors_csv<S: SurvivorSource>(
    State(app): State<Arc<App<S>>>,
    req: Request,
) -> Response {
    if let Err(resp) = parse_query::<PageQuery>(req.uri()) {
        return resp;
    }
    let csv = match read_all(&app.source).await {
        Ok((meta, set)) => survivors_csv(&meta, &set),
        Err(e) => Err(e),
    };
    match csv {
        Ok(text) => (
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8"),
                (
                    header::CONTENT_DISPOSITION,
                    "attachment; filename=\"survivors.csv\"",
                ),
                (header::CACHE_CONTROL, "no-store"),
            ],
            text,
        )
            .into_response(),
        Err(e) => source_error(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_module_in_the_assets_folder_is_served() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/assets");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .expect("assets folder")
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.ends_with(".js"))
            .collect();
        on_disk.sort();
        let mut served: Vec<String> = ASSETS
            .iter()
            .filter(|a| a.module)
            .map(|a| a.name.to_string())
            .collect();
        served.sort();
        assert_eq!(on_disk, served);
    }

    #[test]
    fn if_none_match_names_the_plain_or_a_coded_tag() {
        let tag = "\"0123abcd\"";
        let with = |v: &str| {
            let mut h = HeaderMap::new();
            h.insert(
                header::IF_NONE_MATCH,
                HeaderValue::from_str(v).expect("header"),
            );
            matching_tag(&h, tag)
        };
        assert_eq!(matching_tag(&HeaderMap::new(), tag), None);
        assert_eq!(with("\"0123abcd\"").as_deref(), Some("\"0123abcd\""));
        assert_eq!(
            with("\"x\", W/\"0123abcd-gzip\"").as_deref(),
            Some("\"0123abcd-gzip\"")
        );
        assert_eq!(with("*").as_deref(), Some(tag));
        assert_eq!(with("\"0123abcd-\""), None);
        assert_eq!(with("\"0123abcde\""), None);
        assert_eq!(with("\"0123abc\""), None);
        assert_eq!(with("0123abcd"), None);
    }

    #[test]
    fn the_import_map_carries_the_token_to_every_module() {
        assert_eq!(import_map(""), r#"{"imports":{}}"#);
        let map: serde_json::Value =
            serde_json::from_str(&import_map("?token=a%20b")).expect("json");
        let imports = map["imports"].as_object().expect("imports");
        assert_eq!(imports.len(), ASSETS.iter().filter(|a| a.module).count());
        assert_eq!(
            imports["./assets/state.js"],
            "./assets/state.js?token=a%20b"
        );
    }

    #[test]
    fn csv_quotes_names_and_leaves_non_finite_metrics_empty() {
        let meta = ViewMeta {
            run: "r".into(),
            status: RunStatus::Finished,
            variables: vec![VariableInfo {
                name: "storage_type".into(),
                unit: String::new(),
                textual: true,
                description: String::new(),
            }],
            metrics: vec![MetricInfo {
                name: "fuel_gal".into(),
                unit: "gal".into(),
                sense: Some(Sense::Minimize),
            }],
        };
        let set = SurvivorSet {
            version: 1,
            survivors: vec![
                Survivor {
                    id: 7,
                    design: vec![DesignValue::Text("caps, \"big\"".into())],
                    metrics: vec![12.5],
                },
                Survivor {
                    id: 8,
                    design: vec![DesignValue::Text("nimh".into())],
                    metrics: vec![f64::NAN],
                },
            ],
        };
        let csv = survivors_csv(&meta, &set).expect("csv");
        assert_eq!(
            csv,
            "id,storage_type,fuel_gal\n7,\"caps, \"\"big\"\"\",12.5\n8,nimh,\n"
        );
    }

    #[test]
    fn percent_encoding_keeps_unreserved_only() {
        assert_eq!(percent_encode("a-b_c.d~9"), "a-b_c.d~9");
        assert_eq!(percent_encode("a b&c\"<"), "a%20b%26c%22%3C");
    }
}
