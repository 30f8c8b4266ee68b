//! `wholearm sweep` through the real binary: the table and map are written,
//! Parquet reads back as the CSV, reruns resume, a point that panics or
//! hangs is recorded and the rest go on, bad sweep files exit 2 naming the
//! field, and the table does not depend on the number of jobs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn wholearm(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wholearm"));
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("the binary runs")
}

/// A 2 × 2 sweep of the quick lift-only task: goal height × friction.
fn small_sweep(dir: &Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"{{"format": 1, "name": "lift", "base": "{}", {extra}
            "axes": [{{"path": "task.goal.z_m", "values": [0.2, 0.22]}},
                     {{"path": "friction", "values": [0.2, 0.3]}}]}}"#,
        data("lift_only.json").display()
    );
    let path = dir.join("sweep.json");
    std::fs::write(&path, text).unwrap();
    path
}

fn run(sweep: &Path, out: &Path, jobs: &str, env: &[(&str, &str)]) -> Output {
    let out = wholearm(
        &[
            "sweep",
            sweep.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-j",
            jobs,
        ],
        env,
    );
    assert!(
        out.status.success(),
        "sweep failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The CSV's rows with the two wall-time columns (the last two) dropped.
fn rows_without_times(csv: &str) -> Vec<String> {
    csv.lines()
        .map(|l| l.rsplitn(3, ',').nth(2).unwrap_or_default().to_string())
        .collect()
}

#[test]
fn sweep_writes_table_and_map_and_parquet_matches_csv() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = small_sweep(dir.path(), "");
    let out = dir.path().join("out");
    run(&sweep, &out, "2", &[]);
    for f in [
        "results.csv",
        "results.parquet",
        "map.html",
        "map_feasibility.svg",
        "map_cost.svg",
        "points.jsonl",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5, "header and 4 points:\n{csv}");
    assert!(lines[0].starts_with("index,task.goal.z_m,friction,status,feasible,cost,passed,reached"));
    // lift_only is planned and verified at every point of this small grid.
    for (i, line) in lines[1..].iter().enumerate() {
        assert!(line.starts_with(&format!("{i},")), "rows in point order: {line}");
        assert!(line.contains(",planned,true,"), "point {i}: {line}");
    }
    // Parquet: same rows, same values as the CSV.
    let reader = SerializedFileReader::new(std::fs::File::open(out.join("results.parquet")).unwrap()).unwrap();
    assert_eq!(reader.metadata().file_metadata().num_rows(), 4);
    let header: Vec<&str> = lines[0].split(',').collect();
    for (i, row) in reader.get_row_iter(None).unwrap().enumerate() {
        let row = row.unwrap();
        let csv_cells: Vec<&str> = lines[i + 1].split(',').collect();
        for (j, (name, field)) in row.get_column_iter().enumerate() {
            assert_eq!(name, header[j]);
            let text = match field {
                Field::Long(v) => v.to_string(),
                Field::Double(v) => v.to_string(),
                Field::Bool(v) => v.to_string(),
                Field::Str(v) => v.clone(),
                Field::Null => String::new(),
                other => panic!("unexpected Parquet field {other:?}"),
            };
            if !text.contains(',') {
                assert_eq!(text, csv_cells[j], "row {i}, column {name}");
            }
        }
    }
    let html = std::fs::read_to_string(out.join("map.html")).unwrap();
    assert!(html.contains("4 points; 4 verified"), "{html}");
}

#[test]
fn rerun_resumes_and_jobs_do_not_change_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = small_sweep(dir.path(), "");
    let out = dir.path().join("out");
    run(&sweep, &out, "1", &[]);
    let first = std::fs::read_to_string(out.join("results.csv")).unwrap();
    // A rerun runs nothing and writes the same bytes.
    let again = run(&sweep, &out, "2", &[]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("4 already done"));
    assert_eq!(std::fs::read_to_string(out.join("results.csv")).unwrap(), first);
    // An interrupted run: one point missing, one journal line cut short.
    let journal = std::fs::read_to_string(out.join("points.jsonl")).unwrap();
    let lines: Vec<&str> = journal.lines().collect();
    let cut = format!("{}\n{}\n{}", lines[0], lines[1], &lines[2][..lines[2].len() / 2]);
    std::fs::write(out.join("points.jsonl"), cut).unwrap();
    let resumed = run(&sweep, &out, "2", &[]);
    assert!(
        String::from_utf8_lossy(&resumed.stderr).contains("2 already done"),
        "{resumed:?}"
    );
    let after = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(
        rows_without_times(&after),
        rows_without_times(&first),
        "same table with 1 and 2 jobs, resumed"
    );
}

#[test]
fn a_point_that_panics_or_hangs_is_recorded_and_the_rest_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = small_sweep(dir.path(), r#""point_time_limit_s": 20,"#);
    let out = dir.path().join("out");
    run(&sweep, &out, "2", &[("WHOLEARM_SWEEP_FAULT", "panic:1")]);
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(
        rows[1].contains(",panicked,false,") && rows[1].contains("injected fault at point 1"),
        "{}",
        rows[1]
    );
    assert!(
        rows[0].contains(",planned,true,") && rows[2].contains(",planned,true,"),
        "{csv}"
    );

    // The hung point never ends; the limit only has to exceed an honest
    // point's planning time with room for a loaded machine.
    let sweep = small_sweep(dir.path(), r#""point_time_limit_s": 5,"#);
    let out = dir.path().join("out_hang");
    run(&sweep, &out, "2", &[("WHOLEARM_SWEEP_FAULT", "hang:2")]);
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(rows[2].contains(",timed_out,false,"), "{}", rows[2]);
    assert!(rows[3].contains(",planned,true,"), "{csv}");
}

#[test]
fn bad_sweep_files_exit_2_naming_the_field_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            r#"{"format": 1, "axes": [{"path": "frition", "values": [0.2]}]}"#,
            "axes[0].path",
        ),
        (
            r#"{"format": 1, "axes": [{"path": "friction", "values": []}]}"#,
            "axes[0].values",
        ),
        (
            r#"{"format": 1, "axes": [{"path": "friction", "values": [0.2]}], "jobs": 3}"#,
            "jobs",
        ),
        (
            r#"{"format": 1, "axes": [{"path": "friction", "values": [NaN]}]}"#,
            "line 1",
        ),
        (
            r#"{"format": 1, "base": "nope.json", "axes": [{"path": "friction", "values": [0.2]}]}"#,
            "base",
        ),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.json"));
        std::fs::write(&path, text).unwrap();
        let out = dir.path().join(format!("out{i}"));
        let o = wholearm(&["sweep", path.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{text}: {stderr}");
        assert!(stderr.contains(field), "{text}: expected {field} in {stderr}");
        assert!(!out.exists(), "{text}: wrote {}", out.display());
    }
    // A folder that holds another sweep's results is not overwritten.
    let sweep = small_sweep(dir.path(), "");
    let out = dir.path().join("taken");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("sweep.json"), r#"{"digest": "0", "points": 1, "axes": []}"#).unwrap();
    let o = wholearm(&["sweep", sweep.to_str().unwrap(), "--out", out.to_str().unwrap()], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("another sweep"));
    assert!(!out.join("results.csv").exists());
}
