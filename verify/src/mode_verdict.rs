//! The verdict on the modes: the contact modes a rollout realised against
//! the modes the plan's segments declare.
//!
//! The comparison runs on a grid of `unit_s` (the rollout's substep `h`, or
//! the plan step for the rapier replay): at the midpoint `t` of every unit
//! the planned label (the segment containing `t`) and the realised label
//! (the realised span containing `t`, unmerged) are resolved to contacts
//! (body and `R`/`S`). Then:
//!
//! - **Agreement.** A unit agrees when both labels close the same bodies and
//!   every body has the same kind, except **stick for slide**: a body the plan
//!   slides (`S`) that the rollout sticks (`R`) agrees while the plan's own slip
//!   speed `|v_T|` there is below [`ModeVerdictSettings::stick_for_slide_speed_m_s`]
//!   (1 mm/s). The planned slip speed is the verifier's relative tangential
//!   velocity (15) of the body at the planned samples, the larger of the two
//!   samples around `t`. A plan slides to a rest-to-rest switch with `v_T → 0`,
//!   and a real contact whose slip speed vanishes sticks when its friction
//!   force is inside the cone: that is physics, not a wrong plan. A planned
//!   `R` realised as `S` never agrees. `mode_agreement` is the fraction of
//!   units that agree.
//! - **Unplanned and lost contacts.** A body closed in the rollout but not in
//!   the plan at `t` is *unplanned* (this includes the palm); a body closed in
//!   the plan but open in the rollout is *lost*. Consecutive units of one body
//!   form an interval; intervals of one body separated by at most
//!   [`ModeVerdictSettings::merge_gap_s`] (2 ms) of agreement are joined
//!   (contact chatter is one event).
//! - **Failure.** An interval fails when its time outside the grace periods
//!   exceeds [`ModeVerdictSettings::window_s`] (10 ms). The grace periods are
//!   `±`[`ModeVerdictSettings::grace_s`] (10 ms) around every planned switch (a
//!   segment boundary where the label changes): the plan's switches are
//!   instants, while a real contact closes or opens over a few steps around
//!   them (measured on the data/ plans: the touches come at most 7 ms late).
//!   The plan also fails when `mode_agreement` is below
//!   [`ModeVerdictSettings::min_agreement`] (0.99, i.e. more than 20 ms of a
//!   2 s task in another mode).

use serde::Serialize;

use crate::contact::{ContactBody, ContactFrame, ContactScratch, contact_frame};
use crate::verifier::ModeSpan;
use crate::world::Model;
use wholearm_formats::mode::{ContactKind, ModeLabel};
use wholearm_formats::plan::Plan;
use wholearm_formats::scenario::LinkRef;

/// Durations below this are round-off of `units · unit_s`, s.
const TIME_EPS_S: f64 = 1e-9;

/// Settings of the mode verdict. Every field has a default (in brackets).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeVerdictSettings {
    /// An unplanned or lost contact longer than this outside the grace
    /// periods fails the plan, s [0.010].
    pub window_s: f64,
    /// Half-width of the grace period around each planned switch, s [0.010].
    pub grace_s: f64,
    /// Smallest `mode_agreement` that passes [0.99].
    pub min_agreement: f64,
    /// A planned sliding contact realised as sticking agrees while the plan's
    /// slip speed is below this, m/s [1e-3] (over the 10 ms window a slide
    /// this slow moves the contact by at most 10 µm).
    pub stick_for_slide_speed_m_s: f64,
    /// Intervals of one body separated by at most this are joined, s [0.002].
    pub merge_gap_s: f64,
}

impl Default for ModeVerdictSettings {
    fn default() -> Self {
        ModeVerdictSettings {
            window_s: 0.010,
            grace_s: 0.010,
            min_agreement: 0.99,
            stick_for_slide_speed_m_s: 1e-3,
            merge_gap_s: 0.002,
        }
    }
}

/// One interval of an unplanned or a lost contact.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactInterval {
    /// The body, 1-based as [`ModeLabel`] prints it: `link F.L` or `the palm`.
    pub body: String,
    /// Start, s.
    pub t0_s: f64,
    /// End, s.
    pub t1_s: f64,
    /// `t1 − t0`, s.
    pub duration_s: f64,
    /// The part of the interval outside every grace period, s.
    pub outside_grace_s: f64,
    /// `outside_grace_s` exceeds [`ModeVerdictSettings::window_s`]: the plan fails.
    pub beyond_window: bool,
}

/// The realised modes against the planned ones (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeVerdict {
    /// Fraction of the rollout's time in which the realised mode equals the
    /// planned one (stick for slide at a vanishing planned slip speed agrees).
    pub mode_agreement: f64,
    /// Bodies in contact in the rollout that the plan has open, by body then time.
    pub unplanned_contacts: Vec<ContactInterval>,
    /// Bodies the plan has in contact that the rollout opened, by body then time.
    pub lost_contacts: Vec<ContactInterval>,
}

impl ModeVerdict {
    /// `mode_agreement` reaches [`ModeVerdictSettings::min_agreement`] and no
    /// interval is beyond the window.
    pub fn passed(&self, settings: &ModeVerdictSettings) -> bool {
        self.mode_agreement >= settings.min_agreement && !self.any_beyond_window()
    }

    /// An unplanned or a lost contact interval is beyond the window.
    pub fn any_beyond_window(&self) -> bool {
        self.unplanned_contacts
            .iter()
            .chain(&self.lost_contacts)
            .any(|i| i.beyond_window)
    }
}

/// `link F.L` (1-based) or `the palm`.
pub fn body_name(body: Option<LinkRef>) -> String {
    body.map_or("the palm".into(), |l| format!("link {}.{}", l.finger + 1, l.link + 1))
}

/// Compare `realised` spans with `planned` spans on a grid of `unit_s` over
/// `[0, end of the realised spans]` (see the module docs).
/// `slow_slide(body, t)`: the plan's slip speed of `body` at `t` is below
/// the stick-for-slide threshold. `links_per_finger` resolves the labels.
/// Preconditions: both span lists in time order, `unit_s > 0`.
pub fn compare_modes(
    planned: &[ModeSpan],
    realised: &[ModeSpan],
    links_per_finger: &[usize],
    unit_s: f64,
    slow_slide: &dyn Fn(Option<LinkRef>, f64) -> bool,
    settings: &ModeVerdictSettings,
) -> ModeVerdict {
    let end_s = realised.last().map_or(0.0, |s| s.t1_s);
    let units = (end_s / unit_s).round() as usize;
    let (mut p_at, mut r_at) = (SpanCursor::new(planned), SpanCursor::new(realised));
    let mut runs = Runs::default();
    let mut agree = 0usize;
    for u in 0..units {
        let t = (u as f64 + 0.5) * unit_s;
        let p: Vec<_> = p_at.label(t).contacts(links_per_finger).collect();
        let r: Vec<_> = r_at.label(t).contacts(links_per_finger).collect();
        let kind_of = |set: &[(ContactKind, Option<LinkRef>)], b: Option<LinkRef>| {
            set.iter().find(|(_, x)| *x == b).map(|(k, _)| *k)
        };
        let mut same = p.len() == r.len();
        for &(pk, b) in &p {
            match kind_of(&r, b) {
                None => {
                    same = false;
                    runs.add(Discrepancy::Lost, b, u);
                }
                Some(rk) if rk == pk => {}
                Some(ContactKind::Rolling) if slow_slide(b, t) => {}
                Some(_) => same = false,
            }
        }
        for &(_, b) in &r {
            if kind_of(&p, b).is_none() {
                runs.add(Discrepancy::Unplanned, b, u);
            }
        }
        agree += same as usize;
    }
    let switches: Vec<f64> = planned
        .windows(2)
        .filter(|w| w[0].mode != w[1].mode)
        .map(|w| w[0].t1_s)
        .collect();
    let grace = grace_zones(&switches, settings.grace_s);
    let merge_units = (settings.merge_gap_s / unit_s + TIME_EPS_S).floor() as usize;
    let intervals = |d: Discrepancy| runs.intervals(d, merge_units, unit_s, &grace, settings.window_s);
    ModeVerdict {
        mode_agreement: if units == 0 { 1.0 } else { agree as f64 / units as f64 },
        unplanned_contacts: intervals(Discrepancy::Unplanned),
        lost_contacts: intervals(Discrepancy::Lost),
    }
}

/// The mode verdict of a rollout of `plan` whose realised (unmerged) spans
/// are `realised`, on a grid of `unit_s` ([`compare_modes`] against the plan's
/// segments, with the plan's slip speeds from its planned samples).
/// Precondition: `plan` validated.
pub fn mode_verdict(plan: &Plan, realised: &[ModeSpan], unit_s: f64, settings: &ModeVerdictSettings) -> ModeVerdict {
    let planned = ModeSpan::planned(plan);
    let slip = PlannedSlip::new(plan);
    let threshold = settings.stick_for_slide_speed_m_s;
    let slow = |b: Option<LinkRef>, t: f64| slip.speed(b, t) < threshold;
    compare_modes(&planned, realised, &plan.links_per_finger(), unit_s, &slow, settings)
}

/// The failures of a mode verdict: one line per interval beyond the window
/// and one for an agreement below the threshold.
pub fn mode_failures(verdict: &ModeVerdict, settings: &ModeVerdictSettings) -> Vec<crate::verifier::VerifyFailure> {
    use crate::verifier::VerifyFailure;
    let mut out = Vec::new();
    for (list, unplanned) in [(&verdict.unplanned_contacts, true), (&verdict.lost_contacts, false)] {
        for i in list.iter().filter(|i| i.beyond_window) {
            let interval = i.clone();
            out.push(if unplanned {
                VerifyFailure::UnplannedContact {
                    interval,
                    window_s: settings.window_s,
                    grace_s: settings.grace_s,
                }
            } else {
                VerifyFailure::LostContact {
                    interval,
                    window_s: settings.window_s,
                    grace_s: settings.grace_s,
                }
            });
        }
    }
    if verdict.mode_agreement < settings.min_agreement {
        out.push(VerifyFailure::ModeDisagreement {
            mode_agreement: verdict.mode_agreement,
            min_agreement: settings.min_agreement,
        });
    }
    out
}

/// A walk through time-ordered spans with increasing query times.
struct SpanCursor<'a> {
    spans: &'a [ModeSpan],
    i: usize,
    none: ModeLabel,
}

impl<'a> SpanCursor<'a> {
    fn new(spans: &'a [ModeSpan]) -> Self {
        SpanCursor {
            spans,
            i: 0,
            none: ModeLabel::new(),
        }
    }

    /// The label of the span containing `t` (`-` outside every span).
    fn label(&mut self, t: f64) -> &ModeLabel {
        while self.i + 1 < self.spans.len() && self.spans[self.i].t1_s <= t {
            self.i += 1;
        }
        match self.spans.get(self.i) {
            Some(s) if s.t0_s <= t && t < s.t1_s => &s.mode,
            _ => &self.none,
        }
    }
}

/// Which way a contact disagrees with the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Discrepancy {
    Unplanned,
    Lost,
}

/// Half-open unit ranges `[u0, u1)`.
type UnitRuns = Vec<(usize, usize)>;

/// Runs of consecutive units per (discrepancy, body).
#[derive(Default)]
struct Runs {
    runs: Vec<(Discrepancy, Option<LinkRef>, UnitRuns)>,
}

impl Runs {
    fn add(&mut self, d: Discrepancy, b: Option<LinkRef>, u: usize) {
        let list = match self.runs.iter_mut().position(|(x, y, _)| *x == d && *y == b) {
            Some(i) => &mut self.runs[i].2,
            None => {
                self.runs.push((d, b, Vec::new()));
                &mut self.runs.last_mut().expect("just pushed").2
            }
        };
        match list.last_mut() {
            Some(last) if last.1 == u => last.1 = u + 1,
            _ => list.push((u, u + 1)),
        }
    }

    /// The intervals of discrepancy `d`, bodies in label order (links by
    /// finger and link, the palm last), runs at most `merge_units` apart
    /// joined, judged against `grace` and `window_s`.
    fn intervals(
        &self,
        d: Discrepancy,
        merge_units: usize,
        unit_s: f64,
        grace: &[(f64, f64)],
        window_s: f64,
    ) -> Vec<ContactInterval> {
        let mut bodies: Vec<_> = self.runs.iter().filter(|r| r.0 == d).collect();
        bodies.sort_by_key(|r| r.1.map_or((usize::MAX, 0), |l| (l.finger, l.link)));
        let mut out = Vec::new();
        for (_, body, runs) in bodies {
            let mut joined: Vec<(usize, usize)> = Vec::new();
            for &(u0, u1) in runs {
                match joined.last_mut() {
                    Some(last) if u0 - last.1 <= merge_units => last.1 = u1,
                    _ => joined.push((u0, u1)),
                }
            }
            for (u0, u1) in joined {
                let (t0_s, t1_s) = (u0 as f64 * unit_s, u1 as f64 * unit_s);
                let outside_grace_s = (t1_s - t0_s) - overlap(t0_s, t1_s, grace);
                out.push(ContactInterval {
                    body: body_name(*body),
                    t0_s,
                    t1_s,
                    duration_s: t1_s - t0_s,
                    outside_grace_s,
                    beyond_window: outside_grace_s > window_s + TIME_EPS_S,
                });
            }
        }
        out
    }
}

/// The union of `[s − g, s + g]` over the switching times `s` (in order), as
/// disjoint intervals.
fn grace_zones(switches: &[f64], g: f64) -> Vec<(f64, f64)> {
    let mut zones: Vec<(f64, f64)> = Vec::new();
    for &s in switches {
        match zones.last_mut() {
            Some(last) if s - g <= last.1 => last.1 = last.1.max(s + g),
            _ => zones.push((s - g, s + g)),
        }
    }
    zones
}

/// Length of `[t0, t1] ∩ ⋃ zones` (zones disjoint).
fn overlap(t0: f64, t1: f64, zones: &[(f64, f64)]) -> f64 {
    zones.iter().map(|&(a, b)| (t1.min(b) - t0.max(a)).max(0.0)).sum()
}

/// The plan's slip speeds `|v_T|` (15) of every link at its planned samples,
/// from the verifier's own contact kinematics.
struct PlannedSlip {
    /// Sample times, s.
    t_s: Vec<f64>,
    /// `speed[i][b]`: `|v_T|` of link body `b` (flat over fingers and links)
    /// at sample `i`, m/s.
    speed: Vec<Vec<f64>>,
    /// Links per finger (to flatten a [`LinkRef`]).
    links_per_finger: Vec<usize>,
}

impl PlannedSlip {
    fn new(plan: &Plan) -> Self {
        let model = Model::new(&plan.scenario);
        let lpf = plan.links_per_finger();
        let n_joints = plan.scenario.n_joints();
        let mut scratch = ContactScratch::default();
        let mut frame = ContactFrame::empty(n_joints);
        let speed = plan
            .states
            .iter()
            .map(|s| {
                let x = &s.state;
                let poses: Vec<_> = (0..lpf.len())
                    .map(|f| model.chain_pose(f, &x.joint_angles_rad, &x.joint_velocities_rad_s))
                    .collect();
                let mut row = Vec::with_capacity(n_joints);
                for (finger, &n) in lpf.iter().enumerate() {
                    for link in 0..n {
                        let body = ContactBody::Link { finger, link };
                        contact_frame(
                            &model,
                            body,
                            &x.object,
                            &x.object_velocity,
                            &x.joint_angles_rad,
                            &x.joint_velocities_rad_s,
                            &poses,
                            &mut scratch,
                            &mut frame,
                        );
                        row.push(frame.v_T.abs());
                    }
                }
                row
            })
            .collect();
        PlannedSlip {
            t_s: plan.states.iter().map(|s| s.t_s).collect(),
            speed,
            links_per_finger: lpf,
        }
    }

    /// The plan's slip speed of `body` at `t`: the larger of the samples
    /// around `t` (`+∞` for the palm, which the plan never slides on, and
    /// outside the samples).
    fn speed(&self, body: Option<LinkRef>, t: f64) -> f64 {
        let Some(l) = body else {
            return f64::INFINITY;
        };
        let b: usize = self.links_per_finger[..l.finger].iter().sum::<usize>() + l.link;
        let after = self.t_s.partition_point(|&s| s <= t);
        if after == 0 || after >= self.t_s.len() {
            return f64::INFINITY;
        }
        self.speed[after - 1][b].max(self.speed[after][b])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LPF: [usize; 2] = [2, 2];
    const MS: f64 = 1e-3;

    fn spans(list: &[(f64, f64, &str)]) -> Vec<ModeSpan> {
        list.iter()
            .map(|&(a, b, m)| ModeSpan {
                t0_s: a,
                t1_s: b,
                mode: m.parse().unwrap(),
            })
            .collect()
    }

    fn never(_: Option<LinkRef>, _: f64) -> bool {
        false
    }

    fn run(planned: &[(f64, f64, &str)], realised: &[(f64, f64, &str)]) -> ModeVerdict {
        compare_modes(
            &spans(planned),
            &spans(realised),
            &LPF,
            MS,
            &never,
            &ModeVerdictSettings::default(),
        )
    }

    #[test]
    fn equal_modes_agree_fully_and_list_nothing() {
        let v = run(&[(0.0, 1.0, "R1R2")], &[(0.0, 0.4, "R1R2"), (0.4, 1.0, "R1R2")]);
        assert_eq!(v.mode_agreement, 1.0);
        assert!(v.unplanned_contacts.is_empty() && v.lost_contacts.is_empty());
        assert!(v.passed(&ModeVerdictSettings::default()));
    }

    #[test]
    fn an_unplanned_palm_contact_of_exactly_the_window_passes_one_step_more_fails() {
        // 10 steps of palm contact, far from any switch: at the window.
        let v = run(
            &[(0.0, 1.0, "R1R2")],
            &[(0.0, 0.5, "R1R2"), (0.5, 0.51, "R1R2RP"), (0.51, 1.0, "R1R2")],
        );
        assert_eq!(v.unplanned_contacts.len(), 1);
        let i = &v.unplanned_contacts[0];
        assert_eq!(i.body, "the palm");
        assert!((i.t0_s - 0.5).abs() < 1e-12 && (i.t1_s - 0.51).abs() < 1e-12);
        assert!((i.duration_s - 0.010).abs() < 1e-12);
        assert!(!i.beyond_window);
        assert!((v.mode_agreement - 0.99).abs() < 1e-12);
        // 11 steps: beyond the window.
        let v = run(
            &[(0.0, 1.0, "R1R2")],
            &[(0.0, 0.5, "R1R2"), (0.5, 0.511, "R1R2SP"), (0.511, 1.0, "R1R2")],
        );
        let i = &v.unplanned_contacts[0];
        assert!((i.duration_s - 0.011).abs() < 1e-12);
        assert!(i.beyond_window);
        assert!(!v.passed(&ModeVerdictSettings::default()));
        assert!((v.mode_agreement - 0.989).abs() < 1e-12);
    }

    #[test]
    fn the_grace_period_around_a_switch_is_not_counted() {
        // Switch at 0.5 s: grace [0.49, 0.51]. Link 1.1 touches early from
        // 0.475 (25 ms before): 15 ms outside the grace, beyond the window.
        let planned = [(0.0, 0.5, "R1R2"), (0.5, 1.0, "S1.1S1R2")];
        let v = run(&planned, &[(0.0, 0.475, "R1R2"), (0.475, 1.0, "S1.1S1R2")]);
        let i = &v.unplanned_contacts[0];
        assert_eq!(i.body, "link 1.1");
        assert!((i.duration_s - 0.025).abs() < 1e-12);
        assert!((i.outside_grace_s - 0.015).abs() < 1e-12);
        assert!(i.beyond_window);
        // From 0.48: 20 ms long, 10 ms outside the grace: within the window.
        let v = run(&planned, &[(0.0, 0.48, "R1R2"), (0.48, 1.0, "S1.1S1R2")]);
        let i = &v.unplanned_contacts[0];
        assert!((i.outside_grace_s - 0.010).abs() < 1e-12);
        assert!(!i.beyond_window);
        // A late touch is a lost contact after the switch, also graced.
        let v = run(&planned, &[(0.0, 0.52, "R1R2"), (0.52, 1.0, "S1.1S1R2")]);
        assert!(v.unplanned_contacts.is_empty());
        let i = &v.lost_contacts[0];
        assert_eq!(i.body, "link 1.1");
        assert!((i.t0_s - 0.5).abs() < 1e-12 && (i.outside_grace_s - 0.010).abs() < 1e-12);
        assert!(!i.beyond_window);
    }

    #[test]
    fn a_boundary_without_a_label_change_is_no_switch() {
        let planned = [(0.0, 0.5, "R1R2"), (0.5, 1.0, "R1R2")];
        let v = run(
            &planned,
            &[(0.0, 0.495, "R1R2"), (0.495, 0.506, "R1R2RP"), (0.506, 1.0, "R1R2")],
        );
        assert!(v.unplanned_contacts[0].beyond_window, "no grace at a subgoal");
    }

    #[test]
    fn chatter_within_the_merge_gap_is_one_interval() {
        // 6 ms on, 2 ms off, 6 ms on: one 14 ms interval (beyond the window).
        let realised = [
            (0.0, 0.3, "R1R2"),
            (0.3, 0.306, "R1R2RP"),
            (0.306, 0.308, "R1R2"),
            (0.308, 0.314, "R1R2RP"),
            (0.314, 1.0, "R1R2"),
        ];
        let v = run(&[(0.0, 1.0, "R1R2")], &realised);
        assert_eq!(v.unplanned_contacts.len(), 1);
        assert!((v.unplanned_contacts[0].duration_s - 0.014).abs() < 1e-12);
        assert!(v.unplanned_contacts[0].beyond_window);
        // 3 ms off: two intervals of 6 ms, each within the window.
        let realised = [
            (0.0, 0.3, "R1R2"),
            (0.3, 0.306, "R1R2RP"),
            (0.306, 0.309, "R1R2"),
            (0.309, 0.315, "R1R2RP"),
            (0.315, 1.0, "R1R2"),
        ];
        let v = run(&[(0.0, 1.0, "R1R2")], &realised);
        assert_eq!(v.unplanned_contacts.len(), 2);
        assert!(v.unplanned_contacts.iter().all(|i| !i.beyond_window));
    }

    #[test]
    fn a_claimed_contact_that_never_closes_is_lost_for_the_whole_task() {
        let v = run(&[(0.0, 1.0, "R1.1R1R2")], &[(0.0, 1.0, "R1R2")]);
        assert_eq!(v.mode_agreement, 0.0);
        assert_eq!(v.lost_contacts.len(), 1);
        assert_eq!(v.lost_contacts[0].body, "link 1.1");
        assert!((v.lost_contacts[0].duration_s - 1.0).abs() < 1e-12);
    }

    #[test]
    fn stick_for_slide_agrees_only_while_the_planned_slip_is_slow() {
        let planned = spans(&[(0.0, 1.0, "S1R2")]);
        let realised = spans(&[(0.0, 0.9, "S1R2"), (0.9, 1.0, "R1R2")]);
        let s = ModeVerdictSettings::default();
        let slow_at_end = |b: Option<LinkRef>, t: f64| b == Some(LinkRef { finger: 0, link: 1 }) && t > 0.95;
        let v = compare_modes(&planned, &realised, &LPF, MS, &slow_at_end, &s);
        assert!((v.mode_agreement - 0.95).abs() < 1e-12);
        assert!(v.unplanned_contacts.is_empty() && v.lost_contacts.is_empty());
        // The reverse (planned R realised S) never agrees.
        let v = compare_modes(&realised, &planned, &LPF, MS, &|_, _| true, &s);
        assert!((v.mode_agreement - 0.9).abs() < 1e-12);
    }

    #[test]
    fn grace_zones_join_overlapping_switches() {
        assert_eq!(grace_zones(&[0.5, 0.515, 0.6], 0.01), vec![(0.49, 0.525), (0.59, 0.61)]);
        assert!((overlap(0.48, 0.6, &[(0.49, 0.525), (0.59, 0.61)]) - 0.045).abs() < 1e-12);
    }
}
