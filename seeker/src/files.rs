//! Where input files come from: the disk, or a bundle of their contents.
//!
//! A run's vehicle file, engine map, cycles and mission profiles are read
//! once by the seeker, which records what it read into a [`Bundle`] and hands
//! it to every worker at registration. A worker on another machine then
//! builds the very same evaluator from the bundle, without a shared file
//! system and without any chance of reading a different version of a file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::inputs::InputError;

/// A source of input files, keyed by the path the inputs name them by.
pub trait Files: Sync {
    fn read(&self, path: &Path) -> Result<String, InputError>;

    /// The `*.csv` files directly in `dir`, in name order.
    fn csv_in(&self, dir: &Path) -> Result<Vec<PathBuf>, InputError>;
}

/// The local file system.
#[derive(Debug, Clone, Copy, Default)]
pub struct Disk;

impl Files for Disk {
    fn read(&self, path: &Path) -> Result<String, InputError> {
        std::fs::read_to_string(path).map_err(|error| InputError::Read {
            path: path.to_path_buf(),
            error,
        })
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
    fn read(&self, path: &Path) -> Result<String, InputError> {
        self.files
            .get(&key(path))
            .cloned()
            .ok_or_else(|| InputError::Parse {
                path: path.to_path_buf(),
                message: "is not among the files the seeker sent for this run".into(),
            })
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
    fn read(&self, path: &Path) -> Result<String, InputError> {
        let text = self.inner.read(path)?;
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
        assert_eq!(rec.read(&dir.join("a.csv")).unwrap(), "x");
        let bundle = rec.into_bundle();
        let json = serde_json::to_string(&bundle).unwrap();
        let back: Bundle = serde_json::from_str(&json).unwrap();
        assert_eq!(back.read(&dir.join("a.csv")).unwrap(), "x");
        assert_eq!(back.csv_in(&dir).unwrap(), vec![dir.join("a.csv")]);
        // A file the seeker never read is not there.
        assert!(back.read(&dir.join("b.txt")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
