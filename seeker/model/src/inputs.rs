//! Reading the user's files: vehicle descriptions, engine and machine maps
//! and drive cycles. Every error names the file and, where it can, the line and field,
//! so that a user can go straight to the mistake.

use std::path::{Path, PathBuf};

use sim_core::engine::{Engine, EngineMapData};
use sim_core::machine::{MachineMapData, check_generator_map, check_motor_map};
use sim_core::spec::{MachineMaps, TruckSpec};

use crate::files::{Disk, Files, Kind};
pub use crate::parse::{InputError, parse_toml};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycle_io::load_cycle;
    use sim_core::terrain::{Terrain, terrain_by_name};

    fn road() -> Terrain {
        terrain_by_name("hard_road").expect("built-in terrain")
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
