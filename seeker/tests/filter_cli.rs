//! The `seeker filter` command end to end: a small CSV through the real binary, checking the
//! kept rows, the counts, and the error lines for a NaN, an unknown column and a short row.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// A scratch directory unique to this test process and test name.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("seeker-filter-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn seeker(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_seeker"))
        .args(args)
        .output()
        .unwrap()
}

/// b dominates a (less fuel, same speed) and c (less fuel, faster); d is identical to b, so
/// both stay; e trades fuel for speed; f beats everyone but cannot move on the 60 % grade.
const POINTS: &str = "\
id,fuel_gal,top_speed_mph,can_move_60pct,note
a,10,60,1,base
b,9,60,1,\"better fuel, same speed\"
c,9.5,59,1,worse
d,9,60,1,twin of b
e,12,70,1,fast
f,5,80,0,stuck on the grade
";

#[test]
fn keeps_the_non_dominated_feasible_rows_in_input_order() {
    let dir = scratch("ok");
    let input = dir.join("points.csv");
    let output = dir.join("front.csv");
    std::fs::write(&input, POINTS).unwrap();
    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min,top_speed_mph:max",
        "--constraint",
        "can_move_60pct==1",
        "--output",
        output.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "read 6 candidates, 1 rejected by constraints, 3 kept (non-dominated)"
    );
    assert_eq!(
        std::fs::read_to_string(&output).unwrap(),
        "id,fuel_gal,top_speed_mph,can_move_60pct,note\n\
         b,9,60,1,\"better fuel, same speed\"\n\
         d,9,60,1,twin of b\n\
         e,12,70,1,fast\n"
    );

    // Without the constraint, f (5 gal, 80 mph) dominates every other row.
    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min,top_speed_mph:max",
    ]);
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        "id,fuel_gal,top_speed_mph,can_move_60pct,note\nf,5,80,0,stuck on the grade\n"
    );
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("read 6 candidates, 0 rejected by constraints, 1 kept")
    );
}

#[test]
fn epsilon_keeps_the_nearly_optimal_rows() {
    // With 1 gal of tolerance, b (9 gal, 60 mph) discards a row only when it is at least 1 gal
    // worse and no faster, and worse by more than that somewhere: a (10 gal, 60 mph) is exactly
    // 1 gal worse at equal speed, and c (9.5 gal) only 0.5 gal worse, so both are kept now.
    let dir = scratch("eps");
    let input = dir.join("points.csv");
    std::fs::write(&input, POINTS).unwrap();
    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min,top_speed_mph:max",
        "--constraint",
        "can_move_60pct==1",
        "--epsilon",
        "fuel_gal=1",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ids: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect();
    assert_eq!(ids, ["a", "b", "c", "d", "e"]);
}

#[test]
fn a_nan_is_an_error_with_its_line_and_column() {
    let dir = scratch("nan");
    let input = dir.join("points.csv");
    std::fs::write(&input, POINTS.replace("c,9.5,59", "c,NaN,59")).unwrap();
    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min,top_speed_mph:max",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    // Header on line 1, a on 2, b on 3, c on 4.
    assert!(
        err.contains("line 4: candidate c: fuel_gal is NaN"),
        "{err}"
    );
}

#[test]
fn an_unknown_column_is_an_error_naming_it() {
    let dir = scratch("col");
    let input = dir.join("points.csv");
    std::fs::write(&input, POINTS).unwrap();
    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min,range_mi:max",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 1: unknown column range_mi"), "{err}");
}

#[test]
fn a_malformed_row_or_constraint_is_an_error() {
    let dir = scratch("bad");
    let input = dir.join("points.csv");
    std::fs::write(&input, POINTS.replace("e,12,70,1,fast", "e,12,70")).unwrap();
    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min,top_speed_mph:max",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("line 6: 3 fields where the header has 5"),
        "{err}"
    );

    let out = seeker(&[
        "filter",
        "--input",
        input.to_str().unwrap(),
        "--criteria",
        "fuel_gal:min",
        "--constraint",
        "can_move_60pct=1",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("operator \"=\""));
}

#[test]
fn an_endless_input_is_refused_at_the_line_bound() {
    // /dev/zero has no line end: read whole, it would grow until killed.
    let out = seeker(&["filter", "--input", "/dev/zero", "--criteria", "x:min"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        stderr.trim(),
        "error: cannot read --input /dev/zero: a line longer than 1 MiB",
        "{stderr}"
    );
}
