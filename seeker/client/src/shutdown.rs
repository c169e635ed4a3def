//! The shutdown signal of the `seeker` and `worker` binaries: the first
//! SIGTERM (what Docker, Kubernetes and Slurm send) or SIGINT (Ctrl-C).

use std::future::Future;

/// Completes on the first SIGTERM or SIGINT. Call it inside the runtime,
/// before any work starts: both handlers are installed when this is called,
/// not when the future is first polled (`tokio::signal::ctrl_c` installs
/// its handler only then), so that a signal arriving while the process is
/// busy or before its first wait cannot fall through to the default action
/// and kill it with its jobs in hand, nor be missed.
pub fn stop_signal() -> impl Future<Output = ()> + Send {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let term = signal(SignalKind::terminate());
        let int = signal(SignalKind::interrupt());
        async move {
            match (term, int) {
                (Ok(mut term), Ok(mut int)) => {
                    tokio::select! {
                        _ = term.recv() => {}
                        _ = int.recv() => {}
                    }
                }
                (Ok(mut one), Err(e)) | (Err(e), Ok(mut one)) => {
                    tracing::warn!(error = %e, "cannot listen for one of SIGTERM and SIGINT; only the other stops cleanly");
                    let _ = one.recv().await;
                }
                (Err(e), Err(_)) => {
                    tracing::warn!(error = %e, "cannot listen for SIGTERM or SIGINT");
                    std::future::pending::<()>().await;
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        async move {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}
