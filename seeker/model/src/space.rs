//! The design space: `space.toml`, written by hand by an engineer, parsed,
//! checked and enumerated lazily into candidate designs.
//!
//! A space names the base vehicle file and powertrain, the design variables
//! (lists, or ranges `{ start, stop, step }`), variables that vary together
//! (`[[coupled]]`: the i-th values go together, not a product), variables
//! that only apply to one value of another (`[branch.storage_type.ultracapacitor]`:
//! they multiply that branch only), exclusions, the tests every candidate
//! runs, and the criteria and constraints the filter applies.
//!
//! Candidates are numbered: candidate `i` is decoded from `i` in a mixed
//! radix over the space's axes, so the seeker can enumerate a million
//! candidates in chunks without holding them, and a restart finds candidate
//! `i` again. Exclusions are skipped during enumeration.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::design::{VARIABLES, Value};

mod search;
pub use search::{SearchEncoding, SearchSettings};

/// A space file that cannot be used; always names the file, and the line
/// and field where it can.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpaceError {
    #[error("cannot read {path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}, line {line}: {field}: {message}")]
    Field {
        path: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
}

/// How a variable's values are written.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum ValuesSpec {
    Numbers(Vec<f64>),
    Names(Vec<String>),
    Range { start: f64, stop: f64, step: f64 },
    Number(f64),
    Name(String),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TestSpecFile {
    name: String,
    kind: String,
    #[serde(default)]
    grade_pct: Option<f64>,
    #[serde(default)]
    terrain: Option<String>,
    #[serde(default)]
    cycle: Option<String>,
    #[serde(default)]
    mission: Option<String>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    distance_m: Option<f64>,
    #[serde(default)]
    micro_trips: Option<String>,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    inflation_kpa: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectivesFile {
    criteria: Vec<String>,
    #[serde(default)]
    constraints: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpaceFile {
    vehicle: String,
    powertrain: String,
    #[serde(default)]
    controller: Option<String>,
    #[serde(default)]
    variables: BTreeMap<String, ValuesSpec>,
    #[serde(default)]
    coupled: Vec<BTreeMap<String, ValuesSpec>>,
    #[serde(default)]
    branch: BTreeMap<String, BTreeMap<String, BTreeMap<String, ValuesSpec>>>,
    #[serde(default)]
    exclude: Vec<BTreeMap<String, toml::Value>>,
    tests: Vec<TestSpecFile>,
    objectives: ObjectivesFile,
    #[serde(default)]
    search: Option<search::SearchFile>,
}

/// One test every candidate runs.
#[derive(Debug, Clone, PartialEq)]
pub enum TestKind {
    Accel {
        grade_pct: f64,
        terrain: String,
    },
    /// A cycle file, resolved against the space file's folder.
    Cycle {
        path: PathBuf,
        terrain: String,
    },
    /// A cycle built once from a mission profile for the base vehicle's
    /// stock conventional truck, so that every candidate drives the same
    /// cycle (the paper's way out of its "chicken and egg": a baseline
    /// powertrain bounds the demands). Real-world cycles draw micro-trips
    /// from `micro_trips`; linear-mode ones need none.
    Mission {
        mission: PathBuf,
        target: sim_core::mission::Target,
        micro_trips: Option<PathBuf>,
        seed: u64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct TestDef {
    pub name: String,
    pub kind: TestKind,
    /// Tire pressure for this test (central tire inflation), if not the
    /// vehicle file's.
    pub inflation_pressure_pa: Option<f64>,
}

/// Minimize or maximize: the Filter's own type, so that the space, the
/// archive and the viewer speak of one thing.
pub use seeker_filter::Sense;

/// A criterion: a test's metric, as `test.metric`, and its sense.
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    pub metric: String,
    pub sense: Sense,
}

/// A hard constraint `test.metric op value`, checked before dominance: the
/// Filter's own type, so that the space and `seeker filter` read constraints
/// the same way.
pub use seeker_filter::Constraint;

/// One axis of the mixed radix: a list of assignments, each setting one or
/// more variables (more for a coupled group).
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    choices: Vec<Vec<(&'static str, Value)>>,
}

/// A branching variable: each of its values brings its own extra axes.
#[derive(Debug, Clone, PartialEq)]
struct Branching {
    name: &'static str,
    /// (value, extra axes, candidates in this branch).
    arms: Vec<(Value, Vec<Axis>, u64)>,
    total: u64,
}

/// A validated design space.
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    pub path: PathBuf,
    pub vehicle: PathBuf,
    pub powertrain: crate::design::PowertrainKind,
    pub controller: sim_core::spec::ControllerKind,
    pub tests: Vec<TestDef>,
    pub criteria: Vec<Criterion>,
    pub constraints: Vec<Constraint>,
    /// How the run explores the space: every candidate, or a guided search.
    pub search: search::SearchSettings,
    axes: Vec<Axis>,
    branchings: Vec<Branching>,
    exclusions: Vec<Vec<(&'static str, Value)>>,
    size: u64,
    /// The candidates left after the exclusions, when counted (a space of
    /// at most [`COUNT_EXCLUSIONS_UP_TO`]).
    admitted: Option<u64>,
}

/// A space of at most this many candidates is counted after its exclusions
/// when it is read (measured 2026-12-25 on this 2-core machine: `seeker
/// start` of an FMTV space of 987,876 candidates with one rule took 0.32 s
/// to its first line against 0.11 s without the rule, in a release build),
/// so that one its exclusions empty is refused and the count it states is
/// the one it runs; a bigger one says its size before exclusions.
pub const COUNT_EXCLUSIONS_UP_TO: u64 = 1_000_000;

/// A candidate design: its number in the space and its assignments, in the
/// order of [`crate::design::VARIABLES`].
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub index: u64,
    pub design: Vec<(&'static str, Value)>,
}

mod parse;

impl Space {
    /// Reads and validates a space file.
    pub fn load(path: &Path) -> Result<Space, SpaceError> {
        use crate::inputs::InputError;
        let text = crate::files::read_bounded(path, crate::files::Kind::SPACE).map_err(|e| {
            let path = path.to_path_buf();
            match e {
                InputError::Read { error, .. } => SpaceError::Read {
                    path,
                    message: error.to_string(),
                },
                other => SpaceError::Syntax {
                    path,
                    message: match other {
                        InputError::Parse { message, .. } => message,
                        other => other.to_string(),
                    },
                },
            }
        })?;
        Space::parse(path, &text)
    }

    /// Parses and validates the text of a space file read from `path`
    /// (relative files are found beside it).
    pub fn parse(path: &Path, text: &str) -> Result<Space, SpaceError> {
        parse::parse(path, text)
    }

    /// [`Space::variables`] in the order of [`crate::design::VARIABLES`],
    /// which tables, exports and the viewer show them in (every variable a
    /// space may name is listed there).
    pub fn variables_in_order(&self) -> Vec<&'static crate::design::Variable> {
        let set = self.variables();
        VARIABLES.iter().filter(|v| set.contains(v.name)).collect()
    }

    /// The design variables some candidate of the space sets.
    pub fn variables(&self) -> BTreeSet<&'static str> {
        let axis_names = |a: &Axis| {
            a.choices
                .iter()
                .flatten()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
        };
        let mut names: BTreeSet<&'static str> = self.axes.iter().flat_map(axis_names).collect();
        for b in &self.branchings {
            names.insert(b.name);
            for (_, extra, _) in &b.arms {
                names.extend(extra.iter().flat_map(axis_names));
            }
        }
        names
    }

    /// Number of candidates before exclusions.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// Number of candidates after the exclusions, when known: always for a
    /// space without exclusions, and for one of at most
    /// [`COUNT_EXCLUSIONS_UP_TO`] candidates.
    pub fn admitted(&self) -> Option<u64> {
        if self.exclusions.is_empty() {
            Some(self.size)
        } else {
            self.admitted
        }
    }

    /// The number of candidates to state: after the exclusions when known,
    /// else before them.
    pub fn stated_size(&self) -> u64 {
        self.admitted().unwrap_or(self.size)
    }

    /// How many candidates are left when only `rules` exclude.
    fn count_admitted_by(&self, rules: &[Vec<(&'static str, Value)>]) -> u64 {
        (0..self.size)
            .filter(|&i| !excluded(rules, &self.design_of(i)))
            .count() as u64
    }

    /// Candidate `index`, or `None` if it is excluded or out of range.
    pub fn candidate(&self, index: u64) -> Option<Candidate> {
        if index >= self.size {
            return None;
        }
        let mut design = self.design_of(index);
        if excluded(&self.exclusions, &design) {
            return None;
        }
        design.sort_by_key(|(n, _)| VARIABLES.iter().position(|v| v.name == *n));
        Some(Candidate { index, design })
    }

    /// The assignments of candidate `index` (in range), exclusions aside,
    /// in axis order.
    fn design_of(&self, index: u64) -> Vec<(&'static str, Value)> {
        let mut rest = index;
        let mut design: Vec<(&'static str, Value)> = vec![];
        for axis in &self.axes {
            let n = axis.choices.len() as u64;
            design.extend(axis.choices[(rest % n) as usize].iter().cloned());
            rest /= n;
        }
        for b in &self.branchings {
            let mut k = rest % b.total;
            rest /= b.total;
            for (value, extra, count) in &b.arms {
                if k < *count {
                    design.push((b.name, value.clone()));
                    for axis in extra {
                        let n = axis.choices.len() as u64;
                        design.extend(axis.choices[(k % n) as usize].iter().cloned());
                        k /= n;
                    }
                    break;
                }
                k -= count;
            }
        }
        design
    }

    /// Every candidate, lazily, in index order.
    pub fn candidates(&self) -> impl Iterator<Item = Candidate> + '_ {
        (0..self.size).filter_map(|i| self.candidate(i))
    }
}

/// Whether any rule of `rules` excludes `design`: a rule excludes the
/// designs that have every assignment it lists.
fn excluded(rules: &[Vec<(&'static str, Value)>], design: &[(&'static str, Value)]) -> bool {
    rules.iter().any(|rule| {
        rule.iter()
            .all(|(n, v)| design.iter().any(|(dn, dv)| dn == n && dv == v))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const FMTV: &str = r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }
motor_peak_torque_nm = [748, 844, 941]
storage_parallel = { start = 1, stop = 3, step = 1 }
storage_type = ["ultracapacitor", "nimh"]

[[coupled]]
engine_hp = [305, 330, 355]
generator_kw = [265, 285, 305]

[branch.storage_type.ultracapacitor]
cell_resistance_ohm = [7e-4, 1e-3]

[[tests]]
name = "grade60"
kind = "accel"
grade_pct = 60

[[tests]]
name = "accel"
kind = "accel"

[objectives]
criteria = ["accel.top_speed_mph:max", "accel.time_0_30mph_s:min"]
constraints = ["grade60.can_move == 1"]
"#;

    fn parse(text: &str) -> Result<Space, SpaceError> {
        Space::parse(Path::new("space.toml"), text)
    }

    fn field_error(text: &str) -> (usize, String, String) {
        match parse(text).unwrap_err() {
            SpaceError::Field {
                line,
                field,
                message,
                ..
            } => (line, field, message),
            other => panic!("expected a field error, got {other}"),
        }
    }

    #[test]
    fn the_paper_space_has_the_right_size_and_coupled_and_branch_variables() {
        let s = parse(FMTV).unwrap();
        // 5 axle ratios x 3 motors x 3 strings x 3 engine/generator pairs x
        // (2 ultracapacitor resistances + 1 NiMH) = 405.
        assert_eq!(s.size(), 405);
        assert_eq!(s.variables().len(), 7, "{:?}", s.variables());
        let all: Vec<Candidate> = s.candidates().collect();
        assert_eq!(all.len(), 405);
        // Coupled: every engine goes with its own generator only.
        for c in &all {
            let get = |n: &str| {
                c.design
                    .iter()
                    .find(|(k, _)| *k == n)
                    .map(|(_, v)| v.clone())
            };
            let pair = (get("engine_hp"), get("generator_kw"));
            assert!(
                [(305.0, 265.0), (330.0, 285.0), (355.0, 305.0)]
                    .iter()
                    .any(|(e, g)| pair == (Some(Value::Number(*e)), Some(Value::Number(*g)))),
                "{pair:?}"
            );
            // Per-branch: NiMH candidates carry no cell resistance.
            let nimh = get("storage_type") == Some(Value::Text("nimh".into()));
            assert_eq!(get("cell_resistance_ohm").is_some(), !nimh);
        }
        // Ranges land on round numbers.
        let ratios: Vec<f64> = all
            .iter()
            .filter_map(|c| match &c.design[0] {
                ("axle_ratio", Value::Number(x)) => Some(*x),
                _ => None,
            })
            .take(5)
            .collect();
        assert_eq!(ratios, vec![9.0, 9.4, 9.8, 10.2, 10.6]);
        // Candidate i decodes the same every time: enumeration can restart.
        assert_eq!(s.candidate(123), Some(all[123].clone()));
    }

    #[test]
    fn a_value_listed_twice_is_refused_but_a_coupled_group_may_repeat_one() {
        let (line, field, msg) = field_error(&FMTV.replace("[748, 844, 941]", "[748, 844, 748]"));
        assert_eq!(
            (line, field.as_str()),
            (7, "variables.motor_peak_torque_nm")
        );
        assert!(msg.contains("lists 748 twice"), "{msg}");
        let (_, field, msg) = field_error(&FMTV.replace("[7e-4, 1e-3]", "[7e-4, 0.0007]"));
        assert_eq!(
            field,
            "branch.storage_type.ultracapacitor.cell_resistance_ohm"
        );
        assert!(msg.contains("lists 0.0007 twice"), "{msg}");
        let (_, field, msg) =
            field_error(&FMTV.replace("[\"ultracapacitor\", \"nimh\"]", "[\"nimh\", \"nimh\"]"));
        assert_eq!(field, "variables.storage_type");
        assert!(msg.contains("lists nimh twice"), "{msg}");
        // Two engines with one generator size are two choices, not one twice.
        let s = parse(&FMTV.replace("[265, 285, 305]", "[265, 265, 305]")).unwrap();
        assert_eq!(s.size(), 405);
    }

    #[test]
    fn a_syntax_error_on_a_huge_line_quotes_only_an_excerpt_of_it() {
        // One line of 200 KB with a fault at its end.
        let line = format!("axle_ratio = [{}1.0,, 2.0]", "9.0, ".repeat(40_000));
        let text = FMTV.replace(
            "axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }",
            &line,
        );
        let Err(SpaceError::Syntax { message, .. }) = parse(&text) else {
            panic!("expected a syntax error");
        };
        assert!(message.len() < 2_000, "{} bytes", message.len());
        assert!(message.contains("line 6"), "{message}");
        assert!(message.contains("more characters)"), "{message}");
    }

    #[test]
    fn exclusions_remove_their_candidates() {
        let text = FMTV.replace(
            "[[tests]]\nname = \"grade60\"",
            "[[exclude]]\nstorage_type = \"nimh\"\nstorage_parallel = 1\n\n[[tests]]\nname = \"grade60\"",
        );
        let s = parse(&text).unwrap();
        // 5 x 3 x 3 NiMH candidates with one string go: 405 - 45.
        assert_eq!(s.candidates().count(), 360);
        assert_eq!(
            (s.size(), s.admitted(), s.stated_size()),
            (405, Some(360), 360)
        );
        assert_eq!(parse(FMTV).unwrap().admitted(), Some(405));
    }

    #[test]
    fn exclusions_that_leave_nothing_are_refused_naming_the_rule() {
        // The first rule removes the NiMH designs, the second the rest.
        let text = FMTV.replace(
            "[[tests]]\nname = \"grade60\"",
            "[[exclude]]\nstorage_type = \"nimh\"\n\n[[exclude]]\nstorage_type = \"ultracapacitor\"\n\n[[tests]]\nname = \"grade60\"",
        );
        let (_, field, msg) = field_error(&text);
        assert_eq!(field, "exclude[1]");
        assert!(
            msg.contains("leaves no candidate") && msg.contains("all 405 candidates"),
            "{msg}"
        );
    }

    #[test]
    fn malformed_spaces_are_refused_with_line_and_field() {
        let (line, field, msg) = field_error(&FMTV.replace(
            "motor_peak_torque_nm = [748, 844, 941]",
            "motor_torque = [748]",
        ));
        assert_eq!((line, field.as_str()), (7, "variables.motor_torque"));
        assert!(msg.contains("unknown design variable"), "{msg}");

        let (line, field, msg) = field_error(&FMTV.replace("[748, 844, 941]", "[]"));
        assert_eq!(
            (line, field.as_str(), msg.as_str()),
            (7, "variables.motor_peak_torque_nm", "has no values")
        );

        let (line, field, msg) = field_error(&FMTV.replace("step = 0.4", "step = 0.0"));
        assert_eq!((line, field.as_str()), (6, "variables.axle_ratio"));
        assert!(msg.contains("step must not be zero"), "{msg}");

        let (_, field, msg) =
            field_error(&FMTV.replace("accel.top_speed_mph:max", "accel.fuel_gal:min"));
        assert_eq!(field, "objectives.criteria");
        assert!(msg.contains("\"accel.fuel_gal\" is not a metric"), "{msg}");

        let (line, field, _) = field_error(&FMTV.replace(
            "generator_kw = [265, 285, 305]",
            "generator_kw = [265, 285]",
        ));
        assert_eq!((line, field.as_str()), (13, "coupled[0].generator_kw"));

        let (_, field, msg) =
            field_error(&FMTV.replace("grade60.can_move == 1", "grade60.can_move = 1"));
        assert_eq!(field, "objectives.constraints");
        assert!(msg.contains("write test.metric OP number"), "{msg}");

        // A syntax error gets the toml parser's line and column.
        let e = parse(&FMTV.replace("powertrain = \"series\"", "powertrain = series")).unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
    }

    /// The issue's examples of a test grade that cannot be (#15): each is
    /// refused naming the file, the line and the field.
    fn grade_error(grade: &str) -> String {
        parse(&FMTV.replace("grade_pct = 60", &format!("grade_pct = {grade}")))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_nan_grade_is_refused_naming_file_and_field() {
        assert_eq!(
            grade_error("nan"),
            "space.toml, line 21: tests[0].grade_pct: must be a finite number, got NaN"
        );
    }

    #[test]
    fn a_grade_of_1e308_is_refused_naming_file_and_field() {
        assert_eq!(
            grade_error("1e308"),
            "space.toml, line 21: tests[0].grade_pct: must be between -100 and 100 %, got 1e308"
        );
    }

    #[test]
    fn a_grade_of_minus_1e6_is_refused_naming_file_and_field() {
        assert_eq!(
            grade_error("-1e6"),
            "space.toml, line 21: tests[0].grade_pct: must be between -100 and 100 %, got -1000000"
        );
    }

    #[test]
    fn an_axle_ratio_of_0_in_a_space_is_refused_naming_file_and_field() {
        let e = parse(&FMTV.replace(
            "axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }",
            "axle_ratio = [0, 9.8]",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "space.toml, line 6: variables.axle_ratio: \
             design variable axle_ratio must be between 0.5 and 50, got 0"
        );
    }

    #[test]
    fn four_billion_storage_strings_in_a_space_are_refused() {
        let e = parse(&FMTV.replace(
            "storage_parallel = { start = 1, stop = 3, step = 1 }",
            "storage_parallel = [4000000000]",
        ))
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "space.toml, line 8: variables.storage_parallel: \
             design variable storage_parallel must be between 1 and 1000, got 4e9"
        );
    }

    #[test]
    fn dev_zero_as_a_space_file_ends_at_the_limit() {
        let e = Space::load(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: larger than the 4 MiB a space file may be"
        );
    }
}
