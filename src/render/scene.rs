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
    /// World box `[x_min, z_min, x_max, z_max]`, m, of everything drawn in
    /// every planned frame ([`Scene::extent`]), without a margin.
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
        let max_force = frames
            .iter()
            .flat_map(|f| &f.contacts)
            .map(|c| norm(c.force))
            .fold(0.0, f64::max);
        let force_scale_m_per_n = options.force_scale_m_per_n.unwrap_or_else(|| auto_scale(max_force));
        let mut scene = Scene {
            frames,
            bbox: [0.0; 4],
            z_down: model.gravity[1] >= 0.0,
            force_scale_m_per_n,
            cone_len_m: (force_scale_m_per_n * max_force).clamp(CONE_LEN_M[0], CONE_LEN_M[1]),
        };
        let goal = plan.scenario.task.goal;
        let goal = [goal.x_m, goal.z_m, goal.angle_deg.to_radians()];
        scene.bbox = scene
            .frames
            .iter()
            .map(|f| scene.extent(model, goal, f))
            .reduce(union)
            .unwrap_or([0.0; 4]);
        scene
    }

    /// The corners of what is drawn for a contact at `point` with inward
    /// normal `normal` (unit) and force `force` (N) on the object: the
    /// friction cone's apex and corners ([`cone_corners`]) and the force
    /// arrow's tip at the scene's scale; world, m.
    pub fn contact_points(&self, model: &Model, point: [f64; 2], normal: [f64; 2], force: [f64; 2]) -> [[f64; 2]; 4] {
        let [o, left, right] = cone_corners(model.mu, self.cone_len_m, point, normal);
        let tip = [
            point[0] + self.force_scale_m_per_n * force[0],
            point[1] + self.force_scale_m_per_n * force[1],
        ];
        [o, left, right, tip]
    }

    /// World box `[x_min, z_min, x_max, z_max]`, m, of what is drawn for
    /// `frame` (goal pose `goal` = `(x, z, φ)`): the palm, the goal's and the
    /// object's ellipses (their exact extents), every link, and each
    /// contact's friction cone and force arrow at the scene's scales.
    /// Stroke widths and arrow heads are not included (they are a few
    /// pixels; the pictures add a margin in pixels).
    pub fn extent(&self, model: &Model, goal: [f64; 3], frame: &Frame) -> [f64; 4] {
        let mut points: Vec<[f64; 2]> = model.palm.to_vec();
        for l in &frame.links {
            points.push(l.from);
            points.push(l.to);
        }
        for c in &frame.contacts {
            points.extend(self.contact_points(model, c.point, c.normal, c.force));
        }
        let mut bbox = points_box(&points);
        for q in [goal, frame.object] {
            bbox = union(bbox, ellipse_box(model, q));
        }
        bbox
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

/// The smallest box `[x_min, z_min, x_max, z_max]` holding `a` and `b`.
pub fn union(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [a[0].min(b[0]), a[1].min(b[1]), a[2].max(b[2]), a[3].max(b[3])]
}

/// The smallest box holding `points` (an empty box, min > max, for none).
pub fn points_box(points: &[[f64; 2]]) -> [f64; 4] {
    points.iter().fold(
        [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
        |b, p| union(b, [p[0], p[1], p[0], p[1]]),
    )
}

/// The exact box of the object's ellipse at pose `q = (x, z, φ)`: half
/// extents `√(a² cos²φ + b² sin²φ)` along x and `√(a² sin²φ + b² cos²φ)`
/// along z.
fn ellipse_box(model: &Model, q: [f64; 3]) -> [f64; 4] {
    let (a, b) = (model.object.a, model.object.b);
    let (s, c) = q[2].sin_cos();
    let hx = (a * c).hypot(b * s);
    let hz = (a * s).hypot(b * c);
    [q[0] - hx, q[1] - hz, q[0] + hx, q[1] + hz]
}

/// The friction cone drawn at contact point `p` with inward normal `normal`
/// (unit): its apex `p` and the two corners on its edges, at angle
/// `± atan μ` from the normal, whose axis is `cone_len` m long; world, m.
pub fn cone_corners(mu: f64, cone_len: f64, p: [f64; 2], normal: [f64; 2]) -> [[f64; 2]; 3] {
    let half = mu.atan();
    let side = |sign: f64| {
        let (sn, cs) = (sign * half).sin_cos();
        let d = [normal[0] * cs - normal[1] * sn, normal[0] * sn + normal[1] * cs];
        [p[0] + cone_len * d[0] / cs, p[1] + cone_len * d[1] / cs]
    };
    [p, side(1.0), side(-1.0)]
}

/// `bbox` grown on every side so that, drawn `width_px` wide, it has
/// `margin_px` around its contents: the pixels per metre and the grown box.
/// A degenerate box is drawn 0.1 m wide.
pub fn fit_width(bbox: [f64; 4], width_px: f64, margin_px: f64) -> (f64, [f64; 4]) {
    let w = bbox[2] - bbox[0];
    let ppm = (width_px - 2.0 * margin_px) / if w > 1e-9 { w } else { 0.1 };
    let pad = margin_px / ppm;
    (ppm, [bbox[0] - pad, bbox[1] - pad, bbox[2] + pad, bbox[3] + pad])
}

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
