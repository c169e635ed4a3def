//! The server-side check of the shared token: the one interceptor that
//! checks it on every RPC. Loading and sending the token are the wire's
//! (`seeker_proto::token`).

use std::sync::Arc;

use subtle::ConstantTimeEq;
use tonic::{Request, Status, service::Interceptor};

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

/// Compares in time independent of where the inputs differ (`subtle`), so
/// the token cannot be guessed byte by byte from response times. Only the
/// length, which the comparison must know, is told apart early.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    bool::from(a.ct_eq(b))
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

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::metadata::MetadataValue;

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
}
