//! The closed-loop Monte Carlo, world by world (issue 13): why worlds fail.
//!
//! `cargo run --release --example mc_diag -- PLAN.json N [verifier|rapier] [i,j,...]`
//!
//! Executes the plan closed loop in worlds `0..N` of seed 1 (the plan's
//! uncertainty; `ZERO=1`: none; `DEFAULT=1`: the default one, also for a
//! plan of the exact model) in the verifier or in rapier and prints,
//! per failed world (per listed world when `i,j,...` is given), its
//! parameters, the failed checks but the mode verdict, the controller's
//! counts and when the object first left the planned motion by 1 mm or
//! 0.5°. `TRACE=T0,T1,EVERY` also prints, for the listed worlds, the object's
//! offset from the plan and every body's gap over `[T0, T1]`, beside the
//! plan's own gaps at its samples.

use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::Uncertainty;
use wholearm_planner::controller::{ControllerGains, PlanController};
use wholearm_reference::ReferenceSettings;
use wholearm_reference::closed_loop::{rapier_execute, rapier_judging};
use wholearm_verify::VerifySettings;
use wholearm_verify::contact::{all_bodies, gap};
use wholearm_verify::monte_carlo::{execute, judge_world, sample_worlds};
use wholearm_verify::verifier::Trajectory;
use wholearm_verify::world::Model;
use wholearm_verify::world_sampling::World;

fn run(plan: &Plan, world: &World, rapier: bool, c: &mut PlanController) -> Trajectory {
    if rapier {
        rapier_execute(plan, world, Some(c), &ReferenceSettings::default())
    } else {
        execute(plan, world, Some(c), &VerifySettings::default())
    }
}

fn gaps_mm(model: &Model, q: &[f64; 3], theta: &[f64]) -> String {
    all_bodies(model)
        .into_iter()
        .map(|b| format!("{:.3}", 1e3 * gap(model, b, q, theta)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: mc_diag PLAN.json N [verifier|rapier] [i,j,...]");
        std::process::exit(2);
    }
    let plan: Plan = serde_json::from_str(&std::fs::read_to_string(&args[1]).expect("read the plan")).expect("a plan");
    let n: usize = args[2].parse().expect("N");
    let rapier = args.get(3).is_some_and(|a| a == "rapier");
    let only: Option<Vec<usize>> = args
        .get(4)
        .map(|s| s.split(',').map(|x| x.parse().expect("world index")).collect());
    let u = match (&plan.scenario.uncertainty, std::env::var("ZERO").is_ok()) {
        _ if std::env::var("DEFAULT").is_ok() => Uncertainty::default(),
        (Some(u), false) => u.clone(),
        _ => Uncertainty::zero(),
    };
    let settings = if rapier {
        rapier_judging(&VerifySettings::default())
    } else {
        VerifySettings::default()
    };
    let worlds = sample_worlds(&plan, &u, n, 1);
    let proto = PlanController::new(&plan, ControllerGains::default()).expect("the plan's modes parse");
    let reference = proto.reference().to_vec();
    let trace: Option<Vec<f64>> = std::env::var("TRACE")
        .ok()
        .map(|t| t.split(',').map(|x| x.parse().expect("TRACE=T0,T1,EVERY")).collect());
    let mut ok = 0;
    let listed = |i: usize| only.as_ref().is_none_or(|o| o.contains(&i));
    for w in worlds.iter().filter(|w| listed(w.index)) {
        let mut c = proto.clone();
        let traj = run(&plan, w, rapier, &mut c);
        let out = judge_world(&plan, w, &traj, &settings);
        ok += usize::from(out.success);
        if out.success && only.is_none() {
            continue;
        }
        let first_off = traj.states.iter().zip(&reference).position(|(s, r)| {
            (s.object[0] - r.q[0]).hypot(s.object[1] - r.q[1]) > 1e-3 || (s.object[2] - r.q[2]).abs().to_degrees() > 0.5
        });
        let p = w.parameters.named();
        let fails: Vec<String> = out
            .report
            .failures
            .iter()
            .filter(|f| !f.is_mode())
            .map(|f| f.to_string())
            .collect();
        println!(
            "world {:3} ok={} drop={} final {:.2} mm {:.2}° | dev {:.2} mm {:.2}° | pen {:.3} mm | mass {:.3} inertia {:.3} mu {:.3} links {:.3} delay {:.2} ms start {:.2} mm {:.2}° | {:?} | 1 mm off at {:?} s | {}",
            w.index,
            out.success,
            out.dropped,
            1e3 * out.report.final_position_error_m,
            out.report.final_angle_error_deg,
            1e3 * out.report.max_object_deviation_m,
            out.report.max_object_angle_deviation_deg,
            1e3 * out.report.max_penetration_m,
            p[0].1,
            p[1].1,
            p[2].1,
            p[3].1,
            1e3 * p[4].1,
            1e3 * p[5].1,
            p[6].1,
            c.stats,
            first_off.map(|k| k as f64 * plan.dt_s),
            fails.join(" ; ")
        );
        let (Some(tr), Some(_)) = (&trace, &only) else { continue };
        let model = Model::new(&w.scenario);
        let every = tr.get(2).map_or(1, |&e| e.max(1.0) as usize);
        for (k, (s, r)) in traj.states.iter().zip(&reference).enumerate().step_by(every) {
            let t = k as f64 * plan.dt_s;
            if t < tr[0] || t > tr[1] {
                continue;
            }
            if let Some(ps) = plan.states.iter().find(|ps| (ps.t_s - t).abs() < 1e-9) {
                let st = &ps.state;
                println!(
                    "plan t {t:.3} gaps(mm) {}",
                    gaps_mm(&model, &st.object, &st.joint_angles_rad)
                );
            }
            println!(
                "w{} t {t:.3} dx {:.3} dz {:.3} mm dphi {:.3}° gaps(mm) {}",
                w.index,
                1e3 * (s.object[0] - r.q[0]),
                1e3 * (s.object[1] - r.q[1]),
                (s.object[2] - r.q[2]).to_degrees(),
                gaps_mm(&model, &s.object, &s.joint_angles_rad)
            );
        }
    }
    println!(
        "success {ok} of {}",
        only.as_ref().map_or(n, |o| o.iter().filter(|&&i| i < n).count())
    );
}
