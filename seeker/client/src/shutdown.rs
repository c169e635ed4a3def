//! The shutdown signal of the `seeker` and `worker` binaries: the first
//! SIGTERM (what Docker, Kubernetes and Slurm send) or SIGINT (Ctrl-C).

use std::future::Future;

/// Completes on the first SIGTERM or SIGINT. Call it inside the runtime,
/// before any work starts: the handlers are installed when this is called,
/// not when the future is first polled, so that a signal arriving while the
/// process is busy cannot fall through to the default action and kill it
/// with its jobs in hand.
pub fn stop_signal() -> impl Future<Output = ()> + Send {
    #[cfg(unix)]
    let term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate());
    async move {
        let ctrl_c = tokio::signal::ctrl_c();
        #[cfg(unix)]
        match term {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = ctrl_c => {}
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for SIGTERM; only SIGINT stops cleanly");
                let _ = ctrl_c.await;
            }
        }
        #[cfg(not(unix))]
        {
            let _ = ctrl_c.await;
        }
    }
}
