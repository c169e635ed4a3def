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
use super::{RunError, StartConfig};

/// How many renewals the owner makes per lease: a renewal every 2.5 s of a
/// 10 s lease, so that three can fail in a row before the lease lapses.
const RENEWALS_PER_LEASE: u32 = 4;

/// How long the standby server may take to close its connections when the
/// standby takes over; past it they are dropped.
const STANDBY_CLOSE: Duration = Duration::from_secs(2);

/// How a start came out of claiming its run.
pub(super) enum Claim {
    /// It owns the run under `fence`; a standby also hands over the socket
    /// it has been serving, so that the port never closes.
    Owner {
        fence: Fence,
        listener: Option<TcpListener>,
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
}

impl Standby {
    /// Binds `cfg.listen` and serves the standby's answers on it. The
    /// socket is kept beside the server's copy, so that the coordinator
    /// serves on the very same one after the takeover: no moment in which
    /// the port is closed or could be taken by another process.
    async fn start(
        cfg: &StartConfig,
        options: &seeker_coordinator::ServeOptions,
        owner_address: &str,
    ) -> Result<Self, RunError> {
        let listen_error = |error| RunError::Listen {
            addr: cfg.listen,
            error,
        };
        let socket = TcpListener::bind(cfg.listen)
            .await
            .map_err(listen_error)?
            .into_std()
            .map_err(listen_error)?;
        let serving = TcpListener::from_std(socket.try_clone().map_err(listen_error)?)
            .map_err(listen_error)?;
        let refusal = Arc::new(std::sync::RwLock::new(
            seeker_coordinator::standby::refusal_text(owner_address),
        ));
        let (stop, mut stop_rx) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(seeker_coordinator::standby::serve_standby(
            serving,
            options.clone(),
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
        })
    }

    /// Stops the standby's server and returns the socket for the
    /// coordinator's.
    async fn hand_over(self, addr: SocketAddr) -> Result<TcpListener, RunError> {
        let _ = self.stop.send(true);
        let mut task = self.task;
        if tokio::time::timeout(STANDBY_CLOSE, &mut task)
            .await
            .is_err()
        {
            task.abort();
        }
        self.socket
            .set_nonblocking(true)
            .and_then(|()| TcpListener::from_std(self.socket))
            .map_err(|error| RunError::Listen { addr, error })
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
    options: &seeker_coordinator::ServeOptions,
    shutdown: &mut (impl std::future::Future<Output = ()> + Unpin),
) -> Result<Claim, RunError> {
    let lease_ms = ms(cfg.owner_lease);
    let poll = (cfg.owner_lease / 10).clamp(Duration::from_millis(100), Duration::from_secs(1));
    let mut standby: Option<Standby> = None;
    let mut waited_for: Option<seeker_store::Owner> = None;
    let fence = loop {
        let now = seeker_coordinator::now_ms();
        let mut owner = match store.acquire_ownership(claim, now, lease_ms, None).await {
            Ok(Acquired::Owned(fence)) => break fence,
            Ok(Acquired::Held(owner)) => owner,
            // A standby outlasts a database that is briefly away or locked
            // (on SQLite, by an owner stalled inside a write): it is
            // waiting anyway.
            Err(e) if standby.is_some() => {
                tracing::warn!(error = %e, "the standby could not read the run's owner; trying again");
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
            None => standby = Some(Standby::start(cfg, options, &owner.claim.address).await?),
            Some(s) => {
                *s.refusal.write().unwrap_or_else(|e| e.into_inner()) =
                    seeker_coordinator::standby::refusal_text(&owner.claim.address);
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
    let listener = match standby {
        Some(s) => Some(s.hand_over(cfg.listen).await?),
        None => None,
    };
    Ok(Claim::Owner { fence, listener })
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
