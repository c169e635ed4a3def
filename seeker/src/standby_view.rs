//! A standby's viewer: while a `seeker start --standby --http ADDR` waits
//! for the run's owner to go, it serves the viewer on ADDR all the same,
//! read from the run's database (the survivors the owner has persisted,
//! the funnel of the job table), so that a browser pointed at either seeker
//! sees the run. It writes nothing: the viewer only reads, through a
//! store of its own, so that on SQLite it goes on reading while the
//! standby's one connection waits out a write lock that a stalled owner
//! holds. Its page and
//! `/api/meta` say it is a standby and where the owner serves (the run's
//! name carries the mark, which the page shows as its title), and
//! `/api/role` answers `{"role": "standby", "owner": ADDR}`. When the
//! standby takes the run over it stops this viewer and serves the owner's
//! on the very same socket, whose `/api/role` then answers `owner`.

use std::sync::{Arc, RwLock};

use axum::Router;
use axum::routing::get;

use seeker_viewer::{Funnel, SurvivorSet, SurvivorSource, ViewMeta, ViewerError};

/// Where the owner serves, kept current by the waiting standby.
pub type OwnerAddress = Arc<RwLock<String>>;

/// The run's name as a standby's viewer shows it.
pub fn standby_label(run: &str, owner: &str) -> String {
    format!("{run} (standby, read-only from the database; the run's owner serves {owner})")
}

/// A survivor source read by a standby: `inner`, with the standby's mark
/// on the run's name.
pub struct StandbySource<S> {
    inner: S,
    owner: OwnerAddress,
}

impl<S> StandbySource<S> {
    /// `inner` marked as read by the standby of the owner at `owner`.
    pub fn new(inner: S, owner: OwnerAddress) -> Self {
        Self { inner, owner }
    }

    fn owner(&self) -> String {
        self.owner.read().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

impl<S: SurvivorSource> SurvivorSource for StandbySource<S> {
    async fn meta(&self) -> Result<ViewMeta, ViewerError> {
        let mut meta = self.inner.meta().await?;
        meta.run = standby_label(&meta.run, &self.owner());
        Ok(meta)
    }

    async fn survivors(&self) -> Result<SurvivorSet, ViewerError> {
        self.inner.survivors().await
    }

    async fn version(&self) -> Result<u64, ViewerError> {
        self.inner.version().await
    }

    async fn funnel(&self) -> Result<Funnel, ViewerError> {
        self.inner.funnel().await
    }
}

/// `/api/role` of a standby's viewer (`owner` the owner's address) or, with
/// `None`, of the owner's. It tells no more than the standby's gRPC
/// refusal does, which needs no token either.
pub fn role_route(owner: Option<OwnerAddress>) -> Router {
    Router::new().route(
        "/api/role",
        get(move || {
            let body = match &owner {
                Some(o) => serde_json::json!({
                    "role": "standby",
                    "owner": o.read().unwrap_or_else(|e| e.into_inner()).clone(),
                }),
                None => serde_json::json!({ "role": "owner" }),
            };
            async move { axum::Json(body) }
        }),
    )
}
