//! Sliding in both simulators on cases solved by hand.
//!
//! A disk (r = 0.1 m, 1 kg, I = ½mr²) under gravity −z on a flat body, μ = 0.5,
//! the bottom point slipping at `s₀ = v₀ + ω₀ r ≠ 0`. Coulomb: `f_N = mg`,
//! `f_T = −sign(s₀) μ mg`, so `ẍ = −sign(s₀) μg`, `φ̈ = −sign(s₀) 2μg/r`, the
//! slip `s` falls at `3μg` and the disk rolls from `t* = |s₀|/(3μg)` (68 ms
//! for `|s₀|` = 1 m/s) at `v = v₀ − sign(s₀) μg t*`. Cases: sliding on the
//! fixed palm, sliding on a link (a horizontal finger of 1000 kg links held by
//! its static torques, so the link stays put to 1e-5), spinning in place on the
//! palm, and rolling (no slip: the speed stays `v₀`).
//!
//! Measured at the default settings (4 substeps, 120 Hz / ζ 5; the tests
//! print the figures):
//! - Lemke: the instant's accelerations and forces are the closed form to
//!   round-off (bound 1e-6); the rollout's velocities too on the palm (3e-15,
//!   bound 1e-5 m/s and 1e-4 rad/s) and within 1.8e-5 m/s, 1.8e-4 rad/s on the
//!   heavy link (bound 1e-4, 1e-3).
//! - rapier: `|f_T| = μ f_N` at every sliding step to round-off (bound 1e-6).
//!   With the disk as rapier's ball, `f_N` = mg to 1.5e-4 while sliding
//!   (bound 1 %; the 256-gon it replaced swung between 0.5 and 2.3 mg, rocking
//!   over its vertices), velocities within 3.3e-5 m/s and 5.4e-4 rad/s of the
//!   closed form (bound 1e-3, 1e-2), and the rolling disk keeps its speed to
//!   3.0e-5 m/s (bound 2e-4; the 256-gon lost 6.2e-3 m/s in 0.1 s, the
//!   4096-gon 5.4e-4). Spinning in place, the first steps' normal-force
//!   transient (the contact starts unloaded at zero penetration; f_N up to
//!   1.54 mg) leaves 2.7e-3 m/s and 5.3e-2 rad/s (bound 1e-2, 1e-1).
//!
//! So on sliding proper both simulators are right. The large open-loop
//! disagreement on plans with a sliding segment is the plans' sensitivity,
//! not a sliding error: a 0.1 % change of every torque moves the verifier's
//! own open-loop rollout of the `lift_only` R1R2 → R1S2 plan by 38 mm / 11.6°
//! (the perturbation grows about e-fold per 0.15 s while the contact slides
//! and stays at 0.1–0.25 mm during the rolling second), while rapier restarted
//! from the Lemke state every 0.1 s ends each window 0.21 mm (rms) from it
//! while sliding and 0.13 mm while rolling.

#[path = "../../tests/common/mod.rs"]
mod common;

use common::{constant_plan, scenario};
use wholearm_formats::plan::{Plan, State};
use wholearm_formats::scenario::*;
use wholearm_reference::{ReferenceSettings, rapier_rollout};
use wholearm_verify::forward::{ContactMode, ForwardOptions, forward_instant};
use wholearm_verify::verifier::{VerifySettings, rollout};

const G: f64 = 9.81;
const MU: f64 = 0.5;
const R: f64 = 0.1;
const M: f64 = 1.0;
const FRAC_PI_2: f64 = std::f64::consts::FRAC_PI_2;

/// The disk on the palm (±0.5 m), both fingers hanging straight down (no torque needed).
fn on_palm(v0: f64, w0: f64) -> Plan {
    let mut sc = scenario(Shape::Disk { radius_m: R }, M, 0.5 * M * R * R, [0.0, -G], MU);
    sc.palm = Palm {
        from_m: [-0.5, 0.0],
        to_m: [0.5, 0.0],
    };
    sc.fingers[0].base_m = [-0.5, 0.0];
    sc.fingers[1].base_m = [0.5, 0.0];
    sc.task.duration_s = 0.1;
    let st = State {
        object: [0.0, R, 0.0],
        object_velocity: [v0, 0.0, w0],
        joint_angles_rad: vec![-FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0],
        joint_velocities_rad_s: vec![0.0; 4],
    };
    constant_plan(&sc, &st, &[0.0; 4])
}

/// The disk at `x0` on finger 1's second link, the finger lying along z = 0
/// from (−0.3, 0) with links of `ml` kg, held by the static torques of its
/// links and of the disk's weight at `x0`; finger 2 hangs down out of reach,
/// the palm is a short segment out of reach.
fn on_link(v0: f64, ml: f64, x0: f64) -> Plan {
    let mut sc = scenario(Shape::Disk { radius_m: R }, M, 0.5 * M * R * R, [0.0, -G], MU);
    sc.palm = Palm {
        from_m: [-0.3, -0.5],
        to_m: [-0.25, -0.5],
    };
    sc.fingers[0].base_m = [-0.3, 0.0];
    sc.fingers[1].base_m = [0.8, 0.0];
    let l = 0.3;
    for link in &mut sc.fingers[0].links {
        link.mass_kg = ml;
        link.inertia_kg_m2 = ml * l * l / 12.0;
    }
    sc.task.duration_s = 0.1;
    let st = State {
        object: [x0, R, 0.0],
        object_velocity: [v0, 0.0, 0.0],
        joint_angles_rad: vec![0.0, 0.0, -FRAC_PI_2, 0.0],
        joint_velocities_rad_s: vec![0.0; 4],
    };
    let tau0 = G * (ml * l / 2.0 + ml * 1.5 * l) + M * G * (x0 + 0.3);
    let tau1 = G * ml * l / 2.0 + M * G * x0;
    constant_plan(&sc, &st, &[tau0, tau1, 0.0, 0.0])
}

/// Closed-form `(ẋ, φ̇)` at `t` for the initial `(v₀, ω₀)`.
fn exact(v0: f64, w0: f64, t: f64) -> [f64; 2] {
    let s0 = v0 + w0 * R;
    if s0 == 0.0 {
        return [v0, w0];
    }
    let te = t.min(s0.abs() / (3.0 * MU * G));
    [v0 - s0.signum() * MU * G * te, w0 - s0.signum() * 2.0 * MU * G / R * te]
}

/// What a case measured.
struct Case {
    /// Largest |Lemke − exact| of (ẋ m/s, φ̇ rad/s) over the steps.
    lemke_err: [f64; 2],
    /// Largest |rapier − exact| of (ẋ, φ̇).
    rapier_err: [f64; 2],
    /// Over the sliding steps (2 ≤ k < t*/dt − 2): largest | |f_T|/(μ f_N) − 1 |.
    rapier_coulomb_err: f64,
    /// … and the range of f_N / mg.
    rapier_fn_range: (f64, f64),
}

fn run(name: &str, plan: &Plan) -> Case {
    let [v0, _, w0] = plan.initial_state.object_velocity;
    let s0 = v0 + w0 * R;
    // The instant: the exact LCP against the closed form.
    let inst = forward_instant(
        &plan.scenario,
        &plan.initial_state,
        &plan.tau[0],
        &ForwardOptions::default(),
    );
    let a = inst.object_acceleration;
    let sg = if s0 == 0.0 { 0.0 } else { s0.signum() };
    let a_exact = [-sg * MU * G, 0.0, -sg * 2.0 * MU * G / R];
    for i in 0..3 {
        assert!(
            (a[i] - a_exact[i]).abs() < 1e-6,
            "{name}: instant a {a:?} vs {a_exact:?}"
        );
    }
    let closed: Vec<_> = inst.contacts.iter().filter(|c| c.f_n > 0.0).collect();
    assert_eq!(closed.len(), 1, "{name}: one contact: {:?}", inst.contacts);
    let c = closed[0];
    assert!((c.f_n - M * G).abs() < 1e-6, "{name}: f_N {}", c.f_n);
    let want = if s0 > 0.0 {
        ContactMode::SlidingNegative
    } else if s0 < 0.0 {
        ContactMode::SlidingPositive
    } else {
        ContactMode::Rolling
    };
    // The bottom point slips along +x; the object's T at the bottom is −x (N = +z).
    assert_eq!(c.mode, want, "{name}");
    assert!(
        (c.f_t.abs() - MU * M * G * sg.abs()).abs() < 1e-6,
        "{name}: f_T {}",
        c.f_t
    );

    let dt = plan.dt_s;
    let lem = rollout(
        &plan.scenario,
        &plan.initial_state,
        &plan.tau,
        dt,
        &VerifySettings::default(),
    );
    let rap = rapier_rollout(plan, &ReferenceSettings::default(), None);
    assert_eq!(lem.states.len(), plan.tau.len() + 1);
    assert_eq!(rap.steps.len(), plan.tau.len() + 1);
    let (mut le, mut re) = ([0.0f64; 2], [0.0f64; 2]);
    for k in 0..=plan.tau.len() {
        let e = exact(v0, w0, k as f64 * dt);
        let l = lem.states[k].object_velocity;
        let r = rap.steps[k].object_velocity;
        le = [le[0].max((l[0] - e[0]).abs()), le[1].max((l[2] - e[1]).abs())];
        re = [re[0].max((r[0] - e[0]).abs()), re[1].max((r[2] - e[1]).abs())];
    }
    let k_slide = (s0.abs() / (3.0 * MU * G) / dt) as usize;
    let (mut ce, mut lo, mut hi) = (0.0f64, f64::INFINITY, 0.0f64);
    for s in rap.steps.iter().take(k_slide.saturating_sub(2)).skip(2) {
        let f_n: f64 = s.contacts.iter().map(|c| c.f_n).sum();
        let f_t: f64 = s.contacts.iter().map(|c| c.f_t).sum();
        ce = ce.max((f_t.abs() / (MU * f_n) - 1.0).abs());
        lo = lo.min(f_n / (M * G));
        hi = hi.max(f_n / (M * G));
    }
    if k_slide < 4 {
        // Rolling: the normal force over the whole run.
        for s in &rap.steps[1..] {
            let f_n: f64 = s.contacts.iter().map(|c| c.f_n).sum();
            lo = lo.min(f_n / (M * G));
            hi = hi.max(f_n / (M * G));
        }
    }
    eprintln!(
        "{name}: lemke max |Δv| {:.2e} m/s |Δω| {:.2e} rad/s; rapier max |Δv| {:.2e} |Δω| {:.2e}, \
         Coulomb | |fT|/μfN − 1 | ≤ {ce:.2e}, f_N/mg {lo:.5}..{hi:.5}",
        le[0], le[1], re[0], re[1]
    );
    Case {
        lemke_err: le,
        rapier_err: re,
        rapier_coulomb_err: ce,
        rapier_fn_range: (lo, hi),
    }
}

#[test]
fn disk_sliding_on_the_palm_follows_coulomb_in_both_simulators() {
    let c = run("slide on palm", &on_palm(1.0, 0.0));
    assert!(c.lemke_err[0] < 1e-5 && c.lemke_err[1] < 1e-4, "{:?}", c.lemke_err);
    assert!(c.rapier_coulomb_err < 1e-6, "{}", c.rapier_coulomb_err);
    assert!(c.rapier_err[0] < 1e-3 && c.rapier_err[1] < 1e-2, "{:?}", c.rapier_err);
    // The ball's normal force is steady (the 256-gon's swung 0.5 … 2.3 mg).
    assert!(
        c.rapier_fn_range.0 > 0.99 && c.rapier_fn_range.1 < 1.01,
        "{:?}",
        c.rapier_fn_range
    );
}

#[test]
fn disk_sliding_on_a_link_follows_coulomb_in_both_simulators() {
    let c = run("slide on heavy link", &on_link(1.0, 1000.0, 0.05));
    assert!(c.lemke_err[0] < 1e-4 && c.lemke_err[1] < 1e-3, "{:?}", c.lemke_err);
    assert!(c.rapier_coulomb_err < 1e-6, "{}", c.rapier_coulomb_err);
    assert!(c.rapier_err[0] < 1e-3 && c.rapier_err[1] < 1e-2, "{:?}", c.rapier_err);
    assert!(
        c.rapier_fn_range.0 > 0.99 && c.rapier_fn_range.1 < 1.01,
        "{:?}",
        c.rapier_fn_range
    );
}

#[test]
fn disk_spinning_in_place_on_the_palm_follows_coulomb_in_both_simulators() {
    let c = run("spin on palm", &on_palm(0.0, 10.0));
    assert!(c.lemke_err[0] < 1e-5 && c.lemke_err[1] < 1e-4, "{:?}", c.lemke_err);
    assert!(c.rapier_coulomb_err < 1e-6, "{}", c.rapier_coulomb_err);
    assert!(c.rapier_err[0] < 1e-2 && c.rapier_err[1] < 1e-1, "{:?}", c.rapier_err);
}

#[test]
fn rolling_disk_keeps_its_speed_in_both_simulators() {
    let c = run("roll on palm", &on_palm(1.0, -10.0));
    assert!(c.lemke_err[0] < 1e-9 && c.lemke_err[1] < 1e-8, "{:?}", c.lemke_err);
    // The ball rolls freely (the 256-gon lost 6.2e-3 m/s in 0.1 s, the 4096-gon 5.4e-4).
    assert!(c.rapier_err[0] < 2e-4 && c.rapier_err[1] < 2e-3, "{:?}", c.rapier_err);
}
