//! The verifier's analytic ellipse–capsule signed gap
//! (`wholearm_verify::contact::segment_gap`) against parry2d's, over random
//! poses (DESIGN.md: the verifier's geometry is its own; parry2d is an
//! independent check of it).
//!
//! Two parry shapes stand for the ellipse:
//! - an exact ellipse as a custom support map (GJK for separated poses, EPA
//!   for penetrating ones): the two must agree to the iterative solvers'
//!   tolerance;
//! - the convex polygon the rapier reference uses ([`ellipse_polygon`]),
//!   whose boundary lies within `δ = max(a, b)·(1 − cos(π/n))/(1 + cos(π/n))`
//!   of the ellipse (Hausdorff distance; signed distances of convex sets
//!   move by at most that): the two must agree to `δ`.
//!
//! Poses: the ellipse of the paper (0.185 × 0.15 m) at a random angle at the
//! origin; a link segment of random length 0.1–0.3 m, random direction and
//! position, radius 0 (the scenarios' lines) or 1 cm; kept when the
//! verifier's gap is in `[−2 mm, 50 mm]` (contact and near-contact: the
//! verifier's gap is exact for shallow penetration only). Seeded, so the
//! figures printed are reproducible.

use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::query::{self, details::contact_support_map_support_map};
use parry2d_f64::shape::{Capsule, ConvexPolygon, SupportMap};
use wholearm_reference::ellipse_polygon;
use wholearm_verify::contact::segment_gap;
use wholearm_verify::world::ObjectModel;

const A: f64 = 0.185;
const B: f64 = 0.15;

/// An ellipse with semi-axes `a` (local x) and `b` (local y) as a parry support map:
/// `s(d) = (a² d_x, b² d_y) / √(a² d_x² + b² d_y²)`.
struct Ellipse {
    a: f64,
    b: f64,
}

impl SupportMap for Ellipse {
    fn local_support_point(&self, dir: Vector) -> Vector {
        let (a2, b2) = (self.a * self.a, self.b * self.b);
        let h = (a2 * dir.x * dir.x + b2 * dir.y * dir.y).sqrt();
        if h == 0.0 {
            return Vector::new(self.a, 0.0);
        }
        Vector::new(a2 * dir.x / h, b2 * dir.y / h)
    }
}

/// xorshift64*: a small seeded generator, uniform in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

struct Case {
    phi: f64,
    start: [f64; 2],
    end: [f64; 2],
    radius: f64,
    gap: f64,
}

fn cases(n: usize, seed: u64) -> Vec<Case> {
    let obj = ObjectModel {
        a: A,
        b: B,
        mass: 3.0,
        inertia: 0.0425,
    };
    let mut rng = Rng(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let phi = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let radius = if rng.next() < 0.5 { 0.0 } else { 0.01 };
        let len = rng.range(0.1, 0.3);
        let alpha = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let u = [alpha.cos(), alpha.sin()];
        // A segment point near the ellipse's boundary, then the segment through it.
        let beta = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let rho = rng.range(0.12, 0.26);
        let along = rng.range(-1.1, 0.1) * len;
        let start = [rho * beta.cos() + along * u[0], rho * beta.sin() + along * u[1]];
        let g = segment_gap(&obj, [0.0, 0.0, phi], start, u, len, radius);
        if (-0.002..=0.05).contains(&g.d) {
            let end = [start[0] + len * u[0], start[1] + len * u[1]];
            out.push(Case {
                phi,
                start,
                end,
                radius,
                gap: g.d,
            });
        }
    }
    out
}

fn capsule(c: &Case) -> Capsule {
    Capsule::new(
        Vector::new(c.start[0], c.start[1]),
        Vector::new(c.end[0], c.end[1]),
        c.radius,
    )
}

/// parry's GJK stops when its distance bounds agree to `√(10 ε)` relative
/// (`parry2d::query::gjk`, `eps_tol = 10 ε`), about 4.7e-8 of the distance.
fn gjk_tolerance(d: f64) -> f64 {
    (10.0 * f64::EPSILON).sqrt() * d.abs() + 1e-11
}

/// parry's signed distance between the exact ellipse (at angle `phi`, origin) and the case's capsule.
fn exact_parry_gap(c: &Case) -> f64 {
    let ellipse = Ellipse { a: A, b: B };
    let pos12 = Pose::new(Vector::ZERO, c.phi).inverse();
    contact_support_map_support_map(&pos12, &ellipse, &capsule(c), 1.0)
        .expect("within the prediction distance")
        .dist
}

#[test]
fn analytic_gap_matches_parry_exact_ellipse() {
    let (mut max_sep, mut max_pen, mut n_pen) = (0.0f64, 0.0f64, 0);
    for c in cases(2000, 0x5eed_0001) {
        let d = (exact_parry_gap(&c) - c.gap).abs();
        assert!(d <= gjk_tolerance(c.gap), "gap {} vs parry: |Δ| = {d}", c.gap);
        if c.gap < 0.0 {
            n_pen += 1;
            max_pen = max_pen.max(d);
        } else {
            max_sep = max_sep.max(d);
        }
    }
    eprintln!(
        "exact ellipse (support map): max |gap − parry| = {max_sep:.2e} m separated, {max_pen:.2e} m penetrating ({n_pen} cases)"
    );
    assert!(n_pen > 50, "the sample covers penetration ({n_pen} cases)");
}

/// Per polygon resolution: the largest |verifier − parry| over separated
/// and penetrating poses, and the penetrating poses where parry's polygon
/// answer is off by more than the facet bound.
fn polygon_check(n: usize) -> (f64, f64, f64, Vec<Case>) {
    let pts: Vec<Vector> = ellipse_polygon(A, B, n)
        .into_iter()
        .map(|p| Vector::new(p[0], p[1]))
        .collect();
    let poly = ConvexPolygon::from_convex_polyline(pts).expect("convex");
    let c_n = (std::f64::consts::PI / n as f64).cos();
    let delta = A.max(B) * (1.0 - c_n) / (1.0 + c_n);
    let (mut max_sep, mut max_pen) = (0.0f64, 0.0f64);
    let mut off = Vec::new();
    for c in cases(2000, 0x5eed_0002) {
        let pos_obj = Pose::new(Vector::ZERO, c.phi);
        let contact = query::contact(&pos_obj, &poly, &Pose::IDENTITY, &capsule(&c), 1.0)
            .expect("supported")
            .expect("within the prediction distance");
        let d = (contact.dist - c.gap).abs();
        if c.gap >= 0.0 {
            max_sep = max_sep.max(d);
        } else if d > delta + gjk_tolerance(c.gap) {
            off.push(c);
        } else {
            max_pen = max_pen.max(d);
        }
    }
    (delta, max_sep, max_pen, off)
}

#[test]
fn analytic_gap_matches_parry_polygon_within_facet_error() {
    for n in [64usize, 128] {
        let (delta, sep, pen, off) = polygon_check(n);
        eprintln!(
            "{n}-gon: max |gap − parry| = {sep:.2e} m separated, {pen:.2e} m penetrating; facet bound δ = {delta:.2e} m"
        );
        assert!(sep <= delta + 1e-9, "{n}-gon separated: {sep} > {delta}");
        assert!(
            off.is_empty(),
            "{n}-gon: {} penetrating poses off by more than δ",
            off.len()
        );
    }
}

/// Finding: with 256 vertices and more (the rapier reference uses 256),
/// parry 0.31's EPA sometimes under-reports the penetration of a polygon by a
/// radius-0 capsule (e.g. 0.33 mm for 1.86 mm). Separated poses (GJK) stay
/// within the facet bound; at the penetrating poses where the polygon answer
/// is off, parry's exact-ellipse answer agrees with the verifier, so the
/// disagreement is parry's polygon EPA, not the verifier's gap.
#[test]
fn fine_polygon_penetration_disagreements_are_parrys_epa() {
    let (delta, sep, pen, off) = polygon_check(256);
    eprintln!(
        "256-gon: max |gap − parry| = {sep:.2e} m separated, {pen:.2e} m penetrating where EPA converged; \
         δ = {delta:.2e} m; {} penetrating poses off by more than δ: {:?}",
        off.len(),
        off.iter().map(|c| c.gap).collect::<Vec<_>>()
    );
    assert!(sep <= delta + 1e-9, "256-gon separated: {sep} > {delta}");
    assert!(pen <= delta + 1e-9);
    for c in &off {
        let d = (exact_parry_gap(c) - c.gap).abs();
        assert!(d <= gjk_tolerance(c.gap), "gap {} vs parry exact ellipse: {d}", c.gap);
    }
}
