//! The run's ownership: claiming it (at once, or as a standby serving
//! NOT_SERVING until the owner's lease lapses) and renewing it while the
//! run goes on.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;

use seeker_coordinator::CoordinatorConfig;
use seeker_store::{Acquired, AnyStore, Fence, OwnerClaim, Ownership};

use super::progress::announce;
use super::{Ports, RunError, StartConfig};

/// How many renewals the owner makes per lease: a renewal every 2.5 s of a
/// 10 s lease, so that three can fail in a row before the lease lapses.
const RENEWALS_PER_LEASE: u32 = 4;

/// How long the standby server may take to close its connections when the
/// standby takes over; past it they are dropped.
const STANDBY_CLOSE: Duration = Duration::from_secs(2);

/// How a start came out of claiming its run.
pub(super) enum Claim {
    /// It owns the run under `fence`; a standby also hands over the socket
    /// it has been serving, so that the port never closes, and its viewer's.
    Owner {
        fence: Fence,
        listener: Option<TcpListener>,
        viewer: Option<TcpListener>,
    },
    /// It was stopped while it waited as a standby.
    Stopped,
}

/// Milliseconds of a duration, for the store's times.
fn ms(d: Duration) -> i64 {
    i64::try_from(d.as_millis()).unwrap_or(i64::MAX)
}

/// A standby's server while it waits: the socket it keeps, and how to stop
/// the server that answers on it.
struct Standby {
    socket: std::net::TcpListener,
    refusal: seeker_coordinator::standby::Refusal,
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<Result<(), seeker_coordinator::ServeError>>,
    /// Where the owner serves, for the viewer's mark.
    owner: crate::standby_view::OwnerAddress,
    /// With `--http`, the viewer's socket and the task serving the
    /// standby's viewer on a copy of it (`standby_view.rs`).
    viewer: Option<(
        std::net::TcpListener,
        tokio::task::JoinHandle<std::io::Result<()>>,
    )>,
}

/// What a standby serves: its gRPC options, and what its viewer reads (the
/// run's database and space, and the token the viewer asks for).
pub(super) struct StandbyView<'a> {
    pub(super) options: &'a seeker_coordinator::ServeOptions,
    pub(super) db: &'a str,
    pub(super) space: &'a seeker_model::space::Space,
    pub(super) token: Option<String>,
}

impl Standby {
    /// Binds `cfg.listen` and serves the standby's answers on it. The
    /// socket is kept beside the server's copy, so that the coordinator
    /// serves on the very same one after the takeover: no moment in which
    /// the port is closed or could be taken by another process.
    async fn start(
        cfg: &StartConfig,
        owner_address: &str,
        view: &StandbyView<'_>,
        ports: &mut Ports,
    ) -> Result<Self, RunError> {
        let listen_error = |error| RunError::Listen {
            flag: "--listen",
            addr: cfg.listen,
            error,
        };
        let socket = match ports.grpc.take() {
            Some(bound) => bound,
            None => super::bind("--listen", cfg.listen).await?,
        }
        .into_std()
        .map_err(listen_error)?;
        let serving = TcpListener::from_std(socket.try_clone().map_err(listen_error)?)
            .map_err(listen_error)?;
        let refusal = Arc::new(std::sync::RwLock::new(
            seeker_coordinator::standby::refusal_text(owner_address),
        ));
        let (stop, mut stop_rx) = tokio::sync::watch::channel(false);
        let owner = Arc::new(std::sync::RwLock::new(owner_address.to_string()));
        let viewer = match cfg.http {
            Some(http) => {
                let bound = match ports.http.take() {
                    Some(bound) => bound,
                    None => super::bind("--http", http).await?,
                };
                Some(Self::serve_viewer(http, bound, view, &owner, &stop).await?)
            }
            None => None,
        };
        let task = tokio::spawn(seeker_coordinator::standby::serve_standby(
            serving,
            view.options.clone(),
            CoordinatorConfig::default().idle_timeout,
            Arc::clone(&refusal),
            async move {
                let _ = stop_rx.wait_for(|s| *s).await;
            },
        ));
        Ok(Self {
            socket,
            refusal,
            stop,
            task,
            owner,
            viewer,
        })
    }

    /// Serves the standby's viewer on `http`, read from the database and
    /// marked as a standby's, until `stop`; the socket is kept for the
    /// owner's viewer, as the gRPC one is.
    async fn serve_viewer(
        http: SocketAddr,
        bound: TcpListener,
        view: &StandbyView<'_>,
        owner: &crate::standby_view::OwnerAddress,
        stop: &tokio::sync::watch::Sender<bool>,
    ) -> Result<
        (
            std::net::TcpListener,
            tokio::task::JoinHandle<std::io::Result<()>>,
        ),
        RunError,
    > {
        let http_error = |error| RunError::Listen {
            flag: "--http",
            addr: http,
            error,
        };
        let socket = bound.into_std().map_err(http_error)?;
        let serving =
            TcpListener::from_std(socket.try_clone().map_err(http_error)?).map_err(http_error)?;
        // A store of its own: the standby's single SQLite connection may be
        // waiting out the busy timeout on a locked database (an owner
        // stalled inside a write), while WAL readers on another connection
        // are not held up.
        let store = AnyStore::open_existing(view.db).await?;
        let source = crate::standby_view::StandbySource::new(
            seeker_viewer::source::StoreSource::new(store, view.space),
            Arc::clone(owner),
        );
        let app = seeker_viewer::router(source, view.token.clone())
            .merge(crate::standby_view::role_route(Some(Arc::clone(owner))));
        let mut viewer_stop = stop.subscribe();
        let task = tokio::spawn(async move {
            axum::serve(serving, app)
                .with_graceful_shutdown(async move {
                    let _ = viewer_stop.wait_for(|s| *s).await;
                })
                .await
        });
        Ok((socket, task))
    }

    /// Stops the standby's servers and returns the sockets for the
    /// coordinator's and the owner's viewer.
    async fn hand_over(
        self,
        addr: SocketAddr,
    ) -> Result<(TcpListener, Option<TcpListener>), RunError> {
        let _ = self.stop.send(true);
        let mut task = self.task;
        if tokio::time::timeout(STANDBY_CLOSE, &mut task)
            .await
            .is_err()
        {
            task.abort();
        }
        let viewer = match self.viewer {
            Some((socket, mut task)) => {
                // A page polling the viewer holds no request for long; one
                // that is still open past the wait is dropped, and the page
                // asks again of the owner's viewer on the same socket.
                if tokio::time::timeout(STANDBY_CLOSE, &mut task)
                    .await
                    .is_err()
                {
                    task.abort();
                }
                let at = socket.local_addr().unwrap_or(addr);
                Some(
                    socket
                        .set_nonblocking(true)
                        .and_then(|()| TcpListener::from_std(socket))
                        .map_err(|error| RunError::Listen {
                            flag: "--http",
                            addr: at,
                            error,
                        })?,
                )
            }
            None => None,
        };
        let grpc = self
            .socket
            .set_nonblocking(true)
            .and_then(|()| TcpListener::from_std(self.socket))
            .map_err(|error| RunError::Listen {
                flag: "--listen",
                addr,
                error,
            })?;
        Ok((grpc, viewer))
    }
}

/// Takes the run's ownership for `claim`: at once if the run is free, its
/// owner's lease has lapsed or its owner is a process of this machine that
/// has died; else refuses, naming the owner, or as a standby serves
/// NOT_SERVING and tries again every tenth of the lease until the run is
/// free or `shutdown` completes.
pub(super) async fn claim_run(
    cfg: &StartConfig,
    store: &AnyStore,
    claim: &OwnerClaim,
    db: &str,
    view: &StandbyView<'_>,
    ports: &mut Ports,
    shutdown: &mut (impl std::future::Future<Output = ()> + Unpin),
) -> Result<Claim, RunError> {
    let lease_ms = ms(cfg.owner_lease);
    let poll = (cfg.owner_lease / 10).clamp(Duration::from_millis(100), Duration::from_secs(1));
    let mut standby: Option<Standby> = None;
    let mut waited_for: Option<seeker_store::Owner> = None;
    let mut said_locked = false;
    let fence = loop {
        let now = seeker_coordinator::now_ms();
        // A waiting standby reads the owner row, which takes no write lock,
        // and tries to take the run (a write) only once the lease it waits
        // for has lapsed: on SQLite an owner stalled inside a write then
        // holds up the takeover, which must wait for it, and nothing else.
        if let (Some(_), Some(waited)) = (&standby, &waited_for)
            && let Ok(Some(owner)) = store.owner().await
            && owner.fence() == waited.fence()
            && !owner.lapsed(now)
            && !owner.process_gone()
        {
            let lapse = Duration::from_millis(u64::try_from(owner.expires_ms - now).unwrap_or(0));
            waited_for = Some(owner);
            if sleep_or_stop(
                poll.min(lapse + Duration::from_millis(20)),
                &mut standby,
                cfg.listen,
                shutdown,
            )
            .await
            {
                return Ok(Claim::Stopped);
            }
            continue;
        }
        let mut owner = match store.acquire_ownership(claim, now, lease_ms, None).await {
            Ok(Acquired::Owned(fence)) => break fence,
            Ok(Acquired::Held(owner)) => owner,
            // A standby outlasts a database that is briefly away or locked
            // (on SQLite, by an owner stalled inside a write): it is
            // waiting anyway.
            Err(e) if standby.is_some() => {
                tracing::warn!(error = %e, "the standby could not read the run's owner; trying again");
                // Past the lease, a database that stays locked is most
                // likely an owner stalled inside a write (SQLite): say so
                // once, since only that owner going on or dying ends it.
                if let Some(w) = waited_for.as_ref().filter(|w| w.lapsed(now))
                    && !said_locked
                {
                    said_locked = true;
                    announce(
                        cfg.progress,
                        &format!(
                            "standby: the run is owned by {}, but its database cannot be written ({e}): \
                             if that owner is stalled inside a write (SQLite), the run is taken over when it goes on or dies",
                            w.describe(now)
                        ),
                    );
                }
                if sleep_or_stop(poll, &mut standby, cfg.listen, shutdown).await {
                    return Ok(Claim::Stopped);
                }
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        if owner.process_gone() {
            match take_from_gone(cfg, store, claim, now, owner).await? {
                Ok(fence) => break fence,
                Err(other) => owner = other,
            }
        }
        if !cfg.standby {
            return Err(RunError::Owned {
                db: db.to_string(),
                owner: owner.describe(now),
            });
        }
        match &standby {
            None => {
                standby = Some(Standby::start(cfg, &owner.claim.address, view, ports).await?);
            }
            Some(s) => {
                *s.refusal.write().unwrap_or_else(|e| e.into_inner()) =
                    seeker_coordinator::standby::refusal_text(&owner.claim.address);
                *s.owner.write().unwrap_or_else(|e| e.into_inner()) = owner.claim.address.clone();
            }
        }
        if waited_for
            .as_ref()
            .is_none_or(|w| w.fence() != owner.fence())
        {
            announce(
                cfg.progress,
                &format!(
                    "standby on {}: the run is owned by {}; taking it over when that lease lapses",
                    cfg.listen,
                    owner.describe(now)
                ),
            );
        }
        // Try again right after the lease would lapse, if that is sooner.
        let lapse = Duration::from_millis(u64::try_from(owner.expires_ms - now).unwrap_or(0));
        let wait = poll.min(lapse + Duration::from_millis(20));
        waited_for = Some(owner);
        if sleep_or_stop(wait, &mut standby, cfg.listen, shutdown).await {
            return Ok(Claim::Stopped);
        }
    };
    if let Some(previous) = &waited_for {
        announce(
            cfg.progress,
            &format!(
                "took the run over (epoch {}) from {}",
                fence.epoch,
                previous.describe(seeker_coordinator::now_ms())
            ),
        );
    }
    let (listener, viewer) = match standby {
        Some(s) => {
            let (grpc, viewer) = s.hand_over(cfg.listen).await?;
            (Some(grpc), viewer)
        }
        None => (None, None),
    };
    Ok(Claim::Owner {
        fence,
        listener,
        viewer,
    })
}

/// Takes the run over from `owner`, a process of this machine that has
/// died, or returns the owner that holds it now (another start may have
/// been quicker).
async fn take_from_gone(
    cfg: &StartConfig,
    store: &AnyStore,
    claim: &OwnerClaim,
    now: i64,
    owner: seeker_store::Owner,
) -> Result<Result<Fence, seeker_store::Owner>, RunError> {
    let lease_ms = ms(cfg.owner_lease);
    match store
        .acquire_ownership(claim, now, lease_ms, Some(&owner.fence()))
        .await?
    {
        Acquired::Owned(fence) => {
            announce(
                cfg.progress,
                &format!(
                    "took the run over from {}, whose process is gone",
                    owner.describe(now)
                ),
            );
            Ok(Ok(fence))
        }
        Acquired::Held(other) => Ok(Err(other)),
    }
}

/// Sleeps for `wait` and returns false, or, should `shutdown` complete
/// first, closes the standby's server and returns true.
async fn sleep_or_stop(
    wait: Duration,
    standby: &mut Option<Standby>,
    listen: SocketAddr,
    shutdown: &mut (impl std::future::Future<Output = ()> + Unpin),
) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(wait) => false,
        _ = &mut *shutdown => {
            if let Some(s) = standby.take() {
                let _ = s.hand_over(listen).await;
            }
            true
        }
    }
}

/// Renews the run's ownership `RENEWALS_PER_LEASE` times per lease until
/// it is lost: to another seeker (the renewal finds the row taken over), or
/// by the lease lapsing while the database cannot be reached. The receiver
/// hears why, once.
pub(super) fn keep_ownership(
    store: AnyStore,
    fence: Fence,
    lease: Duration,
) -> (
    tokio::task::JoinHandle<()>,
    tokio::sync::oneshot::Receiver<String>,
) {
    let (tx, rx) = tokio::sync::oneshot::channel();
    let task = tokio::spawn(async move {
        let mut ticker = tokio::time::interval(lease / RENEWALS_PER_LEASE);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut renewed = Instant::now();
        loop {
            ticker.tick().await;
            let now = seeker_coordinator::now_ms();
            let why = match store.renew_ownership(&fence, now, ms(lease)).await {
                Ok(true) => {
                    renewed = Instant::now();
                    continue;
                }
                Ok(false) => match store.owner().await {
                    Ok(Some(owner)) => format!("it is now owned by {}", owner.describe(now)),
                    _ => "another seeker has taken it over".to_string(),
                },
                Err(e) if renewed.elapsed() >= lease => {
                    format!("its ownership lapsed while the database could not be reached ({e})")
                }
                Err(e) => {
                    tracing::warn!(error = %e, "renewing the run's ownership failed; trying again");
                    continue;
                }
            };
            tracing::error!(reason = %why, "this seeker lost the run");
            let _ = tx.send(why);
            return;
        }
    });
    (task, rx)
}
