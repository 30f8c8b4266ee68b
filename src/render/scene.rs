//! What is drawn at one instant: link segments, object pose, contacts and
//! their forces, computed with the planner's [`Model`] from a state.

use wholearm_formats::mode::{ContactKind, ModeLabel};
use wholearm_formats::plan::{Plan, PlannedSample, State};

use super::RenderOptions;
use wholearm_planner::model::Model;

/// How a link is drawn: the paper draws a rolling contact's link thick and a
/// sliding one's thin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// Not in contact.
    Free,
    /// In rolling contact.
    Rolling,
    /// In sliding contact.
    Sliding,
}

impl LinkKind {
    /// CSS class suffix and JSON code.
    pub fn name(self) -> &'static str {
        match self {
            LinkKind::Free => "free",
            LinkKind::Rolling => "rolling",
            LinkKind::Sliding => "sliding",
        }
    }
}

/// One link at an instant, world frame, m.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkDraw {
    /// Finger, 0-based.
    pub finger: usize,
    /// Link, 0-based.
    pub link: usize,
    /// Joint point `p_k`.
    pub from: [f64; 2],
    /// Next joint point (or tip) `p_{k+1}`.
    pub to: [f64; 2],
    /// Contact kind.
    pub kind: LinkKind,
}

/// One planned contact at an instant.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactDraw {
    /// Finger, 0-based.
    pub finger: usize,
    /// Link, 0-based.
    pub link: usize,
    /// Rolling (else sliding).
    pub rolling: bool,
    /// Contact point on the object, world frame, m.
    pub point: [f64; 2],
    /// Inward normal `N` of the object's surface at the point (unit).
    pub normal: [f64; 2],
    /// Normal force on the object, N.
    pub f_n: f64,
    /// Tangential force on the object along `T = N` rotated +90°, N.
    pub f_t: f64,
    /// The force on the object `f_N N + f_T T`, world frame, N.
    pub force: [f64; 2],
}

/// Everything drawn at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time, s (the sample's own time).
    pub t_s: f64,
    /// Object pose `(x, z, φ)`.
    pub object: [f64; 3],
    /// Every link, in finger order.
    pub links: Vec<LinkDraw>,
    /// Planned contacts (empty for rollouts, whose forces are not recorded).
    pub contacts: Vec<ContactDraw>,
    /// Mode label in force at this instant.
    pub mode: String,
}

/// The plan's frames and the drawing's fixed quantities.
pub struct Scene {
    /// One frame per planned sample.
    pub frames: Vec<Frame>,
    /// World box `[x_min, z_min, x_max, z_max]` holding every planned pose.
    pub bbox: [f64; 4],
    /// Draw `z` down the page (gravity has `g_z > 0`).
    pub z_down: bool,
    /// Force arrow length per newton, m/N.
    pub force_scale_m_per_n: f64,
    /// Length of the drawn friction cones' axis, m: the longest arrow's, in
    /// [`CONE_LEN_M`].
    pub cone_len_m: f64,
}

impl Scene {
    /// Frames of every planned sample of a validated `plan`.
    pub fn new(model: &Model, plan: &Plan, options: &RenderOptions) -> Scene {
        let mut frames: Vec<Frame> = plan.states.iter().map(|s| plan_frame(model, plan, s)).collect();
        // The last sample carries no forces (no step follows it); its links
        // are still in the last segment's contacts.
        if let [.., prev, last] = frames.as_mut_slice()
            && last.contacts.is_empty()
        {
            for (l, p) in last.links.iter_mut().zip(&prev.links) {
                l.kind = p.kind;
            }
        }
        let (a, b) = (model.object.a, model.object.b);
        let r = a.max(b);
        let mut bbox = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        let mut grow = |p: [f64; 2], pad: f64| {
            bbox[0] = bbox[0].min(p[0] - pad);
            bbox[1] = bbox[1].min(p[1] - pad);
            bbox[2] = bbox[2].max(p[0] + pad);
            bbox[3] = bbox[3].max(p[1] + pad);
        };
        for p in model.palm {
            grow(p, 0.0);
        }
        for f in &frames {
            grow([f.object[0], f.object[1]], r);
            for l in &f.links {
                grow(l.from, 0.0);
                grow(l.to, 0.0);
            }
        }
        let goal = plan.scenario.task.goal;
        grow([goal.x_m, goal.z_m], r);
        let pad = BBOX_PAD_M;
        let bbox = [bbox[0] - pad, bbox[1] - pad, bbox[2] + pad, bbox[3] + pad];
        let max_force = frames
            .iter()
            .flat_map(|f| &f.contacts)
            .map(|c| norm(c.force))
            .fold(0.0, f64::max);
        let force_scale_m_per_n = options.force_scale_m_per_n.unwrap_or_else(|| auto_scale(max_force));
        Scene {
            frames,
            bbox,
            z_down: model.gravity[1] >= 0.0,
            force_scale_m_per_n,
            cone_len_m: (force_scale_m_per_n * max_force).clamp(CONE_LEN_M[0], CONE_LEN_M[1]),
        }
    }

    /// Index of the frame nearest to time `t` (frames are in time order).
    pub fn nearest(&self, t: f64) -> usize {
        let i = self.frames.partition_point(|f| f.t_s < t);
        if i == 0 {
            return 0;
        }
        if i == self.frames.len() {
            return i - 1;
        }
        if (self.frames[i].t_s - t).abs() < (t - self.frames[i - 1].t_s).abs() {
            i
        } else {
            i - 1
        }
    }
}

/// Margin around every drawn body in the world box, m.
const BBOX_PAD_M: f64 = 0.03;
/// Shortest and longest drawn friction cone axis, m.
const CONE_LEN_M: [f64; 2] = [0.05, 0.15];
/// The largest planned force is drawn at most this long, m.
const LONGEST_ARROW_M: f64 = 0.15;
/// Force scale when no force is planned, m/N.
const DEFAULT_FORCE_SCALE_M_PER_N: f64 = 0.01;

/// A round force scale (1, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 × 10^k m/N) that
/// draws `max_force` at most [`LONGEST_ARROW_M`] long.
fn auto_scale(max_force: f64) -> f64 {
    if !(max_force.is_finite() && max_force > 0.0) {
        return DEFAULT_FORCE_SCALE_M_PER_N;
    }
    let raw = LONGEST_ARROW_M / max_force;
    let base = 10f64.powf(raw.log10().floor());
    let m = raw / base;
    let nice = [8.0, 6.0, 5.0, 4.0, 3.0, 2.5, 2.0, 1.5, 1.0]
        .into_iter()
        .find(|&k| m >= k)
        .unwrap_or(1.0);
    nice * base
}

/// Euclidean norm of a planar vector.
pub fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// Times closer than this many plan steps are the same instant.
const SAME_TIME_STEPS: f64 = 0.25;

/// The mode label of the plan's segment in force at `t` (at a switching
/// time, the segment that starts there).
pub fn plan_mode_at(plan: &Plan, t: f64) -> String {
    let eps = SAME_TIME_STEPS * plan.dt_s;
    plan.segments
        .iter()
        .find(|s| t >= s.t0_s - eps && t < s.t1_s - eps)
        .or(plan.segments.last())
        .map_or_else(String::new, |s| s.mode.to_string())
}

fn plan_frame(model: &Model, plan: &Plan, s: &PlannedSample) -> Frame {
    let mut links = links_at(model, &s.state);
    let q = s.state.object;
    let contacts: Vec<ContactDraw> = s
        .contacts
        .iter()
        .map(|c| {
            let normal = inward_normal(model, q, c.point_m);
            let tangent = [-normal[1], normal[0]];
            ContactDraw {
                finger: c.finger,
                link: c.link,
                rolling: c.mode == ContactKind::Rolling,
                point: c.point_m,
                normal,
                f_n: c.f_n,
                f_t: c.f_t,
                force: [
                    c.f_n * normal[0] + c.f_t * tangent[0],
                    c.f_n * normal[1] + c.f_t * tangent[1],
                ],
            }
        })
        .collect();
    // A palm contact (a goal on the palm) marks no link.
    for (c, _) in contacts.iter().zip(&s.contacts).filter(|(_, pc)| !pc.is_palm()) {
        if let Some(l) = links.iter_mut().find(|l| l.finger == c.finger && l.link == c.link) {
            l.kind = if c.rolling {
                LinkKind::Rolling
            } else {
                LinkKind::Sliding
            };
        }
    }
    Frame {
        t_s: s.t_s,
        object: q,
        links,
        contacts,
        mode: plan_mode_at(plan, s.t_s),
    }
}

/// A rollout's frame: poses from `state`, link kinds from the realised
/// `mode` label (the verifier's syntax; palm tokens are ignored).
pub fn state_frame(model: &Model, state: &State, t_s: f64, mode: &ModeLabel) -> Frame {
    let mut links = links_at(model, state);
    for (finger, link, rolling) in label_links(model, mode) {
        if let Some(l) = links.iter_mut().find(|l| l.finger == finger && l.link == link) {
            l.kind = if rolling { LinkKind::Rolling } else { LinkKind::Sliding };
        }
    }
    Frame {
        t_s,
        object: state.object,
        links,
        contacts: Vec::new(),
        mode: mode.to_string(),
    }
}

fn links_at(model: &Model, state: &State) -> Vec<LinkDraw> {
    let mut out = Vec::with_capacity(model.n_joints);
    for f in 0..model.fingers.len() {
        let (points, _) = model.finger_points::<f64>(f, &state.joint_angles_rad);
        for k in 0..points.len() - 1 {
            out.push(LinkDraw {
                finger: f,
                link: k,
                from: points[k].re(),
                to: points[k + 1].re(),
                kind: LinkKind::Free,
            });
        }
    }
    out
}

/// Inward unit normal of the object's ellipse at pose `q` at the boundary
/// point `p` (the gradient of `(u/a)² + (v/b)²` in the body frame, negated).
pub fn inward_normal(model: &Model, q: [f64; 3], p: [f64; 2]) -> [f64; 2] {
    let (a, b) = (model.object.a, model.object.b);
    let (s, c) = q[2].sin_cos();
    let d = [p[0] - q[0], p[1] - q[1]];
    let (u, v) = (d[0] * c + d[1] * s, -d[0] * s + d[1] * c);
    let (gu, gv) = (u / (a * a), v / (b * b));
    let g = [gu * c - gv * s, gu * s + gv * c];
    let n = norm(g);
    if n > 0.0 { [-g[0] / n, -g[1] / n] } else { [0.0, 0.0] }
}

/// Contacts of a mode label: `(finger, link, rolling)`, 0-based, resolved
/// on `model`'s hand; palm contacts are skipped.
pub fn label_links(model: &Model, label: &ModeLabel) -> Vec<(usize, usize, bool)> {
    let links_per_finger: Vec<usize> = model.fingers.iter().map(|f| f.links.len()).collect();
    label
        .contacts(&links_per_finger)
        .filter_map(|(kind, link)| link.map(|l| (l.finger, l.link, kind == ContactKind::Rolling)))
        .collect()
}
