//! TLS as the command line sets it up: the seeker's certificate and key (and,
//! for mutual TLS, the CA its clients' certificates must be signed by), the
//! CA a client trusts and the certificate it presents, read from the PEM
//! files the flags name; and the one place where a failed handshake is told
//! apart from a seeker that is not there, so that every client names what
//! failed instead of saying only "transport error".

use std::path::{Path, PathBuf};

use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity};

use crate::flag_file::{FlagFileError, MAX_PEM_FILE_BYTES, read_flag_file};

/// The seeker's TLS certificate (chain) and private key, PEM encoded.
#[derive(Clone)]
pub struct TlsIdentity {
    /// The certificate chain.
    pub cert_pem: Vec<u8>,
    /// The private key.
    pub key_pem: Vec<u8>,
}

impl std::fmt::Debug for TlsIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the key.
        f.debug_struct("TlsIdentity")
            .field("cert_pem_bytes", &self.cert_pem.len())
            .finish_non_exhaustive()
    }
}

/// Why a TLS file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum TlsFileError {
    /// The file cannot be read, or is larger than any PEM file.
    #[error(transparent)]
    File(#[from] FlagFileError),
    /// The file is not PEM: a DER file or the wrong file altogether.
    #[error("the {what} {path} ({flag}) is not a PEM file (no `-----BEGIN` line)")]
    NotPem {
        /// The flag that named it.
        flag: &'static str,
        /// Which file.
        what: &'static str,
        /// Its path.
        path: PathBuf,
    },
}

/// Reads a PEM file that `flag` names, at most [`MAX_PEM_FILE_BYTES`],
/// refusing one without a PEM block: rustls would only say much later that
/// it found no certificate, without naming the file.
pub fn read_pem(
    flag: &'static str,
    what: &'static str,
    path: &Path,
) -> Result<Vec<u8>, TlsFileError> {
    let bytes = read_flag_file(flag, "PEM file", path, MAX_PEM_FILE_BYTES)?;
    if !bytes.windows(11).any(|w| w == b"-----BEGIN ") {
        return Err(TlsFileError::NotPem {
            flag,
            what,
            path: path.to_path_buf(),
        });
    }
    Ok(bytes)
}

/// Reads a certificate (chain) and its private key (`--tls-cert` and
/// `--tls-key` on every command).
pub fn read_identity(cert: &Path, key: &Path) -> Result<TlsIdentity, TlsFileError> {
    Ok(TlsIdentity {
        cert_pem: read_pem("--tls-cert", "TLS certificate", cert)?,
        key_pem: read_pem("--tls-key", "TLS private key", key)?,
    })
}

/// How `seeker start` serves TLS.
#[derive(Debug, Clone)]
pub struct ServerTls {
    /// The seeker's certificate and key.
    pub identity: TlsIdentity,
    /// With mutual TLS, the CA that must have signed every client's
    /// certificate; a client without one is refused at the handshake.
    pub client_ca_pem: Option<Vec<u8>>,
}

impl ServerTls {
    /// Reads the certificate, the key and the optional client CA.
    pub fn from_files(
        cert: &Path,
        key: &Path,
        client_ca: Option<&Path>,
    ) -> Result<Self, TlsFileError> {
        Ok(Self {
            identity: read_identity(cert, key)?,
            client_ca_pem: client_ca
                .map(|p| read_pem("--tls-client-ca", "TLS client CA certificate", p))
                .transpose()?,
        })
    }
}

/// How a client (a command that calls a seeker, or a worker) speaks TLS.
#[derive(Debug, Clone, Default)]
pub struct ClientTls {
    /// The CA that signed the seeker's certificate; required for `https://`.
    pub ca_pem: Option<Vec<u8>>,
    /// The certificate presented to a seeker that requires one (mutual TLS).
    pub identity: Option<TlsIdentity>,
}

impl ClientTls {
    /// Reads the CA and the optional client certificate and key (both or
    /// neither; the command line enforces that).
    pub fn from_files(
        ca: Option<&Path>,
        cert: Option<&Path>,
        key: Option<&Path>,
    ) -> Result<Self, TlsFileError> {
        Ok(Self {
            ca_pem: ca
                .map(|p| read_pem("--tls-ca", "TLS CA certificate", p))
                .transpose()?,
            identity: match (cert, key) {
                (Some(cert), Some(key)) => Some(read_identity(cert, key)?),
                _ => None,
            },
        })
    }
}

/// What went wrong in a TLS handshake, told from the error's text (rustls
/// reports through tonic's transport error only as text).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TlsFailure {
    /// The seeker's certificate is not signed by the trusted CA, or is not
    /// for the name dialled.
    UntrustedSeeker,
    /// The seeker requires a client certificate and none was presented.
    ClientCertificateRequired,
    /// The seeker refused the client certificate presented.
    ClientCertificateRefused,
    /// The connection closed at once after a client certificate was
    /// presented: under TLS 1.3 the seeker's refusal of the certificate can
    /// reach the client as nothing more than that.
    ClosedAfterClientCertificate,
    /// Plaintext gRPC spoken to a seeker that serves TLS.
    PlaintextToTls,
    /// A plaintext (`http://`) connection closed at once: what a seeker
    /// that serves TLS does with a plaintext client, as often as it answers
    /// with a TLS record the client can recognise ([`Self::PlaintextToTls`]).
    ClosedOnPlaintext,
    /// Some other handshake failure (e.g. TLS spoken to a plaintext seeker).
    Handshake,
}

impl TlsFailure {
    /// The failure, if the text of an error chain tells of one.
    pub fn classify(text: &str) -> Option<Self> {
        let t = text.to_ascii_lowercase();
        if t.contains("certificaterequired") || t.contains("certificate required") {
            Some(Self::ClientCertificateRequired)
        } else if t.contains("invalid peer certificate") {
            Some(Self::UntrustedSeeker)
        } else if t.contains("badcertificate")
            || t.contains("certificateunknown")
            || t.contains("unknownca")
            || t.contains("bad certificate")
            || t.contains("decrypterror")
        {
            Some(Self::ClientCertificateRefused)
        } else if t.contains("frame with invalid size") {
            // What an HTTP/2 client reads when the answer is a TLS record.
            Some(Self::PlaintextToTls)
        } else if t.contains("tls handshake")
            || t.contains("received fatal alert")
            || t.contains("corrupt message")
            || t.contains("invalidcontenttype")
        {
            Some(Self::Handshake)
        } else {
            None
        }
    }

    /// Like [`TlsFailure::classify`], for a one-shot client that knows
    /// whether it presented a certificate and whether it dialled plaintext
    /// (`http://`): a connection that closed at once is then most likely
    /// the certificate refused, or plaintext spoken to a TLS seeker. (A
    /// worker does not guess so: for it a closed connection is also a
    /// seeker restarting.)
    pub fn classify_presented(
        text: &str,
        presented_certificate: bool,
        plaintext: bool,
    ) -> Option<Self> {
        Self::classify(text).or_else(|| {
            let t = text.to_ascii_lowercase();
            let closed = [
                "operation was canceled",
                "connection closed",
                "broken pipe",
                "connection reset",
            ]
            .iter()
            .any(|w| t.contains(w));
            match (closed, presented_certificate, plaintext) {
                (false, _, _) => None,
                (true, true, _) => Some(Self::ClosedAfterClientCertificate),
                (true, false, true) => Some(Self::ClosedOnPlaintext),
                (true, false, false) => None,
            }
        })
    }

    /// What the user should check, for the error message.
    pub fn hint(self) -> &'static str {
        match self {
            Self::UntrustedSeeker => {
                "the seeker's certificate is not signed by the CA given with --tls-ca, \
                 or is not for the host name in the url"
            }
            Self::ClientCertificateRequired => {
                "the seeker requires a client certificate: give --tls-cert and --tls-key"
            }
            Self::ClientCertificateRefused => {
                "the seeker refused the client certificate given with --tls-cert: \
                 it is not signed by the CA the seeker trusts (its --tls-client-ca)"
            }
            Self::ClosedAfterClientCertificate => {
                "the seeker closed the connection after the handshake: most likely it refused \
                 the client certificate given with --tls-cert as not signed by its --tls-client-ca"
            }
            Self::PlaintextToTls => "the seeker serves TLS: dial https:// and give --tls-ca",
            Self::ClosedOnPlaintext => {
                "the seeker closed the connection at once: if it serves TLS (it printed \
                 https://), dial https:// and give --tls-ca"
            }
            Self::Handshake => "check that the seeker serves TLS (https://) with these files",
        }
    }
}

/// The error and its causes in one line: tonic's transport errors say only
/// "transport error" at the top and the reason (connection refused, a TLS
/// failure) further down.
pub fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        cause = c.source();
    }
    out
}

/// A status's message with the causes of the transport error behind it.
pub fn status_text(s: &tonic::Status) -> String {
    let reason = s.message().to_string();
    match std::error::Error::source(s) {
        Some(cause) => format!("{reason}: {}", chain(cause)),
        None => reason,
    }
}

/// An endpoint for `url`, over TLS trusting `ca_pem` when given and
/// presenting `identity` to a seeker that asks for a client certificate. An
/// `https://` URL without a CA is refused: this build trusts no system roots,
/// so the handshake could only fail later with a vaguer message.
pub fn tls_endpoint(
    url: &str,
    ca_pem: Option<&[u8]>,
    identity: Option<&TlsIdentity>,
) -> Result<Endpoint, String> {
    let endpoint = Endpoint::from_shared(url.to_string()).map_err(|e| e.to_string())?;
    match ca_pem {
        Some(_) if !url.starts_with("https://") => Err(
            "a TLS CA certificate (--tls-ca) is for an https:// seeker: dial https://HOST:PORT"
                .to_string(),
        ),
        Some(ca) => {
            let mut config = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca));
            if let Some(id) = identity {
                config = config.identity(Identity::from_pem(&id.cert_pem, &id.key_pem));
            }
            endpoint
                .tls_config(config)
                .map_err(|e| format!("cannot use the TLS files: {}", chain(&e)))
        }
        None if url.starts_with("https://") => Err(
            "an https:// seeker needs the CA certificate that signed its certificate (--tls-ca FILE)"
                .to_string(),
        ),
        None if identity.is_some() => Err(
            "a client certificate (--tls-cert) is only sent over TLS: give --tls-ca and an https:// url"
                .to_string(),
        ),
        None => Ok(endpoint),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_closed_connection_is_read_by_what_the_client_dialled() {
        let closed = "transport error: operation was canceled: connection closed";
        assert_eq!(
            TlsFailure::classify_presented(closed, true, false),
            Some(TlsFailure::ClosedAfterClientCertificate)
        );
        assert_eq!(
            TlsFailure::classify_presented(closed, false, true),
            Some(TlsFailure::ClosedOnPlaintext)
        );
        assert_eq!(TlsFailure::classify_presented(closed, false, false), None);
        // A refused connection is no seeker there, whatever was dialled.
        assert_eq!(
            TlsFailure::classify_presented("tcp connect error: connection refused", false, true),
            None
        );
    }

    #[test]
    fn rustls_failures_are_told_apart() {
        assert_eq!(
            TlsFailure::classify("transport error: invalid peer certificate: UnknownIssuer"),
            Some(TlsFailure::UntrustedSeeker)
        );
        assert_eq!(
            TlsFailure::classify("connection error: received fatal alert: CertificateRequired"),
            Some(TlsFailure::ClientCertificateRequired)
        );
        assert_eq!(
            TlsFailure::classify("received fatal alert: UnknownCA"),
            Some(TlsFailure::ClientCertificateRefused)
        );
        assert_eq!(
            TlsFailure::classify("http2 error: connection error detected: frame with invalid size"),
            Some(TlsFailure::PlaintextToTls)
        );
        assert_eq!(
            TlsFailure::classify("tcp connect error: Connection refused (os error 111)"),
            None
        );
    }

    #[test]
    fn a_file_without_pem_is_refused_by_name() {
        let path = std::env::temp_dir().join(format!("seeker-tls-not-pem-{}", std::process::id()));
        std::fs::write(&path, b"\x30\x82\x01\x0a").expect("write");
        let err = read_pem("--tls-ca", "TLS CA certificate", &path).expect_err("not pem");
        let _ = std::fs::remove_file(&path);
        assert!(
            err.to_string().starts_with("the TLS CA certificate "),
            "{err}"
        );
        assert!(
            err.to_string().contains("(--tls-ca) is not a PEM file"),
            "{err}"
        );
    }

    #[test]
    fn dev_zero_as_any_tls_file_is_refused_by_its_flag() {
        let zero = Path::new("/dev/zero");
        let err = ClientTls::from_files(Some(zero), None, None).expect_err("endless ca");
        assert!(
            err.to_string()
                .starts_with("--tls-ca /dev/zero is larger than"),
            "{err}"
        );
        let err = ServerTls::from_files(zero, zero, None).expect_err("endless cert");
        assert!(
            err.to_string()
                .starts_with("--tls-cert /dev/zero is larger than"),
            "{err}"
        );
    }
}
