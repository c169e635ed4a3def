//! Cycle files beyond the plain time-based CSV: distance-based cycles as
//! heavy-duty regulators publish them (converted to time-based on reading),
//! the time-based CSV with a terrain column that `seeker cycle` writes, the
//! mission-profile TOML, and a folder of measured cycles read as micro-trips.
//! Every reading error names the file and, where there is one, the line.

use std::fmt::Write as _;
use std::path::Path;

use sim_core::cycle::Cycle;
use sim_core::mission::{MicroTrip, MissionProfile, split_micro_trips};
use sim_core::terrain::{Terrain, terrain_by_name};

use crate::files::{Disk, Files, Kind};
use crate::parse::{InputError, csv_header, csv_rows, parse_toml};

/// Parses a distance-based cycle, `distance_m,speed_mps,grade_pct[,stop_s]`
/// with a header line, into a time-based cycle on `terrain`.
///
/// Between two rows the speed is taken to change at constant acceleration,
/// so a stretch of `ds` metres from `v0` to `v1` takes `2 ds / (v0 + v1)`
/// seconds; that is the rule under which the trapezoidal distance of the
/// time-based samples gives back every stretch exactly. A row with
/// `stop_s` > 0 (speed 0 there) holds the truck at rest for that long, as
/// the stop column of distance-based regulatory cycles does.
pub fn parse_distance_cycle(
    path: &Path,
    text: &str,
    terrain: &Terrain,
) -> Result<Cycle, InputError> {
    let line_err = |line: usize, message: String| InputError::Line {
        path: path.to_path_buf(),
        line,
        message,
    };
    let (header_line, header, records) = csv_header(path, text)?.ok_or_else(|| {
        line_err(
            1,
            "the file is empty; expected a header distance_m,speed_mps,grade_pct".into(),
        )
    })?;
    let cols: Vec<&str> = header.iter().map(String::as_str).collect();
    let has_stop = match cols.as_slice() {
        ["distance_m", "speed_mps", "grade_pct"] => false,
        ["distance_m", "speed_mps", "grade_pct", "stop_s"] => true,
        _ => {
            return Err(line_err(
                header_line,
                format!(
                    "expected the header distance_m,speed_mps,grade_pct[,stop_s], got {:?}",
                    header.join(",")
                ),
            ));
        }
    };
    let (mut t, mut v, mut g) = (vec![], vec![], vec![]);
    // The previous row's distance and speed.
    let mut prev: Option<(f64, f64)> = None;
    for row in csv_rows(path, records, &cols) {
        let row = row?;
        let line = row.line;
        let num = |k: usize| row.number(k);
        let (x, speed, grade) = (num(0)?, num(1)?, num(2)?);
        let stop = if has_stop { num(3)? } else { 0.0 };
        // The signs and ranges of speed, grade and stop are checked as the
        // numbers are read (`CsvRow::number`).
        if stop > 0.0 && speed > 0.0 {
            return Err(line_err(
                line,
                format!("a stop of {stop} s needs speed 0, got {speed} m/s"),
            ));
        }
        let time = match prev {
            None => 0.0,
            Some((x0, v0)) => {
                let ds = x - x0;
                if ds <= 0.0 {
                    return Err(line_err(
                        line,
                        format!("distance must be strictly increasing, but {x} follows {x0}"),
                    ));
                }
                if v0 + speed <= 0.0 {
                    return Err(line_err(
                        line,
                        format!(
                            "the {ds} m from {x0} m are at speed 0 at both ends and can never be covered"
                        ),
                    ));
                }
                t.last().copied().unwrap_or(0.0) + 2.0 * ds / (v0 + speed)
            }
        };
        t.push(time);
        v.push(speed);
        g.push(grade);
        if stop > 0.0 {
            t.push(time + stop);
            v.push(0.0);
            g.push(grade);
        }
        prev = Some((x, speed));
    }
    Cycle::new(t, v, g, terrain.clone()).map_err(|source| InputError::Param {
        path: path.to_path_buf(),
        error: source,
    })
}

/// The time-based CSV with the terrain of each sample, which
/// [`parse_cycle`] reads back.
pub fn cycle_csv(cycle: &Cycle) -> String {
    let mut out = String::from("time_s,speed_mps,grade_pct,terrain\n");
    let names: Vec<&str> = cycle.terrains().iter().map(|t| t.name.as_str()).collect();
    for k in 0..cycle.len() {
        let name = names
            .get(cycle.terrain_index()[k] as usize)
            .copied()
            .unwrap_or("hard_road");
        // Rust prints the shortest text that reads back to the same f64, so
        // the file round-trips exactly.
        let _ = writeln!(
            out,
            "{},{},{},{}",
            cycle.time_s()[k],
            cycle.speed_mps()[k],
            cycle.grade()[k] * 100.0,
            name
        );
    }
    out
}

/// Reads a mission profile TOML (`[[segment]]` tables of `terrain` and
/// `share`), validated.
pub fn load_mission(path: &Path) -> Result<MissionProfile, InputError> {
    load_mission_from(&Disk, path)
}

pub fn load_mission_from(files: &dyn Files, path: &Path) -> Result<MissionProfile, InputError> {
    parse_toml(path, &files.read(path, Kind::MISSION)?)
}

/// Reads every `*.csv` cycle in `dir` (in file-name order, so that a seed
/// always picks the same trips) and splits each into micro-trips.
pub fn load_micro_trips(dir: &Path) -> Result<Vec<MicroTrip>, InputError> {
    load_micro_trips_from(&Disk, dir)
}

pub fn load_micro_trips_from(source: &dyn Files, dir: &Path) -> Result<Vec<MicroTrip>, InputError> {
    let files = source.csv_in(dir)?;
    if files.is_empty() {
        return Err(InputError::Parse {
            path: dir.to_path_buf(),
            message: "holds no .csv cycle files to cut micro-trips from".into(),
        });
    }
    // The terrain of a measured cycle does not matter here: only its speed
    // and grade are kept.
    let road = terrain_by_name("hard_road").ok_or_else(|| InputError::Parse {
        path: dir.to_path_buf(),
        message: "the built-in hard_road terrain is missing".into(),
    })?;
    let mut trips = vec![];
    for file in &files {
        let cycle = load_cycle_from(source, file, &road)?;
        let name = file.file_stem().map_or_else(
            || file.display().to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        let grade_pct: Vec<f64> = cycle.grade().iter().map(|g| g * 100.0).collect();
        trips.extend(split_micro_trips(
            &name,
            cycle.time_s(),
            cycle.speed_mps(),
            &grade_pct,
        ));
    }
    if trips.is_empty() {
        return Err(InputError::Parse {
            path: dir.to_path_buf(),
            message: "no cycle here stops and moves off again, so there are no micro-trips".into(),
        });
    }
    Ok(trips)
}

/// Reads a cycle CSV: `time_s,speed_mps,grade_pct[,terrain]`, a header line
/// first, or a distance-based `distance_m,speed_mps,grade_pct[,stop_s]` one
/// (see [`parse_distance_cycle`]). The optional terrain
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
    let (header_line, header, records) = csv_header(path, text)?.ok_or_else(|| {
        line_err(
            1,
            "the file is empty; expected a header time_s,speed_mps,grade_pct".into(),
        )
    })?;
    let cols: Vec<&str> = header.iter().map(String::as_str).collect();
    if cols.first() == Some(&"distance_m") {
        // A distance-based cycle, converted to time-based on reading.
        return parse_distance_cycle(path, text, default_terrain);
    }
    let has_terrain = match cols.as_slice() {
        ["time_s", "speed_mps", "grade_pct"] => false,
        ["time_s", "speed_mps", "grade_pct", "terrain"] => true,
        _ => {
            return Err(line_err(
                header_line,
                format!(
                    "expected the header time_s,speed_mps,grade_pct[,terrain], got {:?}",
                    header.join(",")
                ),
            ));
        }
    };
    let (mut t, mut v, mut g, mut ti) = (vec![], vec![], vec![], vec![]);
    // The file line of each sample, to turn a sample index back into a line.
    let mut sample_lines = vec![];
    let mut terrains: Vec<Terrain> = vec![];
    for row in csv_rows(path, records, &cols) {
        let row = row?;
        let line = row.line;
        let fields = &row.fields;
        let num = |k: usize| row.number(k);
        sample_lines.push(line);
        t.push(num(0)?);
        v.push(num(1)?);
        g.push(num(2)?);
        if has_terrain {
            let name = &fields[3];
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

#[cfg(test)]
mod tests {
    use super::*;

    fn road() -> Terrain {
        terrain_by_name("hard_road").expect("built-in terrain")
    }

    #[test]
    fn constant_speed_takes_distance_over_speed() {
        // 1000 m at 12.5 m/s: 1000 / 12.5 = 80 s, 12.5 m/s throughout.
        let text = "distance_m,speed_mps,grade_pct\n0,12.5,0\n400,12.5,1.5\n1000,12.5,0\n";
        let c = parse_distance_cycle(Path::new("d.csv"), text, &road()).unwrap();
        assert_eq!(c.time_s(), &[0.0, 32.0, 80.0]);
        assert!((c.duration_s() - 80.0).abs() < 1e-12);
        assert!((c.distance_m() - 1000.0).abs() < 1e-9);
        assert!((c.grade()[1] - 0.015).abs() < 1e-15);
    }

    #[test]
    fn acceleration_and_stops_convert_in_closed_form() {
        // From rest to 10 m/s over 50 m at constant acceleration:
        // t = 2 × 50 / (0 + 10) = 10 s (a = 1 m/s², ½ a t² = 50 m). Then 100 m
        // at 10 m/s (10 s), down to rest over 25 m (2 × 25 / 10 = 5 s), a
        // 30 s stop, and off again to 5 m/s over 10 m (2 × 10 / 5 = 4 s).
        let text = "distance_m,speed_mps,grade_pct,stop_s\n\
                    0,0,0,0\n50,10,0,0\n150,10,0,0\n175,0,0,30\n185,5,0,0\n";
        let c = parse_distance_cycle(Path::new("d.csv"), text, &road()).unwrap();
        assert_eq!(c.time_s(), &[0.0, 10.0, 20.0, 25.0, 55.0, 59.0]);
        assert_eq!(c.speed_mps(), &[0.0, 10.0, 10.0, 0.0, 0.0, 5.0]);
        assert!((c.distance_m() - 185.0).abs() < 1e-9);
    }

    #[test]
    fn malformed_distance_files_name_the_line() {
        let bad = |text: &str| {
            parse_distance_cycle(Path::new("d.csv"), text, &road())
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            bad("distance_m,speed_mps,grade_pct\n0,1,0\n10,x,0\n"),
            "d.csv, line 3: speed_mps is not a number: \"x\""
        );
        assert_eq!(
            bad("distance_m,speed_mps,grade_pct\n0,1,0\n10,1,0\n10,1,0\n"),
            "d.csv, line 4: distance must be strictly increasing, but 10 follows 10"
        );
        assert_eq!(
            bad("distance_m,speed_mps,grade_pct\n0,0,0\n\n5,0,0\n"),
            "d.csv, line 4: the 5 m from 0 m are at speed 0 at both ends and can never be covered"
        );
        assert_eq!(
            bad("distance_m,speed_mps,grade_pct,stop_s\n0,2,0,10\n"),
            "d.csv, line 2: a stop of 10 s needs speed 0, got 2 m/s"
        );
        assert_eq!(
            bad("distance_m,speed_mps,grade_pct\n0,1\n"),
            "d.csv, line 2: expected 3 fields, got 2"
        );
        assert!(
            bad("distance_m,speed_mps\n0,1\n").starts_with("d.csv, line 1: expected the header")
        );
        assert!(bad("").starts_with("d.csv, line 1: the file is empty"));
        assert_eq!(
            bad("distance_m,speed_mps,grade_pct\n0,1,0\n5,-1,0\n"),
            "d.csv, line 3: speed_mps must be zero or more, got -1"
        );
    }

    #[test]
    fn the_time_reader_takes_distance_files_too() {
        let text = "distance_m,speed_mps,grade_pct\n0,10,0\n100,10,0\n";
        let c = parse_cycle(Path::new("d.csv"), text, &road()).unwrap();
        assert_eq!(c.time_s(), &[0.0, 10.0]);
    }

    #[test]
    fn written_cycles_read_back_exactly_with_their_terrains() {
        let mud = terrain_by_name("secondary_mud").unwrap();
        let c = Cycle::with_terrains(
            vec![0.0, 1.0, 2.5],
            vec![0.0, 1.0 / 3.0, 0.0],
            vec![0.0, 7.1, -2.0],
            vec![0, 1, 1],
            vec![road(), mud],
        )
        .unwrap();
        let text = cycle_csv(&c);
        assert!(text.starts_with("time_s,speed_mps,grade_pct,terrain\n0,0,0,hard_road\n"));
        let back = parse_cycle(Path::new("c.csv"), &text, &road()).unwrap();
        assert_eq!(back.time_s(), c.time_s());
        assert_eq!(back.speed_mps(), c.speed_mps());
        assert_eq!(back.terrain_index(), c.terrain_index());
        for (a, b) in back.grade().iter().zip(c.grade()) {
            assert!((a - b).abs() < 1e-15);
        }
        assert_eq!(back.terrains()[1].name, "secondary_mud");
    }

    #[test]
    fn dev_zero_as_a_mission_profile_ends_at_the_limit() {
        let e = load_mission(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: larger than the 4 MiB a mission profile may be"
        );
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

    #[test]
    fn a_spreadsheet_export_reads_as_the_plain_file() {
        // Excel writes "CSV UTF-8" with a byte-order mark and CRLF line
        // ends, and may quote any field.
        let plain = "time_s,speed_mps,grade_pct\n0,0,0\n1,1.5,0\n2,3,1\n";
        let excel = "\u{feff}time_s,speed_mps,grade_pct\r\n0,0,0\r\n\"1\",\"1.5\",0\r\n2,3,1\r\n";
        let a = parse_cycle(Path::new("a.csv"), plain, &road()).unwrap();
        let b = parse_cycle(Path::new("b.csv"), excel, &road()).unwrap();
        assert_eq!(a.speed_mps(), b.speed_mps());
        assert_eq!(a.len(), 3);
        // Line numbers still count from the header, CRLF or not.
        let e = parse_cycle(
            Path::new("b.csv"),
            "\u{feff}time_s,speed_mps,grade_pct\r\n0,0,0\r\n1,x,0\r\n",
            &road(),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "b.csv, line 3: speed_mps is not a number: \"x\""
        );
        // Old Mac line ends (CR alone) and a blank CRLF line count too.
        let e = parse_cycle(
            Path::new("c.csv"),
            "time_s,speed_mps,grade_pct\r0,0,0\r\r\n1,x,0\r",
            &road(),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.csv, line 4: speed_mps is not a number: \"x\""
        );
    }
}
