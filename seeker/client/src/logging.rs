//! Process-wide logging for the `seeker` and `worker` binaries: readable
//! lines for a person at a terminal, or one JSON object per line for a log
//! collector (Loki, Elasticsearch, `kubectl logs | jq`), chosen with
//! `--log-format`. The level comes from `RUST_LOG` as usual.

use std::str::FromStr;

use tracing_subscriber::EnvFilter;

/// How log events are written to standard error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LogFormat {
    /// `2026-12-13T10:00:00Z  INFO registered with the seeker worker_id=3`.
    #[default]
    Text,
    /// `{"timestamp":"…","level":"INFO","fields":{"message":"…","worker_id":3},"target":"…"}`,
    /// one object per line.
    Json,
}

impl FromStr for LogFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "text" => Ok(Self::Text),
            "json" => Ok(Self::Json),
            other => Err(format!(
                "unknown log format `{other}`: expected `text` or `json`"
            )),
        }
    }
}

/// Installs the global subscriber. `default_level` applies when `RUST_LOG`
/// is unset or cannot be parsed (a bad `RUST_LOG` must not stop a run).
/// A second call leaves the first subscriber in place, so tests that run
/// several commands in one process are unaffected.
pub fn init(format: LogFormat, default_level: &str) {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_level));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        // The services log flat events with their own fields; span lists
        // would only repeat the target on every line.
        LogFormat::Json => builder
            .json()
            .with_current_span(false)
            .with_span_list(false)
            .try_init(),
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_parse_and_unknown_ones_are_named() {
        assert_eq!("text".parse::<LogFormat>(), Ok(LogFormat::Text));
        assert_eq!("json".parse::<LogFormat>(), Ok(LogFormat::Json));
        let err = "yaml".parse::<LogFormat>().unwrap_err();
        assert!(err.contains("`yaml`"), "{err}");
    }
}
