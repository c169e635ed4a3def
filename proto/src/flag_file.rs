//! Reading a file a command-line flag names (the token file, TLS
//! certificates, keys and CAs) with a size bound: `/dev/zero` or a log file
//! given by mistake stops one byte past the bound instead of growing the
//! process until it is killed, and every refusal is one line naming the
//! flag and the path.

use std::io::Read;
use std::path::{Path, PathBuf};

/// The largest token file read: a token travels in one HTTP/2 header, which
/// servers cap at a few KiB, so 16 KiB is past any usable one.
pub const MAX_TOKEN_FILE_BYTES: u64 = 16 * 1024;

/// The largest PEM file read (a certificate chain, a key or a CA bundle):
/// the whole Mozilla root bundle is about 220 KB.
pub const MAX_PEM_FILE_BYTES: u64 = 1024 * 1024;

/// Why a flag's file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FlagFileError {
    /// The file cannot be opened or read. The cause is in the message, not
    /// a `source`, so that a printed chain says it once.
    #[error("cannot read {flag} {path}: {reason}")]
    Read {
        /// The flag, e.g. `--token-file`.
        flag: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        reason: String,
    },
    /// The file is larger than its kind may be.
    #[error("{flag} {path} is larger than {limit} bytes: not a {what}")]
    TooLarge {
        /// The flag.
        flag: &'static str,
        /// The file.
        path: PathBuf,
        /// The bound.
        limit: u64,
        /// What the file should be, e.g. "token file".
        what: &'static str,
    },
}

/// The operating system's reason, lowercase as our messages are
/// ("no such file or directory (os error 2)").
fn reason(e: &std::io::Error) -> String {
    let text = e.to_string();
    let mut chars = text.chars();
    match chars.next() {
        Some(first) => first.to_lowercase().chain(chars).collect(),
        None => text,
    }
}

/// Reads at most `limit` bytes of the file `flag` names; a larger file is
/// refused, and the read stops one byte past the bound whatever the file.
pub fn read_flag_file(
    flag: &'static str,
    what: &'static str,
    path: &Path,
    limit: u64,
) -> Result<Vec<u8>, FlagFileError> {
    let read_error = |e: &std::io::Error| FlagFileError::Read {
        flag,
        path: path.to_path_buf(),
        reason: reason(e),
    };
    let file = std::fs::File::open(path).map_err(|e| read_error(&e))?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| read_error(&e))?;
    if bytes.len() as u64 > limit {
        return Err(FlagFileError::TooLarge {
            flag,
            path: path.to_path_buf(),
            limit,
            what,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dev_zero_stops_at_the_bound_and_names_the_flag() {
        let err = read_flag_file("--tls-ca", "PEM file", Path::new("/dev/zero"), 4096)
            .expect_err("endless");
        assert_eq!(
            err.to_string(),
            "--tls-ca /dev/zero is larger than 4096 bytes: not a PEM file"
        );
    }

    #[test]
    fn a_missing_file_is_one_line_naming_flag_and_path() {
        let err = read_flag_file(
            "--token-file",
            "token file",
            Path::new("/nonexistent/seeker-token"),
            16,
        )
        .expect_err("missing");
        let text = err.to_string();
        assert_eq!(
            text,
            "cannot read --token-file /nonexistent/seeker-token: no such file or directory (os error 2)"
        );
        assert!(std::error::Error::source(&err).is_none());
    }

    #[test]
    fn a_file_of_exactly_the_bound_is_read_and_one_byte_more_is_not() {
        let path = std::env::temp_dir().join(format!("seeker-flag-file-{}", std::process::id()));
        std::fs::write(&path, b"12345678").expect("write");
        assert_eq!(
            read_flag_file("--token-file", "token file", &path, 8).expect("fits"),
            b"12345678"
        );
        let err = read_flag_file("--token-file", "token file", &path, 7).expect_err("too large");
        let _ = std::fs::remove_file(&path);
        assert!(
            matches!(err, FlagFileError::TooLarge { limit: 7, .. }),
            "{err}"
        );
    }
}
