//! This process's host name, as the run's owner row and a worker's default
//! name record it, so that an operator can tell which machine holds what.

/// The host name of this machine: `HOSTNAME`, else `/etc/hostname`, else
/// `localhost`.
pub fn host_name() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".to_string())
}
