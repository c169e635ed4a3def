//! Reading the user's files: vehicle descriptions, engine and machine maps
//! and drive cycles. Every error names the file and, where it can, the line and field,
//! so that a user can go straight to the mistake.

use std::path::{Path, PathBuf};

use sim_core::cycle::Cycle;
use sim_core::engine::{Engine, EngineMapData};
use sim_core::machine::{MachineMapData, check_generator_map, check_motor_map};
use sim_core::spec::{MachineMaps, TruckSpec};
use sim_core::terrain::{Terrain, terrain_by_name};

use crate::files::{Disk, Files, Kind};

/// An input file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}, line {line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {error}")]
    Param {
        path: PathBuf,
        error: sim_core::ParamError,
    },
}

/// Parses TOML into `T`; the toml crate's message already carries the line,
/// column and key.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<T, InputError> {
    toml::from_str(text).map_err(|e| InputError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// A vehicle file and the engine it names, ready to build powertrains from.
#[derive(Debug, Clone)]
pub struct TruckFile {
    pub path: PathBuf,
    pub spec: TruckSpec,
    /// The base engine: the default model, or the file's tabulated map.
    pub base_engine: Engine,
    /// The machine maps `[series] motor_map_file` and `generator_map_file`
    /// name, checked; `None` where the file names none.
    pub machine_maps: MachineMaps,
    /// The file as a TOML table, to tell which keys it set and which
    /// defaults applied ([`crate::assumptions`]).
    pub raw: toml::Table,
}

pub fn load_truck(path: &Path) -> Result<TruckFile, InputError> {
    load_truck_from(&Disk, path)
}

pub fn load_truck_from(files: &dyn Files, path: &Path) -> Result<TruckFile, InputError> {
    let text = files.read(path, Kind::VEHICLE)?;
    let raw: toml::Table = parse_toml(path, &text)?;
    // The ranges first, so that `axle_ratio = 0` or four billion motors is
    // refused here, naming the field, and not when a design is built.
    crate::ranges::check_vehicle(&raw).map_err(|message| InputError::Parse {
        path: path.to_path_buf(),
        message,
    })?;
    let spec: TruckSpec = parse_toml(path, &text)?;
    // A map path is relative to the vehicle file that names it.
    let beside = |map: &str| path.parent().unwrap_or(Path::new(".")).join(map);
    let base_engine = match &spec.engine.map_file {
        None => Engine::default_diesel(),
        Some(map) => load_engine_map_from(files, &beside(map))?,
    };
    let motor = match &spec.series.motor_map_file {
        None => None,
        Some(map) => Some(load_machine_map_from(files, &beside(map), check_motor_map)?),
    };
    let generator = match &spec.series.generator_map_file {
        None => None,
        Some(map) => Some(load_machine_map_from(
            files,
            &beside(map),
            check_generator_map,
        )?),
    };
    Ok(TruckFile {
        path: path.to_path_buf(),
        spec,
        base_engine,
        machine_maps: MachineMaps { motor, generator },
        raw,
    })
}

pub fn load_engine_map(path: &Path) -> Result<Engine, InputError> {
    load_engine_map_from(&Disk, path)
}

pub fn load_engine_map_from(files: &dyn Files, path: &Path) -> Result<Engine, InputError> {
    let data: EngineMapData = parse_toml(path, &files.read(path, Kind::ENGINE_MAP)?)?;
    Engine::from_map_data(&data).map_err(|error| InputError::Param {
        path: path.to_path_buf(),
        error,
    })
}

/// Reads a machine map and checks it with `check` (the motor's or the
/// generator's convention), so that a bad map is refused when the vehicle
/// is read, naming the map file and its field, not later per design.
pub fn load_machine_map_from(
    files: &dyn Files,
    path: &Path,
    check: fn(&MachineMapData) -> Result<(), sim_core::ParamError>,
) -> Result<MachineMapData, InputError> {
    let data: MachineMapData = parse_toml(path, &files.read(path, Kind::MACHINE_MAP)?)?;
    check(&data).map_err(|error| InputError::Param {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(data)
}

/// Reads a cycle CSV: `time_s,speed_mps,grade_pct[,terrain]`, a header line
/// first, or a distance-based `distance_m,speed_mps,grade_pct[,stop_s]` one
/// (see [`crate::cycle_io::parse_distance_cycle`]). The optional terrain
/// column names one of the built-in terrains; without it the whole cycle
/// runs on `default_terrain`.
pub fn load_cycle(path: &Path, default_terrain: &Terrain) -> Result<Cycle, InputError> {
    load_cycle_from(&Disk, path, default_terrain)
}

pub fn load_cycle_from(
    files: &dyn Files,
    path: &Path,
    default_terrain: &Terrain,
) -> Result<Cycle, InputError> {
    let text = files.read(path, Kind::CYCLE)?;
    parse_cycle(path, &text, default_terrain)
}

pub fn parse_cycle(
    path: &Path,
    text: &str,
    default_terrain: &Terrain,
) -> Result<Cycle, InputError> {
    let line_err = |line: usize, message: String| InputError::Line {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate();
    let (_, header) = lines.next().ok_or_else(|| {
        line_err(
            1,
            "the file is empty; expected a header time_s,speed_mps,grade_pct".into(),
        )
    })?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols.first() == Some(&"distance_m") {
        // A distance-based cycle, converted to time-based on reading.
        return crate::cycle_io::parse_distance_cycle(path, text, default_terrain);
    }
    let has_terrain = match cols.as_slice() {
        ["time_s", "speed_mps", "grade_pct"] => false,
        ["time_s", "speed_mps", "grade_pct", "terrain"] => true,
        _ => {
            return Err(line_err(
                1,
                format!("expected the header time_s,speed_mps,grade_pct[,terrain], got {header:?}"),
            ));
        }
    };
    let (mut t, mut v, mut g, mut ti) = (vec![], vec![], vec![], vec![]);
    // The file line of each sample, to turn a sample index back into a line.
    let mut sample_lines = vec![];
    let mut terrains: Vec<Terrain> = vec![];
    for row in csv_rows(path, lines, &cols) {
        let row = row?;
        let line = row.line;
        let fields = &row.fields;
        let num = |k: usize| row.number(k);
        sample_lines.push(line);
        t.push(num(0)?);
        v.push(num(1)?);
        g.push(num(2)?);
        if has_terrain {
            let name = fields[3];
            let k = match terrains.iter().position(|x| x.name == name) {
                Some(k) => k,
                None => {
                    let terrain = terrain_by_name(name)
                        .ok_or_else(|| line_err(line, format!("unknown terrain {name:?}")))?;
                    terrains.push(terrain);
                    terrains.len() - 1
                }
            };
            ti.push(k as u16);
        }
    }
    if !has_terrain {
        ti = vec![0; t.len()];
        terrains.push(default_terrain.clone());
    }
    Cycle::with_terrains(t, v, g, ti, terrains).map_err(|e| {
        // Cycle errors name a sample index: turn it back into a line.
        match sample_index(&e.field).and_then(|k| sample_lines.get(k)) {
            Some(&line) => line_err(line, format!("{}: {}", column_of(&e.field), e.reason)),
            None => InputError::Param {
                path: path.to_path_buf(),
                error: e,
            },
        }
    })
}

fn sample_index(field: &str) -> Option<usize> {
    let open = field.rfind('[')?;
    field[open + 1..field.len().checked_sub(1)?].parse().ok()
}

fn column_of(field: &str) -> &str {
    let end = field.find('[').unwrap_or(field.len());
    field[..end].trim_start_matches("cycle.")
}

/// One data row of a small CSV file: its line number and trimmed fields.
pub(crate) struct CsvRow<'a> {
    path: &'a Path,
    cols: &'a [&'a str],
    pub line: usize,
    pub fields: Vec<&'a str>,
}

impl CsvRow<'_> {
    /// Field `k` as a finite number within its column's physical range
    /// ([`crate::ranges::cycle_column`]); the error names the line and
    /// column.
    pub fn number(&self, k: usize) -> Result<f64, InputError> {
        let err = |message: String| InputError::Line {
            path: self.path.to_path_buf(),
            line: self.line,
            message,
        };
        let x: f64 = self.fields[k].parse().map_err(|_| {
            err(format!(
                "{} is not a number: {:?}",
                self.cols[k], self.fields[k]
            ))
        })?;
        if !x.is_finite() {
            return Err(err(format!(
                "{} must be finite, got {}",
                self.cols[k], self.fields[k]
            )));
        }
        match crate::ranges::cycle_column(self.cols[k]) {
            Some(range) => range
                .check(x)
                .map_err(|m| err(format!("{} {m}", self.cols[k]))),
            None => Ok(x),
        }
    }
}

/// The data rows after the header (`lines` numbered from 0), skipping blank
/// lines and refusing a row whose field count differs from the header's.
pub(crate) fn csv_rows<'a>(
    path: &'a Path,
    lines: impl Iterator<Item = (usize, &'a str)> + 'a,
    cols: &'a [&'a str],
) -> impl Iterator<Item = Result<CsvRow<'a>, InputError>> + 'a {
    lines.filter_map(move |(i, raw)| {
        let raw = raw.trim();
        if raw.is_empty() {
            return None;
        }
        let line = i + 1;
        let fields: Vec<&str> = raw.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Some(Err(InputError::Line {
                path: path.to_path_buf(),
                line,
                message: format!("expected {} fields, got {}", cols.len(), fields.len()),
            }));
        }
        Some(Ok(CsvRow {
            path,
            cols,
            line,
            fields,
        }))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn road() -> Terrain {
        terrain_by_name("hard_road").expect("built-in terrain")
    }

    #[test]
    fn a_nan_in_a_cycle_is_refused_with_its_line() {
        let text = "time_s,speed_mps,grade_pct\n0,0,0\n1,NaN,0\n";
        let e = parse_cycle(Path::new("c.csv"), text, &road()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.csv, line 3: speed_mps must be finite, got NaN"
        );
    }

    #[test]
    fn time_that_goes_backwards_is_refused_with_its_line() {
        let text = "time_s,speed_mps,grade_pct\n0,0,0\n2,1,0\n1,1,0\n";
        let e = parse_cycle(Path::new("c.csv"), text, &road()).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("c.csv, line 4: time_s: time must be strictly increasing"),
            "{e}"
        );
    }

    #[test]
    fn a_wrong_header_and_short_rows_are_refused() {
        let e = parse_cycle(Path::new("c.csv"), "t,v\n0,0\n", &road()).unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = parse_cycle(
            Path::new("c.csv"),
            "time_s,speed_mps,grade_pct\n0,0\n",
            &road(),
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "c.csv, line 2: expected 3 fields, got 2");
    }

    #[test]
    fn a_terrain_column_names_built_in_terrains() {
        let text = "time_s,speed_mps,grade_pct,terrain\n0,0,0,hard_road\n1,1,0,secondary_mud\n2,1,0,hard_road\n";
        let c = parse_cycle(Path::new("c.csv"), text, &road()).unwrap();
        assert_eq!(c.terrains().len(), 2);
        assert_eq!(c.terrain_index(), &[0, 1, 0]);
        let e = parse_cycle(
            Path::new("c.csv"),
            "time_s,speed_mps,grade_pct,terrain\n0,0,0,moon\n",
            &road(),
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "c.csv, line 2: unknown terrain \"moon\"");
    }

    #[test]
    fn a_cycle_speed_of_1e308_is_refused_naming_file_line_and_column() {
        let text = "time_s,speed_mps,grade_pct\n0,0,0\n1,1e308,0\n";
        let e = parse_cycle(Path::new("c.csv"), text, &road()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.csv, line 3: speed_mps must be between 0 and 60 m/s, got 1e308"
        );
    }

    /// The FMTV vehicle file with one line replaced, written to a fresh
    /// temporary folder, and the error loading it gives.
    fn vehicle_error(from: &str, to: &str) -> (PathBuf, String) {
        let text = include_str!("../../../examples/fmtv.toml");
        assert!(text.contains(from), "{from}");
        let dir = std::env::temp_dir().join(format!(
            "seeker-vehicle-{}-{}",
            std::process::id(),
            to.len()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("v.toml");
        std::fs::write(&path, text.replace(from, to)).unwrap();
        let e = load_truck(&path).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        (path, e)
    }

    #[test]
    fn an_axle_ratio_of_0_in_a_vehicle_file_is_refused_naming_file_and_field() {
        let (path, e) = vehicle_error("axle_ratio = 9.8", "axle_ratio = 0.0");
        assert_eq!(
            e,
            format!(
                "{}: series.axle_ratio must be between 0.5 and 50, got 0",
                path.display()
            )
        );
    }

    #[test]
    fn four_billion_motors_are_refused_naming_file_and_field() {
        let (path, e) = vehicle_error("motor_count = 3", "motor_count = 4000000000");
        assert_eq!(
            e,
            format!(
                "{}: series.motor_count must be between 1 and 64, got 4e9",
                path.display()
            )
        );
    }

    #[test]
    fn a_nan_in_a_vehicle_file_is_refused_naming_file_and_field() {
        let (path, e) = vehicle_error("curb_mass_kg = 11280.0", "curb_mass_kg = nan");
        assert_eq!(
            e,
            format!(
                "{}: vehicle.curb_mass_kg must be a finite number, got NaN",
                path.display()
            )
        );
    }

    #[test]
    fn dev_zero_as_a_vehicle_or_cycle_file_ends_at_the_limit() {
        let e = load_truck(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: larger than the 4 MiB a vehicle file may be"
        );
        let e = load_cycle(Path::new("/dev/zero"), &road()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: larger than the 64 MiB a cycle file may be"
        );
    }
}
