//! Process-wide logging for the `seeker` and `worker` binaries: readable
//! lines for a person at a terminal, or one JSON object per line for a log
//! collector (Loki, Elasticsearch, `kubectl logs | jq`), chosen with
//! `--log-format`. The level comes from `RUST_LOG` as usual.
//!
//! Also what both binaries write to standard error outside the logs (a
//! progress line, an error): written so that a reader that went away (`2>&1
//! | head`, a `less` quit early) ends nothing, and in one error style.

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
    // A closed standard error must not end the process: the subscriber's
    // own report of a failed write would go through `eprintln!`, which
    // panics on it.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .log_internal_errors(false);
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

/// Writes `text` and a newline to standard error. Unlike `eprintln!`, which
/// panics when it cannot, a reader that has gone away is ignored: what is
/// written there is for a person, and the work goes on without one.
pub fn stderr_line(text: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(text.as_bytes());
    let _ = err.write_all(b"\n");
    let _ = err.flush();
}

/// An error and its causes on one line, `error: what: why: why`, the way
/// both binaries end on one: each cause once (an error that prints its
/// source in its own message does not get it repeated), and never a
/// backtrace, which is for bugs (a panic), not for a refused input.
pub fn error_text<'a>(
    chain: impl IntoIterator<Item = &'a (dyn std::error::Error + 'static)>,
) -> String {
    let mut line = String::from("error: ");
    let mut last = String::new();
    for (i, cause) in chain.into_iter().enumerate() {
        let text = cause.to_string();
        let text = text.trim();
        if text.is_empty() || (i > 0 && last.contains(text)) {
            continue;
        }
        if i > 0 {
            line.push_str(": ");
        }
        line.push_str(text);
        last = text.to_string();
    }
    line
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

    #[derive(Debug, thiserror::Error)]
    #[error("{text}")]
    struct Chained {
        text: &'static str,
        #[source]
        source: Option<Box<Chained>>,
    }

    fn chain(texts: &[&'static str]) -> Chained {
        texts
            .iter()
            .rev()
            .fold(None, |source, text| {
                Some(Chained {
                    text,
                    source: source.map(Box::new),
                })
            })
            .unwrap()
    }

    fn causes<'a>(
        e: &'a (dyn std::error::Error + 'static),
    ) -> Vec<&'a (dyn std::error::Error + 'static)> {
        std::iter::successors(Some(e), |e| e.source()).collect()
    }

    #[test]
    fn an_error_is_one_line_with_each_cause_once() {
        // Each level repeating its source, as `#[error("x: {0}")]` with
        // `#[from]` does: the innermost text once, not three times.
        let e = chain(&[
            "the job table: database error: database \"nosuchdb\" does not exist",
            "database error: database \"nosuchdb\" does not exist",
            "database \"nosuchdb\" does not exist",
        ]);
        assert_eq!(
            error_text(causes(&e)),
            "error: the job table: database error: database \"nosuchdb\" does not exist"
        );
        // Causes that add something are all kept, in order.
        let e = chain(&[
            "worker for http://a stopped",
            "the seeker refused",
            "no token",
        ]);
        assert_eq!(
            error_text(causes(&e)),
            "error: worker for http://a stopped: the seeker refused: no token"
        );
    }
}
