//! Where input files come from: the disk, or a bundle of their contents.
//!
//! A run's vehicle file, engine map, cycles and mission profiles are read
//! once by the seeker, which records what it read into a [`Bundle`] and hands
//! it to every worker at registration. A worker on another machine then
//! builds the very same evaluator from the bundle, without a shared file
//! system and without any chance of reading a different version of a file.
//!
//! Every read is bounded by the size its [`Kind`] of file may have, so that
//! a wrong path (`/dev/zero`, a multi-gigabyte log) ends in a clear error
//! instead of reading until memory runs out.

use std::collections::BTreeMap;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::parse::InputError;

const MIB: u64 = 1 << 20;

/// A kind of input file and the largest size it may have. The limits are
/// assumptions: each is some hundred times the largest such file we know of
/// (the FMTV vehicle file is 11 KB, an ADVISOR map about 20 KB, a measured
/// 1 Hz cycle of a working day about 1 MB), so no real file meets them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kind {
    /// What the file is, as an error names it ("a vehicle file").
    pub what: &'static str,
    /// The largest size in bytes.
    pub limit: u64,
}

impl Kind {
    pub const SPACE: Kind = Kind {
        what: "space file",
        limit: 4 * MIB,
    };
    pub const VEHICLE: Kind = Kind {
        what: "vehicle file",
        limit: 4 * MIB,
    };
    pub const ENGINE_MAP: Kind = Kind {
        what: "engine map",
        limit: 16 * MIB,
    };
    pub const MACHINE_MAP: Kind = Kind {
        what: "machine map",
        limit: 16 * MIB,
    };
    /// A cycle CSV, whether a test's cycle or a measured cycle cut into
    /// micro-trips.
    pub const CYCLE: Kind = Kind {
        what: "cycle file",
        limit: 64 * MIB,
    };
    pub const MISSION: Kind = Kind {
        what: "mission profile",
        limit: 4 * MIB,
    };
    pub const SOIL: Kind = Kind {
        what: "soil file",
        limit: MIB,
    };
}

/// The limit as an error states it: whole MiB where it is.
fn size_text(bytes: u64) -> String {
    if bytes.is_multiple_of(MIB) {
        format!("{} MiB", bytes / MIB)
    } else {
        format!("{bytes} bytes")
    }
}

fn too_large(path: &Path, kind: Kind) -> InputError {
    InputError::Parse {
        path: path.to_path_buf(),
        message: format!(
            "larger than the {} a {} may be",
            size_text(kind.limit),
            kind.what
        ),
    }
}

/// Reads a UTF-8 text file of at most `kind.limit` bytes. The read goes
/// through `take(limit + 1)`, so an endless file stops one byte past the
/// limit.
pub fn read_bounded(path: &Path, kind: Kind) -> Result<String, InputError> {
    let read_err = |error| InputError::Read {
        path: path.to_path_buf(),
        error,
    };
    let file = std::fs::File::open(path).map_err(read_err)?;
    let mut bytes = vec![];
    file.take(kind.limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(read_err)?;
    if bytes.len() as u64 > kind.limit {
        return Err(too_large(path, kind));
    }
    String::from_utf8(bytes).map_err(|e| InputError::Parse {
        path: path.to_path_buf(),
        message: format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })
}

/// A source of input files, keyed by the path the inputs name them by.
pub trait Files: Sync {
    /// The text of `path`, refused when larger than `kind` allows.
    fn read(&self, path: &Path, kind: Kind) -> Result<String, InputError>;

    /// The `*.csv` files directly in `dir`, in name order.
    fn csv_in(&self, dir: &Path) -> Result<Vec<PathBuf>, InputError>;
}

/// The local file system.
#[derive(Debug, Clone, Copy, Default)]
pub struct Disk;

impl Files for Disk {
    fn read(&self, path: &Path, kind: Kind) -> Result<String, InputError> {
        read_bounded(path, kind)
    }

    fn csv_in(&self, dir: &Path) -> Result<Vec<PathBuf>, InputError> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|error| InputError::Read {
                path: dir.to_path_buf(),
                error,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv")))
            .collect();
        files.sort();
        Ok(files)
    }
}

/// File contents by path, as a seeker sends them to its workers.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Bundle {
    files: BTreeMap<String, String>,
    dirs: BTreeMap<String, Vec<String>>,
}

fn key(path: &Path) -> String {
    path.to_string_lossy().into_owned()
}

impl Files for Bundle {
    fn read(&self, path: &Path, kind: Kind) -> Result<String, InputError> {
        let text = self
            .files
            .get(&key(path))
            .ok_or_else(|| InputError::Parse {
                path: path.to_path_buf(),
                message: "is not among the files the seeker sent for this run".into(),
            })?;
        // A bundle comes from the seeker, which bounded every file; a worker
        // holds it to the same limits rather than trust that.
        if text.len() as u64 > kind.limit {
            return Err(too_large(path, kind));
        }
        Ok(text.clone())
    }

    fn csv_in(&self, dir: &Path) -> Result<Vec<PathBuf>, InputError> {
        self.dirs
            .get(&key(dir))
            .map(|names| names.iter().map(PathBuf::from).collect())
            .ok_or_else(|| InputError::Parse {
                path: dir.to_path_buf(),
                message: "is not among the folders the seeker sent for this run".into(),
            })
    }
}

impl Bundle {
    /// The files and folder listings, with each path written relative to
    /// `base` where it lies under it (lexically, as the inputs name them),
    /// in a fixed order: what identifies a run's inputs whatever folder they
    /// were read from.
    pub fn relative_to(&self, base: &Path) -> Vec<(String, String)> {
        let rel = |k: &str| -> String {
            let p = Path::new(k);
            p.strip_prefix(base)
                .unwrap_or(p)
                .to_string_lossy()
                .into_owned()
        };
        let mut out: Vec<(String, String)> = self
            .files
            .iter()
            .map(|(k, text)| (format!("file {}", rel(k)), text.clone()))
            .chain(self.dirs.iter().map(|(k, names)| {
                let names: Vec<String> = names.iter().map(|n| rel(n)).collect();
                (format!("dir {}", rel(k)), names.join("\n"))
            }))
            .collect();
        out.sort();
        out
    }
}

/// Reads through another source and remembers everything it read, to make
/// the bundle of a run.
#[derive(Debug, Default)]
pub struct Recording<F> {
    inner: F,
    seen: Mutex<Bundle>,
}

impl<F: Files> Recording<F> {
    pub fn new(inner: F) -> Self {
        Self {
            inner,
            seen: Mutex::new(Bundle::default()),
        }
    }

    pub fn into_bundle(self) -> Bundle {
        self.seen
            .into_inner()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    fn remember(&self, f: impl FnOnce(&mut Bundle)) {
        let mut seen = self
            .seen
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        f(&mut seen);
    }
}

impl<F: Files> Files for Recording<F> {
    fn read(&self, path: &Path, kind: Kind) -> Result<String, InputError> {
        let text = self.inner.read(path, kind)?;
        self.remember(|b| {
            b.files.insert(key(path), text.clone());
        });
        Ok(text)
    }

    fn csv_in(&self, dir: &Path) -> Result<Vec<PathBuf>, InputError> {
        let files = self.inner.csv_in(dir)?;
        self.remember(|b| {
            b.dirs
                .insert(key(dir), files.iter().map(|p| key(p)).collect());
        });
        Ok(files)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_bundle_serves_exactly_what_was_read() {
        let dir = std::env::temp_dir().join(format!("seeker-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("a.csv"), "x").unwrap();
        std::fs::write(dir.join("b.txt"), "y").unwrap();
        let rec = Recording::new(Disk);
        assert_eq!(rec.csv_in(&dir).unwrap(), vec![dir.join("a.csv")]);
        assert_eq!(rec.read(&dir.join("a.csv"), Kind::CYCLE).unwrap(), "x");
        let bundle = rec.into_bundle();
        let json = serde_json::to_string(&bundle).unwrap();
        let back: Bundle = serde_json::from_str(&json).unwrap();
        assert_eq!(back.read(&dir.join("a.csv"), Kind::CYCLE).unwrap(), "x");
        assert_eq!(back.csv_in(&dir).unwrap(), vec![dir.join("a.csv")]);
        // A file the seeker never read is not there.
        assert!(back.read(&dir.join("b.txt"), Kind::CYCLE).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn dev_zero_as_a_vehicle_file_ends_at_the_limit() {
        let started = std::time::Instant::now();
        let e = Disk
            .read(Path::new("/dev/zero"), Kind::VEHICLE)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: larger than the 4 MiB a vehicle file may be"
        );
        assert!(started.elapsed() < std::time::Duration::from_secs(10));
    }

    #[test]
    fn a_file_of_exactly_the_limit_is_read_and_one_byte_more_is_not() {
        let dir = std::env::temp_dir().join(format!("seeker-limit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let kind = Kind {
            what: "test file",
            limit: 8,
        };
        std::fs::write(dir.join("ok"), "12345678").unwrap();
        std::fs::write(dir.join("big"), "123456789").unwrap();
        assert_eq!(Disk.read(&dir.join("ok"), kind).unwrap(), "12345678");
        let e = Disk.read(&dir.join("big"), kind).unwrap_err().to_string();
        assert!(
            e.ends_with("big: larger than the 8 bytes a test file may be"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
