//! Run ownership: which seeker may serve a run and write its results and
//! survivors, through a lease in the run's own database (the `run_owner`
//! row of migration 0003), the same on SQLite and PostgreSQL.
//!
//! A seeker takes the row when it is free, released, or its lease has
//! lapsed, and renews the lease while it runs; every takeover adds one to
//! the row's epoch. The epoch is the fencing token: once a store has taken
//! the run ([`Ownership::acquire_ownership`]), each transaction that records
//! results (`complete`) or changes the survivors (`update_survivors`) first
//! checks, inside the same transaction, that the row still names this owner
//! and epoch, and fails with [`StoreError::Fenced`] otherwise. A deposed
//! seeker (stalled past its lease, cut off from the database for a while)
//! therefore cannot add a result that its successor's rebuilt archive never
//! saw, nor overwrite the successor's survivors.
//!
//! On PostgreSQL the check takes a share lock on the owner row, so
//! concurrent completions do not wait on each other, while a takeover (an
//! update of the row) waits for the completions in flight and every later
//! one sees the new epoch. On SQLite the check is a write of the row, which
//! takes the database's single write lock before anything else in the
//! transaction.
//!
//! A seeker stalled inside a transaction (stopped, or swapped out) still
//! holds that share lock, and on SQLite the file's write lock, so no one
//! can take the run over until it goes on or dies. PostgreSQL ends such a
//! session after [`STALLED_TRANSACTION_TIMEOUT`], which releases its locks;
//! on SQLite a standby waits for the owner to go on or die.
//!
//! Times are the callers' clocks, as for job leases: seekers on different
//! hosts must agree on the time to well within a lease (NTP does).

use seeker_model::host::host_name;
use std::future::Future;
use std::sync::{Arc, RwLock};

use super::{AnyStore, PostgresStore, SqliteStore, StoreError, StoreResult};

/// The fencing token of the store's owner, shared by every clone of a store.
pub(crate) type FenceCell = Arc<RwLock<Option<Fence>>>;

/// How long a PostgreSQL session of the seeker may sit inside a transaction
/// without sending anything before the server ends it
/// (`idle_in_transaction_session_timeout`). The seeker's transactions send
/// their statements back to back, so only a stalled process gets near it;
/// ending its session frees the locks a takeover waits for.
pub const STALLED_TRANSACTION_TIMEOUT: &str = "30s";

/// Who claims a run: a seeker process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnerClaim {
    /// A fresh UUID per process, so that two processes never share an id.
    pub owner_id: String,
    /// The host, for people (from `HOSTNAME` or `/etc/hostname`).
    pub host: String,
    /// The process id on that host.
    pub pid: u32,
    /// The kernel's boot id and the process's pid namespace, empty where
    /// unknown: two claims with the same non-empty value see the same
    /// process table, so one can check whether the other's pid is alive.
    pub process_ns: String,
    /// Where the claimant serves gRPC, for the refusal messages.
    pub address: String,
}

impl OwnerClaim {
    /// A claim by this process, serving at `address`.
    pub fn of_this_process(address: impl Into<String>) -> Self {
        Self {
            owner_id: uuid::Uuid::new_v4().to_string(),
            host: host_name(),
            pid: std::process::id(),
            process_ns: process_namespace(),
            address: address.into(),
        }
    }
}

/// The stored owner of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Owner {
    /// Who.
    pub claim: OwnerClaim,
    /// The fencing epoch: one more at every takeover.
    pub epoch: u64,
    /// When this owner took the run, ms since the epoch.
    pub since_ms: i64,
    /// When it last renewed its lease.
    pub renewed_ms: i64,
    /// When its lease lapses unless renewed; 0 once released.
    pub expires_ms: i64,
}

impl Owner {
    /// Whether the run is free to take at `now_ms`: released, or the lease
    /// has lapsed.
    pub fn lapsed(&self, now_ms: i64) -> bool {
        self.expires_ms <= now_ms
    }

    /// The owner's fencing token.
    pub fn fence(&self) -> Fence {
        Fence {
            owner_id: self.claim.owner_id.clone(),
            epoch: self.epoch,
        }
    }

    /// Whether the owner is a process of this machine's process table that
    /// no longer exists (or is a zombie): a seeker killed here and started
    /// again need not wait for the lease of the one that died. A pid that
    /// was reused by another process reads as alive, so the answer can only
    /// err towards waiting.
    pub fn process_gone(&self) -> bool {
        let here = process_namespace();
        if here.is_empty() || self.claim.process_ns != here || self.claim.host != host_name() {
            return false;
        }
        match std::fs::read_to_string(format!("/proc/{}/stat", self.claim.pid)) {
            Err(_) => true,
            // The state is the first field after the command name, which is
            // in parentheses and may itself hold spaces or parentheses.
            Ok(stat) => stat
                .rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().next())
                .is_some_and(|state| state == "Z" || state == "X"),
        }
    }

    /// The owner for people: host, pid, address, since when, and the
    /// state of its lease at `now_ms`.
    pub fn describe(&self, now_ms: i64) -> String {
        let lease = if self.expires_ms == 0 {
            "released".to_string()
        } else if self.lapsed(now_ms) {
            format!(
                "lease lapsed {:.1} s ago",
                (now_ms - self.expires_ms) as f64 / 1000.0
            )
        } else {
            format!(
                "lease renewed {:.1} s ago, expires in {:.1} s",
                (now_ms - self.renewed_ms).max(0) as f64 / 1000.0,
                (self.expires_ms - now_ms) as f64 / 1000.0
            )
        };
        format!(
            "the seeker on host {} (pid {}, serving {}) since {}, epoch {}, {lease}",
            self.claim.host,
            self.claim.pid,
            self.claim.address,
            utc_text(self.since_ms),
            self.epoch
        )
    }
}

/// The token an owner's writes are checked against.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fence {
    /// The owner's id.
    pub owner_id: String,
    /// Its epoch.
    pub epoch: u64,
}

/// What an attempt to take a run found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Acquired {
    /// The run is this claim's now, under this token; the store fences its
    /// writes with it.
    Owned(Fence),
    /// Another seeker holds it.
    Held(Owner),
}

/// The owner row, on either backend.
pub trait Ownership {
    /// Takes the run for `claim` for `lease_ms` if it has no owner, was
    /// released, its lease has lapsed at `now_ms`, or the current owner is
    /// exactly `replace` (an owner the caller found dead); atomically, so
    /// that of two seekers trying at once one wins. On success the store
    /// fences its writes with the new token.
    fn acquire_ownership(
        &self,
        claim: &OwnerClaim,
        now_ms: i64,
        lease_ms: i64,
        replace: Option<&Fence>,
    ) -> impl Future<Output = StoreResult<Acquired>> + Send;

    /// Extends the lease of `fence` to `now_ms + lease_ms`; false when the
    /// run has passed to another owner (nothing changed then).
    fn renew_ownership(
        &self,
        fence: &Fence,
        now_ms: i64,
        lease_ms: i64,
    ) -> impl Future<Output = StoreResult<bool>> + Send;

    /// Gives the run up, so that the next seeker need not wait for the
    /// lease; false when it had passed to another owner already. The store
    /// stops fencing.
    fn release_ownership(&self, fence: &Fence) -> impl Future<Output = StoreResult<bool>> + Send;

    /// The stored owner, if the run ever had one.
    fn owner(&self) -> impl Future<Output = StoreResult<Option<Owner>>> + Send;
}

/// The boot id and pid namespace of this process, or empty where the
/// system does not tell them (not Linux).
fn process_namespace() -> String {
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    let ns = std::fs::read_link("/proc/self/ns/pid")
        .map(|p| p.to_string_lossy().into_owned())
        .unwrap_or_default();
    if boot.is_empty() || ns.is_empty() {
        String::new()
    } else {
        format!("{boot}/{ns}")
    }
}

/// `ms` since the Unix epoch as `YYYY-MM-DD HH:MM:SS UTC`.
pub fn utc_text(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let days = secs.div_euclid(86_400);
    let of_day = secs.rem_euclid(86_400);
    // Howard Hinnant's days-to-civil conversion.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        of_day / 3600,
        (of_day % 3600) / 60,
        of_day % 60
    )
}

fn epoch_to_db(epoch: u64) -> StoreResult<i64> {
    i64::try_from(epoch).map_err(|_| StoreError::Corrupt(format!("owner epoch {epoch}")))
}

fn epoch_from_db(epoch: i64) -> StoreResult<u64> {
    u64::try_from(epoch).map_err(|_| StoreError::Corrupt(format!("owner epoch {epoch}")))
}

fn read_fence(cell: &FenceCell) -> Option<Fence> {
    cell.read().unwrap_or_else(|e| e.into_inner()).clone()
}

fn write_fence(cell: &FenceCell, fence: Option<Fence>) {
    *cell.write().unwrap_or_else(|e| e.into_inner()) = fence;
}

/// The columns of an owner row, in [`owner_from_parts`]'s order.
const OWNER_COLUMNS: &str = "SELECT owner_id, host, pid, process_ns, address, epoch, since_ms, renewed_ms, expires_ms \
     FROM run_owner WHERE id = 1";

type OwnerParts = (String, String, i64, String, String, i64, i64, i64, i64);

fn owner_from_parts(p: OwnerParts) -> StoreResult<Owner> {
    Ok(Owner {
        claim: OwnerClaim {
            owner_id: p.0,
            host: p.1,
            pid: u32::try_from(p.2)
                .map_err(|_| StoreError::Corrupt(format!("owner pid {}", p.2)))?,
            process_ns: p.3,
            address: p.4,
        },
        epoch: epoch_from_db(p.5)?,
        since_ms: p.6,
        renewed_ms: p.7,
        expires_ms: p.8,
    })
}

/// The take-over statement, the same text on both backends: insert the row,
/// or replace a free, lapsed or named owner with epoch + 1, returning the
/// new epoch; nothing is returned when the run is held.
const ACQUIRE_SQL: &str = "INSERT INTO run_owner \
         (id, owner_id, host, pid, process_ns, address, epoch, since_ms, renewed_ms, expires_ms) \
     VALUES (1, $1, $2, $3, $4, $5, 1, $6, $6, $7) \
     ON CONFLICT (id) DO UPDATE SET \
         owner_id = excluded.owner_id, host = excluded.host, pid = excluded.pid, \
         process_ns = excluded.process_ns, address = excluded.address, \
         epoch = run_owner.epoch + 1, since_ms = excluded.since_ms, \
         renewed_ms = excluded.renewed_ms, expires_ms = excluded.expires_ms \
     WHERE run_owner.expires_ms <= excluded.since_ms \
        OR (run_owner.owner_id = $8 AND run_owner.epoch = $9) \
     RETURNING epoch";

const RENEW_SQL: &str = "UPDATE run_owner SET renewed_ms = $1, expires_ms = $2 \
     WHERE id = 1 AND owner_id = $3 AND epoch = $4";

const RELEASE_SQL: &str =
    "UPDATE run_owner SET expires_ms = 0 WHERE id = 1 AND owner_id = $1 AND epoch = $2";

/// The error of a write refused by the fence.
fn fenced(fence: &Fence) -> StoreError {
    StoreError::Fenced { epoch: fence.epoch }
}

/// The fence check at the start of a SQLite write transaction: a no-op
/// update of the owner row that matches only while this store's owner holds
/// it, and takes the write lock first.
pub(super) async fn check_fence_sqlite(
    cell: &FenceCell,
    conn: &mut sqlx::SqliteConnection,
) -> StoreResult<()> {
    let Some(fence) = read_fence(cell) else {
        return Ok(());
    };
    let done = sqlx::query(
        "UPDATE run_owner SET epoch = epoch WHERE id = 1 AND owner_id = $1 AND epoch = $2",
    )
    .bind(&fence.owner_id)
    .bind(epoch_to_db(fence.epoch)?)
    .execute(&mut *conn)
    .await?;
    if done.rows_affected() == 1 {
        Ok(())
    } else {
        Err(fenced(&fence))
    }
}

/// The fence check at the start of a PostgreSQL write transaction: the
/// owner row under a share lock, which a takeover must wait for.
pub(super) async fn check_fence_postgres(
    cell: &FenceCell,
    conn: &mut sqlx::PgConnection,
) -> StoreResult<()> {
    let Some(fence) = read_fence(cell) else {
        return Ok(());
    };
    let epoch: Option<i64> = sqlx::query_scalar(
        "SELECT epoch FROM run_owner WHERE id = 1 AND owner_id = $1 AND epoch = $2 FOR SHARE",
    )
    .bind(&fence.owner_id)
    .bind(epoch_to_db(fence.epoch)?)
    .fetch_optional(&mut *conn)
    .await?;
    match epoch {
        Some(_) => Ok(()),
        None => Err(fenced(&fence)),
    }
}

/// The values `ACQUIRE_SQL` binds for `replace`: a token no row holds when
/// there is none.
fn replace_binds(replace: Option<&Fence>) -> StoreResult<(String, i64)> {
    Ok(match replace {
        Some(f) => (f.owner_id.clone(), epoch_to_db(f.epoch)?),
        None => (String::new(), -1),
    })
}

/// One body for both backends: the statements are the same text (SQLite reads
/// `$N` as PostgreSQL does), so only the store type differs.
macro_rules! ownership_for {
    ($store:ty) => {
        impl Ownership for $store {
            async fn acquire_ownership(
                &self,
                claim: &OwnerClaim,
                now_ms: i64,
                lease_ms: i64,
                replace: Option<&Fence>,
            ) -> StoreResult<Acquired> {
                let (r_owner, r_epoch) = replace_binds(replace)?;
                let epoch: Option<i64> = sqlx::query_scalar(ACQUIRE_SQL)
                    .bind(&claim.owner_id)
                    .bind(&claim.host)
                    .bind(i64::from(claim.pid))
                    .bind(&claim.process_ns)
                    .bind(&claim.address)
                    .bind(now_ms)
                    .bind(now_ms.saturating_add(lease_ms))
                    .bind(r_owner)
                    .bind(r_epoch)
                    .fetch_optional(&self.pool)
                    .await?;
                match epoch {
                    Some(epoch) => {
                        let fence = Fence {
                            owner_id: claim.owner_id.clone(),
                            epoch: epoch_from_db(epoch)?,
                        };
                        write_fence(&self.fence, Some(fence.clone()));
                        Ok(Acquired::Owned(fence))
                    }
                    None => match self.owner().await? {
                        Some(owner) => Ok(Acquired::Held(owner)),
                        None => Err(StoreError::Corrupt(
                            "the run's owner row vanished while it was taken".into(),
                        )),
                    },
                }
            }

            async fn renew_ownership(
                &self,
                fence: &Fence,
                now_ms: i64,
                lease_ms: i64,
            ) -> StoreResult<bool> {
                let done = sqlx::query(RENEW_SQL)
                    .bind(now_ms)
                    .bind(now_ms.saturating_add(lease_ms))
                    .bind(&fence.owner_id)
                    .bind(epoch_to_db(fence.epoch)?)
                    .execute(&self.pool)
                    .await?;
                Ok(done.rows_affected() == 1)
            }

            async fn release_ownership(&self, fence: &Fence) -> StoreResult<bool> {
                let done = sqlx::query(RELEASE_SQL)
                    .bind(&fence.owner_id)
                    .bind(epoch_to_db(fence.epoch)?)
                    .execute(&self.pool)
                    .await?;
                write_fence(&self.fence, None);
                Ok(done.rows_affected() == 1)
            }

            async fn owner(&self) -> StoreResult<Option<Owner>> {
                let row: Option<OwnerParts> = sqlx::query_as(OWNER_COLUMNS)
                    .fetch_optional(&self.pool)
                    .await?;
                row.map(owner_from_parts).transpose()
            }
        }
    };
}

ownership_for!(SqliteStore);
ownership_for!(PostgresStore);

/// Dispatches a call to whichever backend `self` is.
macro_rules! dispatch {
    ($self:ident, $s:ident => $call:expr) => {
        match $self {
            AnyStore::Sqlite($s) => $call.await,
            AnyStore::Postgres($s) => $call.await,
        }
    };
}

impl Ownership for AnyStore {
    async fn acquire_ownership(
        &self,
        claim: &OwnerClaim,
        now_ms: i64,
        lease_ms: i64,
        replace: Option<&Fence>,
    ) -> StoreResult<Acquired> {
        dispatch!(self, s => s.acquire_ownership(claim, now_ms, lease_ms, replace))
    }
    async fn renew_ownership(
        &self,
        fence: &Fence,
        now_ms: i64,
        lease_ms: i64,
    ) -> StoreResult<bool> {
        dispatch!(self, s => s.renew_ownership(fence, now_ms, lease_ms))
    }
    async fn release_ownership(&self, fence: &Fence) -> StoreResult<bool> {
        dispatch!(self, s => s.release_ownership(fence))
    }
    async fn owner(&self) -> StoreResult<Option<Owner>> {
        dispatch!(self, s => s.owner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_text_reads_as_a_calendar_date() {
        assert_eq!(utc_text(0), "1970-01-01 00:00:00 UTC");
        // 2000-02-29 12:34:56 UTC, a leap day.
        assert_eq!(utc_text(951_827_696_000), "2000-02-29 12:34:56 UTC");
        assert_eq!(utc_text(1_798_761_599_999), "2026-12-31 23:59:59 UTC");
    }

    #[test]
    fn this_process_is_alive_and_a_stranger_is_not_judged() {
        let claim = OwnerClaim::of_this_process("127.0.0.1:1");
        let owner = Owner {
            claim: claim.clone(),
            epoch: 1,
            since_ms: 0,
            renewed_ms: 0,
            expires_ms: 10,
        };
        assert!(!owner.process_gone(), "this very process reads as gone");
        // Another machine's process is never judged from here.
        let mut elsewhere = owner.clone();
        elsewhere.claim.host = format!("{}-elsewhere", claim.host);
        elsewhere.claim.pid = u32::MAX;
        assert!(!elsewhere.process_gone());
        // A pid past any this kernel hands out, on this machine: gone.
        let mut dead = owner;
        dead.claim.pid = u32::MAX;
        assert_eq!(dead.process_gone(), !claim.process_ns.is_empty());
    }
}
