//! A bounded fuzzing harness for the input parsers: the space, vehicle,
//! cycle and mission files, each as the example file mutated at random
//! (cut, spliced with hostile tokens such as `nan`, `1e308`, unbalanced
//! brackets and NUL bytes) and as arbitrary text. Every input must come
//! back as a value or as an error naming the file; a panic fails the test
//! with proptest's smallest failing input. The number of cases bounds the
//! time (`PROPTEST_CASES` raises it).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use seeker_model::files::{Files, Kind};
use seeker_model::inputs::InputError;

/// Hostile tokens spliced into the example files.
const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "-1e6",
    "0",
    "-0",
    "4000000000",
    "1e-320",
    "\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\n",
    "[[tests]]",
    "[variables]",
    "\u{0}",
    "\u{feff}",
    "99999999999999999999999",
    "true",
    "\"\"",
    "#",
    "x = 1",
    ";",
    "\r\n",
];

/// One edit of a text: cut a range, or splice a token in.
#[derive(Debug, Clone)]
enum Edit {
    Cut { at: usize, len: usize },
    Splice { at: usize, token: usize },
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        (any::<usize>(), 0usize..64).prop_map(|(at, len)| Edit::Cut { at, len }),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(at, token)| Edit::Splice { at, token }),
    ];
    proptest::collection::vec(edit, 1..12)
}

/// `text` with `edits` applied at character boundaries.
fn mutate(text: &str, edits: &[Edit]) -> String {
    let mut s = text.to_string();
    for e in edits {
        let boundary = |at: usize, s: &str| {
            let mut i = if s.is_empty() { 0 } else { at % (s.len() + 1) };
            while !s.is_char_boundary(i) {
                i -= 1;
            }
            i
        };
        match e {
            Edit::Cut { at, len } => {
                let start = boundary(*at, &s);
                let end = boundary(start.saturating_add(*len).min(s.len()), &s).max(start);
                s.replace_range(start..end, "");
            }
            Edit::Splice { at, token } => {
                let i = boundary(*at, &s);
                s.insert_str(i, TOKENS[*token]);
            }
        }
    }
    s
}

/// One file in memory, under the path the parser is given.
struct OneFile {
    files: BTreeMap<PathBuf, String>,
}

impl Files for OneFile {
    fn read(&self, path: &Path, _kind: Kind) -> Result<String, InputError> {
        self.files
            .get(path)
            .cloned()
            .ok_or_else(|| InputError::Parse {
                path: path.to_path_buf(),
                message: "no such file in the fuzzing harness".into(),
            })
    }

    fn csv_in(&self, _dir: &Path) -> Result<Vec<PathBuf>, InputError> {
        Ok(vec![])
    }
}

fn example(rel: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(rel),
    )
    .unwrap()
}

/// An error must name the file it is about.
fn names_file(result: Result<(), String>, file: &str) -> Result<(), TestCaseError> {
    if let Err(message) = result {
        prop_assert!(
            message.contains(file),
            "the error does not name {file}: {message}"
        );
    }
    Ok(())
}

fn space(text: &str) -> Result<(), String> {
    seeker_model::space::Space::parse(Path::new("fuzz-space.toml"), text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn vehicle(text: &str) -> Result<(), String> {
    let path = PathBuf::from("fuzz-vehicle.toml");
    let files = OneFile {
        files: [(path.clone(), text.to_string())].into_iter().collect(),
    };
    seeker_model::inputs::load_truck_from(&files, &path)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn cycle(text: &str) -> Result<(), String> {
    let terrain = sim_core::terrain::terrain_by_name("hard_road").expect("hard_road");
    seeker_model::cycle_io::parse_cycle(Path::new("fuzz-cycle.csv"), text, &terrain)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn mission(text: &str) -> Result<(), String> {
    let path = PathBuf::from("fuzz-mission.toml");
    let files = OneFile {
        files: [(path.clone(), text.to_string())].into_iter().collect(),
    };
    seeker_model::cycle_io::load_mission_from(&files, &path)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Cases per property: 256, or `PROPTEST_CASES` for a longer run.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn a_mutated_space_is_parsed_or_refused_naming_the_file(e in edits()) {
        names_file(space(&mutate(&example("examples/fmtv-space.toml"), &e)), "fuzz-space.toml")?;
    }

    #[test]
    fn a_mutated_vehicle_is_parsed_or_refused_naming_the_file(e in edits()) {
        names_file(vehicle(&mutate(&example("examples/fmtv.toml"), &e)), "fuzz-vehicle.toml")?;
    }

    #[test]
    fn a_mutated_cycle_is_parsed_or_refused_naming_the_file(e in edits()) {
        names_file(cycle(&mutate(&example("data/cycles/cbdtruck.csv"), &e)), "fuzz-cycle.csv")?;
    }

    #[test]
    fn a_mutated_mission_is_parsed_or_refused_naming_the_file(e in edits()) {
        names_file(mission(&mutate(&example("examples/mission.toml"), &e)), "fuzz-mission.toml")?;
    }

    #[test]
    fn arbitrary_text_is_parsed_or_refused_by_every_parser_naming_the_file(text in "\\PC{0,400}") {
        names_file(space(&text), "fuzz-space.toml")?;
        names_file(vehicle(&text), "fuzz-vehicle.toml")?;
        names_file(cycle(&text), "fuzz-cycle.csv")?;
        names_file(mission(&text), "fuzz-mission.toml")?;
    }
}
