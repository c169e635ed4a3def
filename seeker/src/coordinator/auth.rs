//! The shared token: where it is read from, the one server-side interceptor
//! that checks it on every RPC, and the client-side interceptor that sends it.
//! The token travels in the `authorization` metadata as `Bearer <token>`.

use std::path::Path;
use std::sync::Arc;

use tonic::metadata::MetadataValue;
use tonic::service::Interceptor;
use tonic::{Request, Status};

/// The environment variable read for the token when no file is given.
pub const TOKEN_ENV: &str = "SEEKER_TOKEN";

/// Why the token could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The token file could not be read.
    #[error("cannot read the token file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The token is empty, or not usable in a header.
    #[error("the token from {origin} is {problem}")]
    Invalid {
        /// Where it came from.
        origin: String,
        /// What is wrong with it.
        problem: &'static str,
    },
}

/// Loads the token: from `file` when given (surrounding whitespace, such as
/// the final newline, is dropped), else from `SEEKER_TOKEN` when that is set.
/// `None` means no token is configured.
pub fn load_token(file: Option<&Path>) -> Result<Option<String>, TokenError> {
    let (token, origin) = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| TokenError::Read {
                path: path.display().to_string(),
                source,
            })?;
            (text, format!("file {}", path.display()))
        }
        None => match std::env::var(TOKEN_ENV) {
            Ok(text) => (text, format!("environment variable {TOKEN_ENV}")),
            Err(_) => return Ok(None),
        },
    };
    let token = token.trim().to_string();
    if token.is_empty() {
        return Err(TokenError::Invalid {
            origin,
            problem: "empty",
        });
    }
    if MetadataValue::try_from(format!("Bearer {token}")).is_err() {
        return Err(TokenError::Invalid {
            origin,
            problem: "not printable ASCII",
        });
    }
    Ok(Some(token))
}

/// The server-side check, applied to every service the seeker serves but
/// health checking (its own and reflection). With no token configured it
/// lets everything through.
#[derive(Clone, Debug)]
pub struct TokenCheck {
    expected: Option<Arc<[u8]>>,
}

impl TokenCheck {
    /// A check for `token`, or no check when `None`.
    pub fn new(token: Option<&str>) -> Self {
        Self {
            expected: token.map(|t| Arc::from(format!("Bearer {t}").into_bytes())),
        }
    }
}

/// Compares in time independent of where the inputs differ, so the token
/// cannot be guessed byte by byte from response times.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Interceptor for TokenCheck {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.expected else {
            return Ok(request);
        };
        match request.metadata().get("authorization") {
            None => Err(Status::unauthenticated(
                "this seeker requires a token: send `authorization: Bearer <token>` (worker --token-file)",
            )),
            Some(got) if constant_time_eq(got.as_bytes(), expected) => Ok(request),
            Some(_) => Err(Status::unauthenticated("invalid token")),
        }
    }
}

/// The client-side interceptor: adds the token, when there is one, to every
/// request.
#[derive(Clone, Debug)]
pub struct AttachToken {
    header: Option<MetadataValue<tonic::metadata::Ascii>>,
}

impl AttachToken {
    /// Sends `token`, or nothing when `None`. Fails on a token that cannot be
    /// a header value (`load_token` already refuses those).
    pub fn new(token: Option<&str>) -> Result<Self, TokenError> {
        let header = match token {
            None => None,
            Some(t) => Some(MetadataValue::try_from(format!("Bearer {t}")).map_err(|_| {
                TokenError::Invalid {
                    origin: "the caller".to_string(),
                    problem: "not printable ASCII",
                }
            })?),
        };
        Ok(Self { header })
    }
}

impl Interceptor for AttachToken {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.header {
            request.metadata_mut().insert("authorization", h.clone());
        }
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_header(value: Option<&str>) -> Request<()> {
        let mut r = Request::new(());
        if let Some(v) = value {
            r.metadata_mut()
                .insert("authorization", MetadataValue::try_from(v).expect("ascii"));
        }
        r
    }

    #[test]
    fn token_check_accepts_only_the_exact_token() {
        let mut check = TokenCheck::new(Some("s3cret"));
        assert!(check.call(with_header(Some("Bearer s3cret"))).is_ok());
        let wrong = check
            .call(with_header(Some("Bearer s3cres")))
            .expect_err("wrong token");
        assert_eq!(wrong.code(), tonic::Code::Unauthenticated);
        assert_eq!(wrong.message(), "invalid token");
        let prefix = check
            .call(with_header(Some("Bearer s3cret2")))
            .expect_err("longer token");
        assert_eq!(prefix.code(), tonic::Code::Unauthenticated);
        let missing = check.call(with_header(None)).expect_err("no token");
        assert_eq!(missing.code(), tonic::Code::Unauthenticated);
        assert!(
            missing.message().contains("requires a token"),
            "{}",
            missing.message()
        );
    }

    #[test]
    fn no_configured_token_lets_everything_through() {
        let mut check = TokenCheck::new(None);
        assert!(check.call(with_header(None)).is_ok());
        assert!(check.call(with_header(Some("Bearer anything"))).is_ok());
    }

    #[test]
    fn token_file_is_trimmed_and_empty_refused() {
        let dir = std::env::temp_dir();
        let good = dir.join(format!("seeker-token-{}", uuid::Uuid::new_v4().simple()));
        std::fs::write(&good, "abc123\n").expect("write");
        assert_eq!(
            load_token(Some(&good)).expect("load"),
            Some("abc123".to_string())
        );
        std::fs::write(&good, "  \n").expect("write");
        let err = load_token(Some(&good)).expect_err("empty");
        assert!(err.to_string().contains("empty"), "{err}");
        std::fs::remove_file(&good).expect("remove");
        let err = load_token(Some(&good)).expect_err("missing file");
        assert!(
            err.to_string().contains("cannot read the token file"),
            "{err}"
        );
    }
}
