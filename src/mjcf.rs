//! A plan's scenario as a MuJoCo model (MJCF), for replay in MuJoCo and its
//! viewer (`wholearm export PLAN --mjcf DIR`, `wholearm.mjcf_files` in Python).
//!
//! Frame (DESIGN.md, "MuJoCo interop"): the scenario's plane `(x, z)` (z
//! from the palm toward the object, gravity `(g_x, g_z)`) is MuJoCo's
//! `(x, 0, −z)`; an angle `a` (from `+x` toward `+z`) is a rotation by `+a`
//! about MuJoCo's `+y`. So every hinge has axis `0 1 0` and its coordinate
//! is the scenario's relative joint angle; the object sits on a slide along
//! `1 0 0` (coordinate `x`), a slide along `0 0 −1` (coordinate `z`) and a
//! hinge about `0 1 0` (coordinate `φ`). `qpos = (θ_0 … θ_{nθ−1}, x, z, φ)`,
//! `qvel` likewise; actuator `j` is a motor on joint `j` with gear 1, so
//! `ctrl = τ` in N·m.
//!
//! Bodies: each link a body at its joint with its mass at the midpoint and
//! its in-plane inertia about the midpoint (`diaginertia I I I`: only the
//! `y` entry acts, the motion being planar); the object's mass and inertia
//! at its centre. Geometry: links are segments in the verifier, MuJoCo needs
//! a volume, so each link is a capsule of radius `link.radius_m + r` and the
//! palm a capsule of radius `r` ([`MjcfSettings::capsule_radius_m`]), and
//! the object is shrunk by `r` (ellipsoid semi-axes `a − r, b − r` in the
//! plane; a disk a sphere of radius `R − r`), so that surfaces meet where
//! the verifier's do (exact for the disk and at the ellipse's vertices, off
//! by at most [`offset_error`] elsewhere). Only object–link and object–palm
//! pairs collide (`contype`/`conaffinity`), with margin 0, condim 3 and the
//! scenario's μ, as in the verifier and the rapier scene.
//!
//! Files: `scene.xml` (with a keyframe `initial` holding the plan's initial
//! state and first torque row) and `controls.csv` (row `k`: `t = k·dt` and
//! the torques held over `[k·dt, (k+1)·dt)`, one column per actuator).

use std::fmt::Write;

use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::{FieldError, Scenario, Shape};

use crate::render::RenderedFile;

/// Contact and integration settings of the exported model. Every field has
/// a default (in brackets); the defaults are those of the measured envelope
/// in the README ("MuJoCo").
#[derive(Debug, Clone, PartialEq)]
pub struct MjcfSettings {
    /// Extra capsule radius `r` of links and palm, by which the object is
    /// shrunk, m [2.5e-4]. Must be `> 0` and below the object's smaller semi-axis / 4.
    pub capsule_radius_m: f64,
    /// MuJoCo steps per plan step (`timestep = dt / substeps`) [4].
    pub substeps: usize,
    /// Friction cone: `elliptic` or `pyramidal` [elliptic].
    pub cone: String,
    /// Ratio of frictional to normal constraint impedance [10].
    pub impratio: f64,
    /// Contact `solref`: time constant, s, and damping ratio [0.002, 1]. The
    /// time constant must be at least 2 timesteps (MuJoCo clamps it otherwise).
    pub solref: [f64; 2],
    /// Contact `solimp` (`d0, dwidth, width, midpoint, power`) [0.95, 0.99, 0.001, 0.5, 2].
    pub solimp: [f64; 5],
}

impl Default for MjcfSettings {
    fn default() -> Self {
        MjcfSettings {
            capsule_radius_m: 2.5e-4,
            substeps: 4,
            cone: "elliptic".to_string(),
            impratio: 10.0,
            solref: [0.002, 1.0],
            solimp: [0.95, 0.99, 0.001, 0.5, 2.0],
        }
    }
}

impl MjcfSettings {
    /// Check the settings against `scenario` and the plan step `dt_s`; errors
    /// name the setting.
    pub fn check(&self, scenario: &Scenario, dt_s: f64) -> Result<(), FieldError> {
        let (a, b) = scenario.object.shape.semi_axes();
        let r = self.capsule_radius_m;
        if !(r > 0.0 && r.is_finite() && r < 0.25 * a.min(b)) {
            return Err(FieldError::new(
                "capsule_radius_m",
                format!(
                    "must be > 0 and below a quarter of the object's smaller semi-axis ({})",
                    a.min(b)
                ),
            ));
        }
        if self.substeps == 0 {
            return Err(FieldError::new("substeps", "must be at least 1"));
        }
        if self.cone != "elliptic" && self.cone != "pyramidal" {
            return Err(FieldError::new("cone", "must be `elliptic` or `pyramidal`"));
        }
        if !(self.impratio >= 1.0 && self.impratio.is_finite()) {
            return Err(FieldError::new("impratio", "must be a finite number >= 1"));
        }
        let h = dt_s / self.substeps as f64;
        if !(self.solref[0] >= 2.0 * h && self.solref[0].is_finite()) {
            return Err(FieldError::new(
                "solref",
                format!("time constant must be at least two timesteps ({} s)", 2.0 * h),
            ));
        }
        if !(self.solref[1] > 0.0 && self.solref[1].is_finite()) {
            return Err(FieldError::new("solref", "damping ratio must be a finite number > 0"));
        }
        let s = &self.solimp;
        if !(0.0 < s[0] && s[0] <= s[1] && s[1] < 1.0 && s[2] > 0.0 && (0.0..=1.0).contains(&s[3]) && s[4] >= 1.0) {
            return Err(FieldError::new(
                "solimp",
                "needs 0 < d0 <= dwidth < 1, width > 0, 0 <= midpoint <= 1, power >= 1",
            ));
        }
        Ok(())
    }
}

/// Largest distance, m, between the ellipse with semi-axes `(a, b)` and the
/// offset by `r` of the ellipse `(a − r, b − r)` (the surface MuJoCo's
/// shrunk object presents to a capsule of radius `r`), sampled at 3600
/// points of the inner ellipse. Zero for a circle.
pub fn offset_error(a: f64, b: f64, r: f64) -> f64 {
    let (ai, bi) = (a - r, b - r);
    (0..3600)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / 3600.0;
            let p = [ai * t.cos(), bi * t.sin()];
            // Outward normal of the inner ellipse at p.
            let n = [p[0] / (ai * ai), p[1] / (bi * bi)];
            let len = n[0].hypot(n[1]);
            let q = [p[0] + r * n[0] / len, p[1] + r * n[1] / len];
            // Algebraic distance of q from the ellipse (a, b), to first order.
            let f = (q[0] / a).powi(2) + (q[1] / b).powi(2) - 1.0;
            let grad = 2.0 * (q[0] / (a * a)).hypot(q[1] / (b * b));
            (f / grad).abs()
        })
        .fold(0.0, f64::max)
}

/// `v` in the shortest text that parses back to the same `f64`.
fn num(v: f64) -> String {
    format!("{v}")
}

/// A scenario point `(x, z)` in MuJoCo's frame, as `x 0 −z`.
fn point(p: [f64; 2]) -> String {
    format!("{} 0 {}", num(p[0]), num(-p[1]))
}

fn joined(values: impl IntoIterator<Item = f64>) -> String {
    values.into_iter().map(num).collect::<Vec<_>>().join(" ")
}

/// Name of joint `k` of finger `f` (and of its body, geom and motor, with
/// `_link`, `_geom`, `_motor` suffixes).
pub fn joint_name(f: usize, k: usize) -> String {
    format!("f{f}_j{k}")
}

/// `scene.xml` for `plan`. Preconditions: `plan` validated, `settings`
/// checked ([`MjcfSettings::check`]).
pub fn scene_xml(plan: &Plan, settings: &MjcfSettings) -> String {
    let sc = &plan.scenario;
    let r = settings.capsule_radius_m;
    let h = plan.dt_s / settings.substeps as f64;
    let mut x = String::new();
    let name = if sc.name.is_empty() { "wholearm" } else { &sc.name };
    let _ = writeln!(x, "<mujoco model=\"{}\">", xml_escape(name));
    let _ = writeln!(
        x,
        "  <!-- written by wholearm {} from a plan (seed {}); frame: scenario (x, z) = MuJoCo (x, 0, -z) -->",
        env!("CARGO_PKG_VERSION"),
        plan.seed
    );
    let _ = writeln!(x, "  <compiler angle=\"radian\" autolimits=\"true\"/>");
    let _ = writeln!(
        x,
        "  <option timestep=\"{}\" gravity=\"{} 0 {}\" cone=\"{}\" impratio=\"{}\"/>",
        num(h),
        num(sc.gravity_m_s2[0]),
        num(-sc.gravity_m_s2[1]),
        settings.cone,
        num(settings.impratio)
    );
    let _ = writeln!(x, "  <visual><global offwidth=\"1280\" offheight=\"960\"/></visual>");
    let _ = writeln!(x, "  <default>");
    let _ = writeln!(
        x,
        "    <geom contype=\"0\" conaffinity=\"0\" condim=\"3\" friction=\"{} 0 0\" margin=\"0\" gap=\"0\" solref=\"{}\" solimp=\"{}\" density=\"0\" rgba=\"0.3 0.45 0.7 1\"/>",
        num(sc.friction),
        joined(settings.solref),
        joined(settings.solimp)
    );
    let _ = writeln!(x, "    <joint damping=\"0\" armature=\"0\" frictionloss=\"0\"/>");
    let _ = writeln!(x, "  </default>");
    let _ = writeln!(x, "  <worldbody>");
    let _ = writeln!(x, "    <light pos=\"0 -2 1\" dir=\"0 1 -0.5\"/>");
    let _ = writeln!(
        x,
        "    <camera name=\"front\" pos=\"0 -1.6 -0.15\" xyaxes=\"1 0 0 0 0 1\"/>"
    );
    let _ = writeln!(
        x,
        "    <geom name=\"palm\" type=\"capsule\" fromto=\"{} {}\" size=\"{}\" conaffinity=\"1\" rgba=\"0.4 0.4 0.4 1\"/>",
        point(sc.palm.from_m),
        point(sc.palm.to_m),
        num(r)
    );
    for (f, finger) in sc.fingers.iter().enumerate() {
        let mut indent = "    ".to_string();
        for (k, link) in finger.links.iter().enumerate() {
            let pos = if k == 0 {
                point(finger.base_m)
            } else {
                format!("{} 0 0", num(finger.links[k - 1].length_m))
            };
            let j = joint_name(f, k);
            let l = link.length_m;
            let _ = writeln!(x, "{indent}<body name=\"{j}_link\" pos=\"{pos}\">");
            let _ = writeln!(x, "{indent}  <joint name=\"{j}\" type=\"hinge\" axis=\"0 1 0\"/>");
            let i = link.inertia_kg_m2;
            let _ = writeln!(
                x,
                "{indent}  <inertial pos=\"{} 0 0\" mass=\"{}\" diaginertia=\"{} {} {}\"/>",
                num(0.5 * l),
                num(link.mass_kg),
                num(i),
                num(i),
                num(i)
            );
            let _ = writeln!(
                x,
                "{indent}  <geom name=\"{j}_geom\" type=\"capsule\" fromto=\"0 0 0 {} 0 0\" size=\"{}\" conaffinity=\"1\"/>",
                num(l),
                num(link.radius_m + r)
            );
            indent.push_str("  ");
        }
        for _ in &finger.links {
            indent.truncate(indent.len() - 2);
            let _ = writeln!(x, "{indent}</body>");
        }
    }
    let ob = &sc.object;
    let _ = writeln!(x, "    <body name=\"object\">");
    let _ = writeln!(x, "      <joint name=\"object_x\" type=\"slide\" axis=\"1 0 0\"/>");
    let _ = writeln!(x, "      <joint name=\"object_z\" type=\"slide\" axis=\"0 0 -1\"/>");
    let _ = writeln!(x, "      <joint name=\"object_phi\" type=\"hinge\" axis=\"0 1 0\"/>");
    let io = ob.inertia_kg_m2;
    let _ = writeln!(
        x,
        "      <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{} {} {}\"/>",
        num(ob.mass_kg),
        num(io),
        num(io),
        num(io)
    );
    let geom = match ob.shape {
        Shape::Disk { radius_m } => format!("type=\"sphere\" size=\"{}\"", num(radius_m - r)),
        Shape::Ellipse { semi_axes_m: [a, b] } => format!(
            "type=\"ellipsoid\" size=\"{} {} {}\"",
            num(a - r),
            num(a.min(b) - r),
            num(b - r)
        ),
    };
    let _ = writeln!(
        x,
        "      <geom name=\"object_geom\" {geom} contype=\"1\" rgba=\"0.85 0.55 0.2 1\"/>"
    );
    let _ = writeln!(x, "    </body>");
    let _ = writeln!(x, "  </worldbody>");
    let _ = writeln!(x, "  <actuator>");
    for (f, finger) in sc.fingers.iter().enumerate() {
        for k in 0..finger.links.len() {
            let j = joint_name(f, k);
            let _ = writeln!(x, "    <motor name=\"{j}_motor\" joint=\"{j}\" gear=\"1\"/>");
        }
    }
    let _ = writeln!(x, "  </actuator>");
    let s = &plan.initial_state;
    let qpos = joined(s.joint_angles_rad.iter().copied().chain(s.object));
    let qvel = joined(s.joint_velocities_rad_s.iter().copied().chain(s.object_velocity));
    let ctrl = joined(plan.tau.first().cloned().unwrap_or_default());
    let _ = writeln!(x, "  <keyframe>");
    let _ = writeln!(
        x,
        "    <key name=\"initial\" time=\"0\" qpos=\"{qpos}\" qvel=\"{qvel}\" ctrl=\"{ctrl}\"/>"
    );
    let _ = writeln!(x, "  </keyframe>");
    let _ = writeln!(x, "</mujoco>");
    x
}

/// `controls.csv` for `plan`: a header `t_s,<motor names>`, then row `k`
/// with `k·dt` and `tau[k]` (N·m), held over `[k·dt, (k+1)·dt)`.
pub fn controls_csv(plan: &Plan) -> String {
    let mut x = String::from("t_s");
    for (f, finger) in plan.scenario.fingers.iter().enumerate() {
        for k in 0..finger.links.len() {
            let _ = write!(x, ",{}_motor", joint_name(f, k));
        }
    }
    x.push('\n');
    for (k, row) in plan.tau.iter().enumerate() {
        x.push_str(&num(k as f64 * plan.dt_s));
        for v in row {
            x.push(',');
            x.push_str(&num(*v));
        }
        x.push('\n');
    }
    x
}

/// The exported files, `scene.xml` and `controls.csv`. Precondition: `plan`
/// validated. Errors name the bad setting.
pub fn mjcf_files(plan: &Plan, settings: &MjcfSettings) -> Result<Vec<RenderedFile>, FieldError> {
    settings.check(&plan.scenario, plan.dt_s)?;
    Ok(vec![
        RenderedFile {
            name: "scene.xml".into(),
            contents: scene_xml(plan, settings),
        },
        RenderedFile {
            name: "controls.csv".into(),
            contents: controls_csv(plan),
        },
    ])
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
