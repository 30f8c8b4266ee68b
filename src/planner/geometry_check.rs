//! The geometric admissibility of a state along a segment: every contact
//! inside its link, no penetration between any two bodies (object, palm,
//! links), no link that is not in contact touching the object (that would
//! be a new whole-arm contact), joints within their limits and jointed
//! neighbours not folded onto each other.
//!
//! [`check_geometry`] takes the pose; [`check_geometry_at`] the instant's
//! [`Frames`] (the inverse problem's hot loop, same outcome: the frames' real
//! parts are bit-identical to the pose-based kinematics). The checks run in
//! a fixed order and the first failure is reported.

use wholearm_formats::scenario::{LinkRef, PlannerSettings};

use crate::dual::V2;
use crate::geometry::{ContactKinematics, link_object_distance_at, palm_object_distance_at, segment_distance};
use crate::inverse::{Body, Failure};
use crate::model::{Frames, Model};

/// Largest relative angle between jointed links (170°): beyond it the two
/// links fold onto each other.
pub const MAX_FOLD_RAD: f64 = 170.0 * std::f64::consts::PI / 180.0;
/// A link not in contact that is found this little inside the object has
/// just touched it (within a step): a new contact, not a penetration, m.
pub const TOUCH_DEPTH: f64 = 1e-4;
/// Penetration depth of the object into the palm tolerated as round-off, m.
const PENETRATION_TOL: f64 = 1e-9;
/// A first link is tested against the palm from this fraction of its length
/// past its base joint, which sits on the palm.
const PALM_JOINT_TRIM: f64 = 1e-6;
/// Relative margin of the bounding-box pre-test of [`boxes_apart`].
const BOX_REL_MARGIN: f64 = 1e-6;
/// Absolute margin of the bounding-box pre-test of [`boxes_apart`], m.
const BOX_ABS_MARGIN: f64 = 1e-12;
/// Angles within this of [`MAX_FOLD_RAD`] get the exact test of [`folded`],
/// rad (far above the round-off of `atan2(sin θ, cos θ)`).
const FOLD_SHORTCUT_MARGIN: f64 = 1e-9;

/// Check the geometry of the state at pose `q` and joint angles `theta`:
/// contacts (`kin`, of the links `contacts`) on their links, no penetration
/// of any other body, no new contact, joint limits.
pub fn check_geometry(
    model: &Model,
    settings: &PlannerSettings,
    contacts: &[LinkRef],
    kin: &[ContactKinematics],
    q: [f64; 3],
    theta: &[f64],
) -> Result<(), Failure> {
    let zero = vec![0.0; theta.len()];
    let fr = model.frames(q, [0.0; 3], theta, &zero);
    check_geometry_at(model, settings, contacts, kin, &fr, theta)
}

/// [`check_geometry`] at the instant of `fr` (joint angles `theta`), in
/// this order: contacts on their links; object clear of the palm; per link,
/// its joint limit, its distance to the object (links not in `contacts`)
/// and to the palm; the links clear of each other.
pub fn check_geometry_at<J>(
    model: &Model,
    settings: &PlannerSettings,
    contacts: &[LinkRef],
    kin: &[ContactKinematics<J>],
    fr: &Frames,
    theta: &[f64],
) -> Result<(), Failure> {
    check_contacts_on_links(model, settings, kin)?;
    check_object_clear_of_palm(model, fr)?;
    for l in model.links() {
        check_joint_limit(model, l, theta)?;
        if !contacts.contains(&l) {
            check_link_clear_of_object(model, fr, l)?;
        }
        check_link_clear_of_palm(model, fr, l)?;
    }
    check_links_clear_of_each_other(model, fr, theta)
}

/// Every contact at least `link_end_margin_m` from both ends of its link.
fn check_contacts_on_links<J>(
    model: &Model,
    settings: &PlannerSettings,
    kin: &[ContactKinematics<J>],
) -> Result<(), Failure> {
    for kc in kin {
        let len = model.link(kc.link).length;
        if kc.s < settings.link_end_margin_m || kc.s > len - settings.link_end_margin_m {
            return Err(Failure::ContactOffLink { link: kc.link, s: kc.s });
        }
    }
    Ok(())
}

/// The object does not sink into the palm by more than [`PENETRATION_TOL`].
fn check_object_clear_of_palm(model: &Model, fr: &Frames) -> Result<(), Failure> {
    let (c, u) = (V2::new(fr.q[0].re, fr.q[1].re), fr.u.value());
    let palm_gap = palm_object_distance_at(model, c, u);
    if palm_gap < -PENETRATION_TOL {
        return Err(Failure::Penetration {
            a: Body::Object,
            b: Body::Palm,
            depth: -palm_gap,
        });
    }
    Ok(())
}

/// Joint `l` within its limits (if it has any).
fn check_joint_limit(model: &Model, l: LinkRef, theta: &[f64]) -> Result<(), Failure> {
    if let Some((lo, hi)) = model.link(l).limits {
        let j = model.joint_index(l);
        if theta[j] < lo || theta[j] > hi {
            return Err(Failure::JointLimit { joint: j });
        }
    }
    Ok(())
}

/// A link not in contact stays off the object: deeper than [`TOUCH_DEPTH`]
/// is a penetration, touching (distance ≤ 0) a new contact.
fn check_link_clear_of_object(model: &Model, fr: &Frames, l: LinkRef) -> Result<(), Failure> {
    let d = link_object_distance_at(model, fr, l);
    if d < -TOUCH_DEPTH {
        return Err(Failure::Penetration {
            a: Body::Link(l),
            b: Body::Object,
            depth: -d,
        });
    }
    if d <= 0.0 {
        return Err(Failure::NewContact { link: l });
    }
    Ok(())
}

/// Link `l`'s segment `(p_k, p_{k+1})` from the frames.
fn link_segment_at(model: &Model, fr: &Frames, l: LinkRef) -> ([f64; 2], [f64; 2]) {
    let j = model.joint_index(l);
    (fr.p[j].value().re(), fr.tip[j].value().re())
}

/// Link `l` (thickened by its radius) clear of the palm segment; a first
/// link from just past its base joint ([`PALM_JOINT_TRIM`]).
fn check_link_clear_of_palm(model: &Model, fr: &Frames, l: LinkRef) -> Result<(), Failure> {
    let (mut a0, a1) = link_segment_at(model, fr, l);
    if l.link == 0 {
        let trim = PALM_JOINT_TRIM;
        a0 = [a0[0] + trim * (a1[0] - a0[0]), a0[1] + trim * (a1[1] - a0[1])];
    }
    let radius = model.link(l).radius;
    if boxes_apart(a0, a1, model.palm[0], model.palm[1], radius) {
        return Ok(());
    }
    let d = segment_distance(a0, a1, model.palm[0], model.palm[1]) - radius;
    if d <= 0.0 {
        return Err(Failure::Penetration {
            a: Body::Link(l),
            b: Body::Palm,
            depth: -d,
        });
    }
    Ok(())
}

/// Every pair of links clear of each other (thickened by their radii);
/// jointed neighbours instead must not fold onto each other ([`folded`]).
/// Pairs in the order of [`Model::links`] (each link with the links after
/// it), finger by finger and link by link.
fn check_links_clear_of_each_other(model: &Model, fr: &Frames, theta: &[f64]) -> Result<(), Failure> {
    let fingers = &model.fingers;
    for (fa, finger_a) in fingers.iter().enumerate() {
        for (ia, link_a) in finger_a.links.iter().enumerate() {
            let la = LinkRef { finger: fa, link: ia };
            let (a0, a1) = link_segment_at(model, fr, la);
            for (fb, finger_b) in fingers.iter().enumerate().skip(fa) {
                let first = if fb == fa { ia + 1 } else { 0 };
                for (ib, link_b) in finger_b.links.iter().enumerate().skip(first) {
                    let lb = LinkRef { finger: fb, link: ib };
                    if fb == fa && ib == ia + 1 {
                        if folded(theta[finger_b.offset + ib]) {
                            return Err(Failure::Penetration {
                                a: Body::Link(la),
                                b: Body::Link(lb),
                                depth: 0.0,
                            });
                        }
                        continue;
                    }
                    let (b0, b1) = link_segment_at(model, fr, lb);
                    let (ra, rb) = (link_a.radius, link_b.radius);
                    if boxes_apart(a0, a1, b0, b1, ra + rb) {
                        continue;
                    }
                    let d = segment_distance(a0, a1, b0, b1) - ra - rb;
                    if d <= 0.0 {
                        return Err(Failure::Penetration {
                            a: Body::Link(la),
                            b: Body::Link(lb),
                            depth: -d,
                        });
                    }
                }
            }
        }
    }
    Ok(())
}

/// Whether the bounding boxes of segments `[a0, a1]` and `[b0, b1]` are
/// clearly farther apart than `clearance`: then so are the segments (the box
/// gap is a lower bound of their distance), and the computed
/// [`segment_distance`] exceeds `clearance` too (the margins
/// [`BOX_REL_MARGIN`], [`BOX_ABS_MARGIN`] dwarf its round-off), so the exact
/// test can be skipped without changing its outcome.
fn boxes_apart(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2], clearance: f64) -> bool {
    let gap = |i: usize| {
        let (alo, ahi) = (a0[i].min(a1[i]), a0[i].max(a1[i]));
        let (blo, bhi) = (b0[i].min(b1[i]), b0[i].max(b1[i]));
        (blo - ahi).max(alo - bhi).max(0.0)
    };
    let (gx, gz) = (gap(0), gap(1));
    let bound = clearance * (1.0 + BOX_REL_MARGIN) + BOX_ABS_MARGIN;
    gx * gx + gz * gz > bound * bound
}

/// Whether the relative joint angle `theta` folds two jointed links onto
/// each other: `|atan2(sin θ, cos θ)| > MAX_FOLD_RAD`. An angle clearly
/// inside `±MAX_FOLD_RAD` (by [`FOLD_SHORTCUT_MARGIN`]) is decided without
/// the trigonometry.
fn folded(theta: f64) -> bool {
    if theta.abs() < MAX_FOLD_RAD - FOLD_SHORTCUT_MARGIN {
        return false;
    }
    theta.sin().atan2(theta.cos()).abs() > MAX_FOLD_RAD
}
