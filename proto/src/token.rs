//! The shared token on the client's side and where it is read from: a
//! file or `SEEKER_TOKEN`, checked to be usable in a header, and the
//! interceptor that sends it. It travels in the `authorization` metadata as
//! `Bearer <token>`; the coordinator's `auth` module checks it.

use std::path::Path;

use crate::flag_file::{FlagFileError, MAX_TOKEN_FILE_BYTES, read_flag_file};

use tonic::metadata::MetadataValue;
use tonic::service::Interceptor;
use tonic::{Request, Status};

/// The environment variable read for the token when no file is given.
pub const TOKEN_ENV: &str = "SEEKER_TOKEN";

/// Why the token could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The token file could not be read, or is larger than any token.
    #[error(transparent)]
    File(#[from] FlagFileError),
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
            let bytes = read_flag_file("--token-file", "token file", path, MAX_TOKEN_FILE_BYTES)?;
            let origin = format!("--token-file {}", path.display());
            match String::from_utf8(bytes) {
                Ok(text) => (text, origin),
                Err(_) => {
                    return Err(TokenError::Invalid {
                        origin,
                        problem: "not printable ASCII",
                    });
                }
            }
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

    #[test]
    fn token_file_is_trimmed_and_empty_refused() {
        let dir = std::env::temp_dir();
        let good = dir.join(format!("seeker-token-{}", std::process::id()));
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
        assert_eq!(
            err.to_string(),
            format!(
                "cannot read --token-file {}: no such file or directory (os error 2)",
                good.display()
            )
        );
        let err = load_token(Some(Path::new("/dev/zero"))).expect_err("endless");
        assert!(
            err.to_string()
                .starts_with("--token-file /dev/zero is larger than 16384 bytes"),
            "{err}"
        );
    }
}
