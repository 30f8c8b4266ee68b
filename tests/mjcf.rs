//! The MuJoCo export (`wholearm::mjcf`) and the library form of the plan
//! stage (`wholearm::pipeline`): structure of the files, the numbers they
//! carry back exactly, and bad settings named. MuJoCo itself loads and runs
//! the model in `src/python/tests/test_mujoco.py`.

use wholearm::mjcf::{MjcfSettings, controls_csv, mjcf_files, offset_error, scene_xml};
use wholearm::pipeline::{PlanError, PlanRequest, plan, plan_file_text};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Scenario;

fn paper_plan() -> Plan {
    plan(&Scenario::paper(), &PlanRequest::default()).expect("the paper task plans")
}

/// The value of attribute `name` in the first element that starts with `tag`.
fn attribute<'a>(xml: &'a str, tag: &str, name: &str) -> &'a str {
    let start = xml.find(tag).unwrap_or_else(|| panic!("no {tag}"));
    let element = &xml[start..start + xml[start..].find('>').unwrap()];
    let key = format!(" {name}=\"");
    let a = element.find(&key).unwrap_or_else(|| panic!("{tag} has no {name}")) + key.len();
    &element[a..a + element[a..].find('"').unwrap()]
}

fn numbers(text: &str) -> Vec<f64> {
    text.split_whitespace().map(|v| v.parse().unwrap()).collect()
}

#[test]
fn scene_elements_are_balanced_and_named_per_joint() {
    let p = paper_plan();
    let xml = scene_xml(&p, &MjcfSettings::default());
    // Every element opened is closed, in order (self-closing ones aside).
    let mut stack: Vec<String> = Vec::new();
    for piece in xml.split('<').skip(1) {
        let tag = &piece[..piece.find('>').unwrap()];
        if tag.starts_with("!--") || tag.ends_with('/') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(stack.pop().as_deref(), Some(name), "unbalanced </{name}>");
        } else {
            stack.push(tag.split_whitespace().next().unwrap().to_string());
        }
    }
    assert!(stack.is_empty(), "unclosed {stack:?}");
    for (f, k) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        assert_eq!(xml.matches(&format!("name=\"f{f}_j{k}\"")).count(), 1);
        assert_eq!(xml.matches(&format!("joint=\"f{f}_j{k}\"")).count(), 1);
    }
    assert_eq!(xml.matches("<motor ").count(), 4);
    assert_eq!(attribute(&xml, "<geom name=\"object_geom\"", "type"), "ellipsoid");
}

#[test]
fn keyframe_and_controls_carry_the_plan_exactly() {
    let p = paper_plan();
    let xml = scene_xml(&p, &MjcfSettings::default());
    let s = &p.initial_state;
    let qpos: Vec<f64> = s.joint_angles_rad.iter().copied().chain(s.object).collect();
    let qvel: Vec<f64> = s
        .joint_velocities_rad_s
        .iter()
        .copied()
        .chain(s.object_velocity)
        .collect();
    assert_eq!(numbers(attribute(&xml, "<key ", "qpos")), qpos);
    assert_eq!(numbers(attribute(&xml, "<key ", "qvel")), qvel);
    assert_eq!(numbers(attribute(&xml, "<key ", "ctrl")), p.tau[0]);
    let csv = controls_csv(&p);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,f0_j0_motor,f0_j1_motor,f1_j0_motor,f1_j1_motor")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), p.tau.len());
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0], k as f64 * p.dt_s);
        assert_eq!(&row[1..], &p.tau[k][..]);
    }
}

#[test]
fn frame_mapping_flips_z_and_shrinks_the_object_by_the_capsule_radius() {
    let p = paper_plan();
    let settings = MjcfSettings::default();
    let r = settings.capsule_radius_m;
    let xml = scene_xml(&p, &settings);
    assert_eq!(numbers(attribute(&xml, "<option ", "gravity")), [0.0, 0.0, -9.81]);
    assert_eq!(numbers(attribute(&xml, "<option ", "timestep")), [p.dt_s / 4.0]);
    assert_eq!(
        numbers(attribute(&xml, "<body name=\"f1_j0_link\"", "pos")),
        [0.1, 0.0, -0.0]
    );
    assert_eq!(
        numbers(attribute(&xml, "<geom name=\"object_geom\"", "size")),
        [0.185 - r, 0.15 - r, 0.15 - r]
    );
    assert_eq!(numbers(attribute(&xml, "<geom name=\"palm\"", "size")), [r]);
    assert_eq!(attribute(&xml, "<joint name=\"object_z\"", "axis"), "0 0 -1");
    // Margin 0 for every geom (a margin makes the object float off the links).
    assert_eq!(attribute(&xml, "<geom contype=\"0\" conaffinity=\"0\"", "margin"), "0");
    assert_eq!(xml.matches("margin=").count(), 1);
}

#[test]
fn offset_error_vanishes_for_a_circle_and_grows_with_the_radius() {
    assert!(offset_error(0.1, 0.1, 1e-3) < 1e-15);
    let (e1, e2) = (offset_error(0.185, 0.15, 2.5e-4), offset_error(0.185, 0.15, 1e-3));
    assert!(e1 > 0.0 && e1 < 2e-6, "{e1}");
    assert!(e2 > 3.0 * e1, "{e1} {e2}");
}

#[test]
fn bad_export_settings_name_the_setting() {
    let p = paper_plan();
    let cases: [(MjcfSettings, &str); 5] = [
        (
            MjcfSettings {
                capsule_radius_m: -1e-3,
                ..Default::default()
            },
            "capsule_radius_m",
        ),
        (
            MjcfSettings {
                substeps: 0,
                ..Default::default()
            },
            "substeps",
        ),
        (
            MjcfSettings {
                cone: "round".into(),
                ..Default::default()
            },
            "cone",
        ),
        (
            MjcfSettings {
                impratio: f64::NAN,
                ..Default::default()
            },
            "impratio",
        ),
        (
            MjcfSettings {
                solref: [1e-4, 1.0],
                ..Default::default()
            },
            "solref",
        ),
    ];
    for (settings, field) in cases {
        assert_eq!(mjcf_files(&p, &settings).unwrap_err().field, field);
    }
}

#[test]
fn pipeline_plan_is_the_cli_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("plan.json");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_wholearm"))
        .args(["plan", "--out", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(std::fs::read_to_string(&out).unwrap(), plan_file_text(&paper_plan()));
}

#[test]
fn pipeline_errors_name_the_option() {
    let s = Scenario::paper();
    let bad = PlanRequest {
        sequence: Some("0:1:X9".into()),
        ..Default::default()
    };
    assert!(matches!(plan(&s, &bad), Err(PlanError::Input(e)) if e.field == "sequence"));
    let far = PlanRequest {
        sequence: Some("0:2:R1R2".into()),
        grasp: 10_000,
        ..Default::default()
    };
    assert!(matches!(plan(&s, &far), Err(PlanError::Input(e)) if e.field == "grasp"));
    let infeasible = PlanRequest {
        sequence: Some("0:2:R1R2".into()),
        ..Default::default()
    };
    assert!(matches!(plan(&s, &infeasible), Err(PlanError::Infeasible(_))));
}
