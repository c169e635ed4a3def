//! `seeker status --seeker A,B,...`: among several seekers of one run (an
//! owner and its standbys), finds the owner and asks it. Each address in
//! turn is health-checked; the first that answers SERVING is asked for the
//! status. A standby answers NOT_SERVING (and refuses `Status` with
//! UNAVAILABLE), so it is passed over, and so is an address that does not
//! answer; if the seeker that answered SERVING refuses `Status` as
//! unavailable (it was deposed in between), the next is tried. What each
//! address answered is kept, so the command can name the seeker it asked
//! and say why it passed the others over.

use std::time::Duration;

use seeker_client::control::ControlClient;
use seeker_client::health::{self, Health};
use seeker_proto as proto;
use seeker_proto::transport::ClientTls;

/// How long one address's health check may take.
pub const HEALTH_TIMEOUT: Duration = Duration::from_secs(5);

/// What `status` found out.
#[derive(Debug, Clone)]
pub struct OwnerStatus {
    /// The owner's status.
    pub status: proto::StatusResponse,
    /// The address asked: the owner.
    pub asked: String,
    /// Each address passed over, with why.
    pub passed_over: Vec<(String, String)>,
}

/// Why no address of the run's seekers could be asked.
#[derive(Debug, thiserror::Error)]
#[error("none of the {} seekers given owns the run: {}", .tried.len(), describe(.tried))]
pub struct NoOwner {
    /// Each address with what it answered.
    pub tried: Vec<(String, String)>,
}

fn describe(tried: &[(String, String)]) -> String {
    tried
        .iter()
        .map(|(url, why)| format!("{url}: {why}"))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The status of the run from its owner among `urls`, in order.
pub async fn status(
    urls: &[String],
    token: Option<&str>,
    tls: &ClientTls,
) -> Result<OwnerStatus, NoOwner> {
    let mut passed_over = Vec::new();
    for url in urls {
        match health::check(url, tls, HEALTH_TIMEOUT).await {
            Ok(Health::Serving) => {}
            Ok(Health::NotServing(s)) => {
                passed_over.push((
                    url.clone(),
                    format!("a standby (health {})", s.as_str_name()),
                ));
                continue;
            }
            Err(e) => {
                passed_over.push((url.clone(), e.to_string()));
                continue;
            }
        }
        let asked = async {
            ControlClient::connect_with(url, token, tls)
                .await?
                .status()
                .await
        };
        match asked.await {
            Ok(status) => {
                return Ok(OwnerStatus {
                    status,
                    asked: url.clone(),
                    passed_over,
                });
            }
            Err(e) => passed_over.push((url.clone(), e.to_string())),
        }
    }
    Err(NoOwner { tried: passed_over })
}

/// The line `seeker status` prints first: which seeker it asked, and why
/// it passed the others over.
pub fn asked_line(s: &OwnerStatus) -> String {
    let mut line = format!("asked {} (the run's owner)", s.asked);
    if !s.passed_over.is_empty() {
        line.push_str(&format!("; passed over {}", describe(&s.passed_over)));
    }
    line.push('\n');
    line
}
