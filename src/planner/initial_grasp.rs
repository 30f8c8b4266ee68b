//! The initial grasp: joint angles that put the task's initial contact links
//! on the object at its start pose, at rest and in static equilibrium.
//!
//! The family is searched over the contact location on the object's boundary
//! (parameter `ψ` of `c + a cos ψ u + b sin ψ v`), the link's direction along
//! the tangent (two), and the two solutions for where the contact link's
//! joint sits (the "elbow" branch). For a contact on link `k ≥ 2` the earlier
//! joints are sampled. Each candidate is checked for zero gap, contact inside
//! the link, no penetration (object, palm, links), and static equilibrium
//! inside the friction cones; the candidates are ranked by the stated
//! criterion, the largest friction margin `1 − max_i |f_T,i| / (μ f_N,i)` of
//! the best static force distribution whose total force is within a grip
//! budget of [`GRIP_BUDGET`] times the object's weight (without the budget
//! the margin grows without bound by squeezing).

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use wholearm_formats::scenario::{FieldError, LinkRef, Scenario};

use crate::geometry::{contact_kinematics, contact_side, link_object_distance};
use crate::geometry_check::check_geometry;
use crate::inverse::HandObjectState;
use crate::model::Model;

/// Number of samples of the boundary parameter ψ per contact.
const BOUNDARY_SAMPLES: usize = 240;
/// Grip budget of the static grasp: the contact forces together may be at
/// most this many times the object's weight.
pub const GRIP_BUDGET: f64 = 3.0;
/// Samples per sampled earlier joint (contacts on link 3 or later).
const JOINT_SAMPLES: usize = 12;
/// Most combinations of per-finger placements the search evaluates.
const COMBINATION_BUDGET: usize = 40_000;
/// Largest contact gap of a searched placement, m (its construction
/// touches exactly, up to round-off).
const SEARCH_GAP_TOL: f64 = 1e-9;
/// Largest contact gap of a grasp given by `task.initial_joint_angles_deg`, m.
const GIVEN_GAP_TOL: f64 = 1e-6;
/// Relative singular-value cut-off of the static grasp's `G` (its rank and
/// least-norm solution).
const STATIC_RANK_TOL: f64 = 1e-12;
/// The least-norm static force must balance gravity to this relative residual.
const STATIC_BALANCE_TOL: f64 = 1e-8;
/// A null-direction component below this leaves its `f_N` unchanged.
const NULL_DIRECTION_ZERO: f64 = 1e-14;
/// Golden-section steps on the null-space parameter (the interval shrinks
/// by 0.618 per step: far below round-off after 200).
const GOLDEN_SECTION_STEPS: usize = 200;
/// Bisection on the friction ratio `ρ` stops at this interval width.
const RHO_BISECTION_TOL: f64 = 1e-4;
/// Gravity floor of the grip budget (zero gravity still allows a grip), m/s².
const MIN_GRAVITY_M_S2: f64 = 1e-9;

/// Why no initial grasp was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraspError {
    /// The scenario's geometry admits no grasp: bad input.
    #[error(transparent)]
    Input(#[from] FieldError),
    /// Grasps touch without penetration, but none holds the object at rest
    /// with the required friction margin: the task is infeasible as posed.
    #[error(
        "no initial grasp holds the object at rest: {placements} placements touch without penetration, none balances gravity with a friction margin of at least {required:.2} within the grip budget"
    )]
    NoEquilibrium {
        /// Placements that touched without penetration.
        placements: usize,
        /// Friction margin required (`1 − rolling_friction_margin`).
        required: f64,
    },
}

/// Why one candidate failed.
enum EvalError {
    Geometry(String),
    Equilibrium,
}

/// One candidate initial grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspCandidate {
    /// Joint angles, rad.
    pub theta: Vec<f64>,
    /// Contact position along each contact link, m (same order as the
    /// scenario's `initial_contacts`, sorted by link).
    pub contact_s: Vec<f64>,
    /// Contact sides (±1).
    pub sides: Vec<f64>,
    /// Contact links, sorted.
    pub links: Vec<LinkRef>,
    /// Static contact forces `(f_N, f_T)` per contact.
    pub forces: Vec<[f64; 2]>,
    /// Friction margin `1 − max |f_T|/(μ f_N)`.
    pub friction_margin: f64,
    /// How each contact finger is placed (same order as `links`); empty for
    /// a grasp given by `task.initial_joint_angles_deg`.
    pub placements: Vec<Placement>,
}

/// Angle wrapped to `(−π, π]`.
fn wrap(a: f64) -> f64 {
    let mut x = a % (2.0 * PI);
    if x > PI {
        x -= 2.0 * PI;
    } else if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// Where one contact finger touches the object: the continuous and discrete
/// choices that, with the finger's own inverse kinematics
/// ([`place_finger`]), fix its joint angles.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Boundary parameter `ψ` of the contact point `c + a cos ψ u + b sin ψ v`, rad.
    pub psi: f64,
    /// Direction of the contact link along the boundary's tangent (±1).
    pub dir: f64,
    /// Which of the two positions of the contact link's joint: 0 for the
    /// contact nearer that joint (`s = e·d − √disc`), 1 for the farther.
    pub branch: usize,
    /// Angles of the finger's joints before the contact link's previous one
    /// (joints `0..link − 1`; empty for a contact on the second link), rad.
    pub earlier: Vec<f64>,
}

/// Joint angles of link `l`'s finger (`l.link ≥ 1`) that put `l` on the
/// object at pose `q` as `pl` says: the earlier joints as given, then the
/// two joints before the contact link solved for the contact point at
/// boundary parameter `ψ` with the link along the tangent. Returns a
/// full-length θ vector in which only this finger's joints are set, and
/// the contact position along the link (m), or `None` when the link cannot
/// reach that point or the contact is within `margin` (m) of a link end.
pub fn place_finger(model: &Model, margin: f64, l: LinkRef, q: [f64; 3], pl: &Placement) -> Option<(Vec<f64>, f64)> {
    let finger = &model.fingers[l.finger];
    let k = l.link;
    let (a, b) = (model.object.a, model.object.b);
    let (sphi, cphi) = q[2].sin_cos();
    let u = [cphi, sphi];
    let v = [-sphi, cphi];
    let r = finger.links[k].radius;
    let lk = finger.links[k].length;
    let l_prev = finger.links[k - 1].length;
    let mut theta = vec![0.0; model.n_joints];
    let mut p = finger.base;
    let mut alpha = 0.0;
    for (j, &th) in pl.earlier.iter().enumerate().take(k - 1) {
        theta[finger.offset + j] = th;
        alpha += th;
        p = [
            p[0] + finger.links[j].length * alpha.cos(),
            p[1] + finger.links[j].length * alpha.sin(),
        ];
    }
    let (sp, cp) = pl.psi.sin_cos();
    let x_o = [
        q[0] + a * cp * u[0] + b * sp * v[0],
        q[1] + a * cp * u[1] + b * sp * v[1],
    ];
    let no = [(cp / a) * u[0] + (sp / b) * v[0], (cp / a) * u[1] + (sp / b) * v[1]];
    let nn = (no[0] * no[0] + no[1] * no[1]).sqrt();
    let n_out = [no[0] / nn, no[1] / nn];
    let x_line = [x_o[0] + r * n_out[0], x_o[1] + r * n_out[1]];
    // e_k along the tangent.
    let e = [-n_out[1] * pl.dir, n_out[0] * pl.dir];
    let d = [x_line[0] - p[0], x_line[1] - p[1]];
    let de = d[0] * e[0] + d[1] * e[1];
    let disc = de * de - (d[0] * d[0] + d[1] * d[1]) + l_prev * l_prev;
    if disc < 0.0 {
        return None;
    }
    let s = if pl.branch == 0 {
        de - disc.sqrt()
    } else {
        de + disc.sqrt()
    };
    if s < margin || s > lk - margin {
        return None;
    }
    let pk = [x_line[0] - s * e[0], x_line[1] - s * e[1]];
    let alpha_prev = (pk[1] - p[1]).atan2(pk[0] - p[0]);
    let alpha_k = e[1].atan2(e[0]);
    theta[finger.offset + k - 1] = wrap(alpha_prev - alpha);
    theta[finger.offset + k] = wrap(alpha_k - alpha_prev);
    Some((theta, s))
}

/// Candidate placements of one finger with a contact on link `l.link ≥ 1`
/// ([`place_finger`] over [`BOUNDARY_SAMPLES`] values of `ψ`, both
/// directions and both branches; the earlier joints of a contact on link
/// `k ≥ 2` sampled, [`JOINT_SAMPLES`] values each). Returns full-length θ
/// vectors in which only this finger's joints are set, the contact
/// position along the link, and the placement.
fn finger_candidates(model: &Model, settings_margin: f64, l: LinkRef, q: [f64; 3]) -> Vec<(Vec<f64>, f64, Placement)> {
    let n_sampled = l.link - 1;
    let combos = JOINT_SAMPLES.pow(n_sampled as u32);
    let mut out = Vec::new();
    for combo in 0..combos {
        let mut idx = combo;
        let earlier: Vec<f64> = (0..n_sampled)
            .map(|_| {
                let th = -PI + 2.0 * PI * ((idx % JOINT_SAMPLES) as f64 + 0.5) / JOINT_SAMPLES as f64;
                idx /= JOINT_SAMPLES;
                th
            })
            .collect();
        for i in 0..BOUNDARY_SAMPLES {
            let psi = 2.0 * PI * i as f64 / BOUNDARY_SAMPLES as f64;
            for dir in [1.0, -1.0] {
                for branch in 0..2 {
                    let pl = Placement {
                        psi,
                        dir,
                        branch,
                        earlier: earlier.clone(),
                    };
                    if let Some((th, s)) = place_finger(model, settings_margin, l, q, &pl) {
                        out.push((th, s, pl));
                    }
                }
            }
        }
    }
    out
}

/// Park a finger without contacts: its first link along the palm, pointing
/// away from the palm's middle, the rest straight.
fn park_finger(model: &Model, finger: usize, theta: &mut [f64]) {
    let f = &model.fingers[finger];
    let mid = [
        0.5 * (model.palm[0][0] + model.palm[1][0]),
        0.5 * (model.palm[0][1] + model.palm[1][1]),
    ];
    let d = [f.base[0] - mid[0], f.base[1] - mid[1]];
    let a = if d[0] == 0.0 && d[1] == 0.0 {
        -PI / 2.0
    } else {
        d[1].atan2(d[0])
    };
    theta[f.offset] = a;
}

/// Best static force distribution: `G f = −go` with `f_N ≥ 0` and a grip
/// budget `‖f‖ ≤ f_max`, minimising `ρ = max_i |f_T,i| / (μ f_N,i)`. Exact for a null space of dimension ≤ 1
/// (golden-section search on the quasi-convex `ρ(λ)`); for larger null spaces
/// the least-norm solution is used. Returns the forces and `ρ`.
pub fn static_forces(G: &DMatrix<f64>, wrench: &DVector<f64>, mu: f64, f_max: f64) -> Option<(DVector<f64>, f64)> {
    let svd = G.clone().svd(true, true);
    let f0 = svd.solve(wrench, STATIC_RANK_TOL).ok()?;
    if (G * &f0 - wrench).norm() > STATIC_BALANCE_TOL * (1.0 + wrench.norm()) {
        return None;
    }
    let nc = G.ncols() / 2;
    let rho = |f: &DVector<f64>| -> f64 {
        (0..nc)
            .map(|i| {
                if f[2 * i] <= 0.0 {
                    f64::INFINITY
                } else {
                    f[2 * i + 1].abs() / (mu * f[2 * i])
                }
            })
            .fold(0.0, f64::max)
    };
    let rank = svd
        .singular_values
        .iter()
        .filter(|&&s| s > STATIC_RANK_TOL * svd.singular_values.max())
        .count();
    let nullity = G.ncols() - rank;
    if f0.norm() > f_max {
        return None;
    }
    if nullity == 0 {
        let r = rho(&f0);
        return r.is_finite().then_some((f0, r));
    }
    if nullity > 1 {
        return static_forces_bisection(G, wrench, mu, f_max);
    }
    // The null direction: eigenvector of GᵀG with the smallest eigenvalue
    // (the thin SVD of a wide G does not carry it).
    let eig = (G.transpose() * G).symmetric_eigen();
    let imin = eig.eigenvalues.imin();
    let z: DVector<f64> = eig.eigenvectors.column(imin).into_owned();
    // Interval of λ with every f_N > 0.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..nc {
        let (c, d) = (f0[2 * i], z[2 * i]);
        if d.abs() < NULL_DIRECTION_ZERO {
            if c <= 0.0 {
                return None;
            }
        } else if d > 0.0 {
            lo = lo.max(-c / d);
        } else {
            hi = hi.min(-c / d);
        }
    }
    // f0 is the least-norm solution, orthogonal to z: ‖f‖² = ‖f0‖² + λ².
    let reach = (f_max * f_max - f0.norm_squared()).max(0.0).sqrt();
    lo = lo.max(-reach);
    hi = hi.min(reach);
    if lo >= hi {
        return None;
    }
    let f_at = |l: f64| &f0 + &z * l;
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (lo, hi);
    for _ in 0..GOLDEN_SECTION_STEPS {
        let x1 = b - g * (b - a);
        let x2 = a + g * (b - a);
        if rho(&f_at(x1)) <= rho(&f_at(x2)) {
            b = x2;
        } else {
            a = x1;
        }
    }
    let f = f_at(0.5 * (a + b));
    let r = rho(&f);
    r.is_finite().then_some((f, r))
}

/// `ρ`-feasibility of a static force: is there `f` with `G f = w`,
/// `f_N ≥ 0`, `|f_T| ≤ ρ μ f_N` and `‖f‖ ≤ f_max`? An SOCP feasibility
/// problem solved with clarabel; returns the force when feasible.
fn feasible_static_force(G: &DMatrix<f64>, w: &DVector<f64>, mu: f64, rho: f64, f_max: f64) -> Option<DVector<f64>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus, ZeroConeT,
    };
    let n = G.ncols();
    let nc = n / 2;
    let mut rows: Vec<Vec<f64>> = (0..3).map(|i| G.row(i).iter().copied().collect()).collect();
    let mut b: Vec<f64> = w.iter().copied().collect();
    for i in 0..nc {
        let mut r = vec![0.0; n];
        r[2 * i] = -1.0;
        rows.push(r);
        for sign in [1.0, -1.0] {
            let mut r = vec![0.0; n];
            r[2 * i + 1] = sign;
            r[2 * i] = -rho * mu;
            rows.push(r);
        }
        b.extend([0.0; 3]);
    }
    // [f_max; f] in the second-order cone: s = b − A f with A = [0; −I].
    rows.push(vec![0.0; n]);
    b.push(f_max);
    for i in 0..n {
        let mut r = vec![0.0; n];
        r[i] = -1.0;
        rows.push(r);
        b.push(0.0);
    }
    let a = CscMatrix::from(rows.iter().map(|r| r.iter()));
    let p = CscMatrix::zeros((n, n));
    let cones = [ZeroConeT(3), NonnegativeConeT(3 * nc), SecondOrderConeT(n + 1)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("valid clarabel settings");
    let mut solver = DefaultSolver::new(&p, &vec![0.0; n], &a, &b, &cones, settings).ok()?;
    solver.solve();
    matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    )
    .then(|| DVector::from_vec(solver.solution.x.clone()))
}

/// [`static_forces`] for null spaces of dimension ≥ 2: bisection on `ρ`
/// (to [`RHO_BISECTION_TOL`]) over SOCP feasibility problems.
fn static_forces_bisection(G: &DMatrix<f64>, w: &DVector<f64>, mu: f64, f_max: f64) -> Option<(DVector<f64>, f64)> {
    let mut best = feasible_static_force(G, w, mu, 1.0, f_max)?;
    let (mut lo, mut hi) = (0.0, 1.0);
    while hi - lo > RHO_BISECTION_TOL {
        let mid = 0.5 * (lo + hi);
        match feasible_static_force(G, w, mu, mid, f_max) {
            Some(f) => {
                hi = mid;
                best = f;
            }
            None => lo = mid,
        }
    }
    // Report the ratio the returned force actually achieves.
    let nc = G.ncols() / 2;
    let rho = (0..nc)
        .map(|i| {
            if best[2 * i] <= 0.0 {
                f64::INFINITY
            } else {
                best[2 * i + 1].abs() / (mu * best[2 * i])
            }
        })
        .fold(0.0, f64::max);
    rho.is_finite().then_some((best, rho))
}

/// Search the initial-grasp family of `scenario` at its start pose; the
/// candidates that pass every check, best friction margin first (at most
/// `limit` of them, spread over the family). With
/// `task.initial_joint_angles_deg` given, that grasp alone, checked.
///
/// Stages: the contact links checked for the search
/// (`check_search_contacts`); the fingers without a contact parked
/// (`park_finger`); each contact finger's placements
/// (`finger_placements`); every combination evaluated
/// (`evaluate_combinations`); the passing ones ranked and spread.
pub fn initial_grasps(model: &Model, scenario: &Scenario, limit: usize) -> Result<Vec<GraspCandidate>, GraspError> {
    let settings = &scenario.planner;
    let q = scenario.task.start.to_q();
    let mut links = scenario.task.initial_contacts.clone();
    links.sort();
    if let Some(angles) = &scenario.task.initial_joint_angles_deg {
        let theta: Vec<f64> = angles.iter().map(|a| a.to_radians()).collect();
        return given_grasp(model, scenario, &links, theta).map(|c| vec![c]);
    }
    check_search_contacts(&links)?;
    let mut base = vec![0.0; model.n_joints];
    for f in 0..model.fingers.len() {
        if !links.iter().any(|l| l.finger == f) {
            park_finger(model, f, &mut base);
        }
    }
    let mut per_finger = links
        .iter()
        .map(|&l| finger_placements(model, settings.link_end_margin_m, l, q))
        .collect::<Result<Vec<_>, _>>()?;
    // Keep the product of the per-finger lists within the budget by
    // taking evenly spaced members of each list (deterministic).
    let cap = (COMBINATION_BUDGET as f64)
        .powf(1.0 / per_finger.len() as f64)
        .floor()
        .max(1.0) as usize;
    for cands in &mut per_finger {
        if cands.len() > cap {
            *cands = evenly_spaced(cands, cap);
        }
    }
    let (mut found, touching) = evaluate_combinations(model, scenario, &links, &base, &per_finger);
    let required = 1.0 - settings.rolling_friction_margin;
    if found.is_empty() {
        if touching == 0 {
            return Err(GraspError::Input(FieldError::new(
                "task.initial_contacts",
                format!(
                    "no placement of the contact links touches the object without penetration (searched {} placements)",
                    per_finger.iter().map(|c| c.len()).product::<usize>()
                ),
            )));
        }
        return Err(GraspError::NoEquilibrium {
            placements: touching,
            required,
        });
    }
    found.sort_by(|a, b| b.friction_margin.total_cmp(&a.friction_margin));
    if found.len() > limit && limit > 0 {
        // Keep the best, then spread the rest over the ranking.
        found = evenly_spaced(&found, limit);
    }
    Ok(found)
}

/// `count` members of `v` at evenly spaced positions, the first included.
fn evenly_spaced<T: Clone>(v: &[T], count: usize) -> Vec<T> {
    let stride = v.len() as f64 / count as f64;
    (0..count).map(|i| v[(i as f64 * stride) as usize].clone()).collect()
}

/// The contact links the search handles: one per finger, none on a first
/// link.
fn check_search_contacts(links: &[LinkRef]) -> Result<(), GraspError> {
    for w in links.windows(2) {
        if w[0].finger == w[1].finger {
            return Err(FieldError::new(
                "task.initial_contacts",
                "the grasp search handles one initial contact per finger; give task.initial_joint_angles_deg",
            )
            .into());
        }
    }
    if let Some(l) = links.iter().find(|l| l.link == 0) {
        return Err(FieldError::new(
            "task.initial_contacts",
            format!(
                "the grasp search needs contacts on a finger's second link or later (finger {} link {} is a first link); give task.initial_joint_angles_deg",
                l.finger, l.link
            ),
        ).into());
    }
    Ok(())
}

/// The placements of contact link `l`'s finger ([`finger_candidates`])
/// whose other links stay off the object; an error if there is none.
fn finger_placements(
    model: &Model,
    link_end_margin: f64,
    l: LinkRef,
    q: [f64; 3],
) -> Result<Vec<(Vec<f64>, Placement)>, GraspError> {
    let cands: Vec<(Vec<f64>, Placement)> = finger_candidates(model, link_end_margin, l, q)
        .into_iter()
        .filter(|(th, _, _)| others_clear(model, l, q, th))
        .map(|(th, _, pl)| (th, pl))
        .collect();
    if cands.is_empty() {
        return Err(FieldError::new(
            "task.initial_contacts",
            format!(
                "finger {} link {} cannot touch the object at the start pose without another link entering it",
                l.finger, l.link
            ),
        )
        .into());
    }
    Ok(cands)
}

/// Whether every link of `l`'s finger other than `l` is off the object
/// (positive distance) at pose `q` with joint angles `theta`.
fn others_clear(model: &Model, l: LinkRef, q: [f64; 3], theta: &[f64]) -> bool {
    (0..model.fingers[l.finger].links.len())
        .filter(|&j| j != l.link)
        .all(|j| {
            link_object_distance(
                model,
                LinkRef {
                    finger: l.finger,
                    link: j,
                },
                q,
                theta,
            ) > 0.0
        })
}

/// Every combination of one placement per contact finger over the parked
/// hand `base`, evaluated ([`evaluate`]): the candidates with the required
/// friction margin, and how many combinations touched without penetration.
fn evaluate_combinations(
    model: &Model,
    scenario: &Scenario,
    links: &[LinkRef],
    base: &[f64],
    per_finger: &[Vec<(Vec<f64>, Placement)>],
) -> (Vec<GraspCandidate>, usize) {
    let required = 1.0 - scenario.planner.rolling_friction_margin;
    // Every combination of the per-finger lists, the first finger's index
    // running fastest.
    let mut combinations = Vec::new();
    let mut idx = vec![0usize; links.len()];
    'outer: loop {
        combinations.push(idx.clone());
        for i in 0..links.len() {
            idx[i] += 1;
            if idx[i] < per_finger[i].len() {
                continue 'outer;
            }
            idx[i] = 0;
        }
        break;
    }
    // Checked in parallel, gathered in that order (the same family at any
    // thread count).
    let checked: Vec<Result<GraspCandidate, EvalError>> = combinations
        .par_iter()
        .map(|idx| {
            let mut theta = base.to_vec();
            for (i, &l) in links.iter().enumerate() {
                let (th, _) = &per_finger[i][idx[i]];
                let off = model.fingers[l.finger].offset;
                let n = model.fingers[l.finger].links.len();
                theta[off..off + n].copy_from_slice(&th[off..off + n]);
            }
            evaluate(model, scenario, links, theta, SEARCH_GAP_TOL)
        })
        .collect();
    let mut found = Vec::new();
    let mut touching = 0;
    for (idx, c) in combinations.iter().zip(checked) {
        match c {
            Ok(mut c) => {
                touching += 1;
                if c.friction_margin >= required {
                    c.placements = (0..links.len()).map(|i| per_finger[i][idx[i]].1.clone()).collect();
                    found.push(c);
                }
            }
            Err(EvalError::Equilibrium) => touching += 1,
            Err(EvalError::Geometry(_)) => {}
        }
    }
    (found, touching)
}

/// Check one candidate — gaps within `gap_tol`, geometry, static forces
/// inside the friction cones within the grip budget — and report it.
fn evaluate(
    model: &Model,
    scenario: &Scenario,
    links: &[LinkRef],
    theta: Vec<f64>,
    gap_tol: f64,
) -> Result<GraspCandidate, EvalError> {
    let q = scenario.task.start.to_q();
    let zero_t = vec![0.0; model.n_joints];
    let sides: Vec<f64> = links.iter().map(|&l| contact_side(model, l, q, &theta)).collect();
    let kin: Vec<_> = links
        .iter()
        .zip(&sides)
        .map(|(&l, &side)| contact_kinematics(model, l, side, q, [0.0; 3], &theta, &zero_t))
        .collect();
    if let Some(k) = kin.iter().find(|k| k.gap.abs() > gap_tol) {
        return Err(EvalError::Geometry(format!(
            "finger {} link {} does not touch the object: gap {:.6} m",
            k.link.finger, k.link.link, k.gap
        )));
    }
    check_geometry(model, &scenario.planner, links, &kin, q, &theta)
        .map_err(|e| EvalError::Geometry(format!("the grasp is invalid: {e}")))?;
    let mut G = DMatrix::zeros(3, 2 * links.len());
    for (i, k) in kin.iter().enumerate() {
        G.set_column(2 * i, &k.g_n);
        G.set_column(2 * i + 1, &k.g_t);
    }
    let go = model.object_gravity();
    let wrench = DVector::from_vec(vec![-go[0], -go[1], -go[2]]);
    let (f, rho) = static_forces(&G, &wrench, model.mu, grip_limit(model)).ok_or(EvalError::Equilibrium)?;
    Ok(GraspCandidate {
        theta,
        contact_s: kin.iter().map(|k| k.s).collect(),
        sides,
        links: links.to_vec(),
        forces: (0..links.len()).map(|i| [f[2 * i], f[2 * i + 1]]).collect(),
        friction_margin: 1.0 - rho,
        placements: Vec::new(),
    })
}

/// The grasp `incumbent` (a searched one) with its contact fingers placed
/// as `placements` say ([`place_finger`], one per contact link, in its
/// order) and every other joint kept: `Some` when it passes every check
/// of the searched family — the contact inside the link, the finger's
/// other links off the object, zero gap, geometry, static equilibrium
/// within the grip budget with the friction margin
/// `1 − rolling_friction_margin` — else `None`. Refinement moves the
/// grasp continuously with it.
pub fn placed_grasp(
    model: &Model,
    scenario: &Scenario,
    incumbent: &GraspCandidate,
    placements: &[Placement],
) -> Option<GraspCandidate> {
    if placements.len() != incumbent.links.len() {
        return None;
    }
    let q = scenario.task.start.to_q();
    let mut theta = incumbent.theta.clone();
    for (&l, pl) in incumbent.links.iter().zip(placements) {
        let (th, _) = place_finger(model, scenario.planner.link_end_margin_m, l, q, pl)?;
        if !others_clear(model, l, q, &th) {
            return None;
        }
        let f = &model.fingers[l.finger];
        theta[f.offset..f.offset + f.links.len()].copy_from_slice(&th[f.offset..f.offset + f.links.len()]);
    }
    let mut c = evaluate(model, scenario, &incumbent.links, theta, SEARCH_GAP_TOL).ok()?;
    if c.friction_margin < 1.0 - scenario.planner.rolling_friction_margin {
        return None;
    }
    c.placements = placements.to_vec();
    Some(c)
}

/// The scenario's fixed initial joint angles, checked (gaps to [`GIVEN_GAP_TOL`]).
fn given_grasp(
    model: &Model,
    scenario: &Scenario,
    links: &[LinkRef],
    theta: Vec<f64>,
) -> Result<GraspCandidate, GraspError> {
    let field = "task.initial_joint_angles_deg";
    let required = 1.0 - scenario.planner.rolling_friction_margin;
    let c = evaluate(model, scenario, links, theta, GIVEN_GAP_TOL).map_err(|e| match e {
        EvalError::Geometry(r) => GraspError::Input(FieldError::new(field, r)),
        EvalError::Equilibrium => GraspError::NoEquilibrium {
            placements: 1,
            required,
        },
    })?;
    if c.friction_margin < required {
        return Err(GraspError::NoEquilibrium {
            placements: 1,
            required,
        });
    }
    Ok(c)
}

/// The grip budget in N: [`GRIP_BUDGET`] times the object's weight.
pub fn grip_limit(model: &Model) -> f64 {
    GRIP_BUDGET * model.object.mass * (model.gravity[0].hypot(model.gravity[1])).max(MIN_GRAVITY_M_S2)
}

impl GraspCandidate {
    /// The state at rest in this grasp at the start pose.
    pub fn state(&self, q: [f64; 3]) -> HandObjectState {
        HandObjectState {
            q,
            q_dot: [0.0; 3],
            theta: self.theta.clone(),
            theta_dot: vec![0.0; self.theta.len()],
        }
    }
}
