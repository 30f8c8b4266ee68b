//! Pictures of a plan: snapshots of hand and object (the paper's Fig. 11),
//! the contact-mode transition graph (Fig. 10), time plots, and one
//! self-contained HTML page that animates the plan beside its rollouts.
//!
//! [`render`] does no I/O: it returns the files' names and contents, the CLI
//! writes them. Every pose drawn comes from [`Model`] — the kinematics the
//! planner used — applied to the plan's sampled states (or to a rollout's
//! states); contact forces come from the plan's samples and are drawn to the
//! scale stated in each picture; time labels are the samples' own times.
//!
//! Drawing frame: `x` to the right; `z` down the page when gravity has a
//! positive `z` component (so that gravity points down, as in the paper's
//! figures), up otherwise. Every drawn body has a stable class so tests can
//! count them: `snapshot` (one `<g>` per snapshot), `palm`, `link` (with
//! `link-rolling`, `link-sliding` or `link-free`), `object`, `force`, `cone`;
//! `graph-node` and `graph-edge` (with `chosen` on the chosen sequence).

mod graph;
mod html;
mod plots;
pub mod robust;
mod scene;
mod snapshots;
pub(crate) mod svg;

use wholearm_formats::plan::Plan;
use wholearm_verify::verifier::{Trajectory, VerifyReport, VerifySettings, rollout, verify_plan};

use wholearm_planner::model::Model;

pub use scene::{ContactDraw, Frame, LinkDraw, LinkKind};

/// Settings of [`render`]. Every field has a default (in brackets).
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Evenly spaced snapshot times, including `t = 0` and the end; every
    /// switching time is added to these [7].
    pub snapshot_count: usize,
    /// Length of a force arrow per newton, m/N; `None` picks a round value
    /// that draws the largest planned force about 0.1 m long [None].
    pub force_scale_m_per_n: Option<f64>,
    /// Time between animation frames in `index.html`, s (rounded to whole
    /// plan samples; at least one sample) [0.01].
    pub frame_interval_s: f64,
    /// Title shown on the page and in the pictures; `None` uses the
    /// scenario's name [None].
    pub title: Option<String>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            snapshot_count: 7,
            force_scale_m_per_n: None,
            frame_interval_s: 0.01,
            title: None,
        }
    }
}

/// One output file: its name inside the output folder and its text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RenderedFile {
    /// File name, e.g. `snapshots.svg`.
    pub name: String,
    /// Contents (UTF-8 text).
    pub contents: String,
}

/// Why the pictures could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The plan has no planned states to draw.
    #[error("the plan has no planned states")]
    NoStates,
    /// A rollout does not fit the plan's hand.
    #[error("rollout `{name}`: {reason}")]
    Rollout {
        /// The rollout's name.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// An option is out of range.
    #[error("render option `{field}`: {reason}")]
    Option {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// plotters failed (including a missing font).
    #[error("plotting failed: {0}")]
    Plot(String),
}

/// Draw `plan` (with the verifier's `verify` report and named `rollouts`,
/// e.g. `("lemke", &trajectory)`, when given) into `snapshots.svg`,
/// `graph.svg`, `graph.dot`, `plots.svg` and `index.html`.
///
/// Preconditions: `plan` validated ([`Plan::validate`]). A plan without a
/// search report (`plan --sequence`) gets a graph of its own segments. Each
/// rollout must have states for the plan's joints; a rollout that stopped
/// early is drawn as far as it goes.
pub fn render(
    plan: &Plan,
    verify: Option<&VerifyReport>,
    rollouts: &[(&str, &Trajectory)],
    options: &RenderOptions,
) -> Result<Vec<RenderedFile>, RenderError> {
    check_options(options)?;
    if plan.states.is_empty() {
        return Err(RenderError::NoStates);
    }
    let model = Model::new(&plan.scenario);
    for (name, traj) in rollouts {
        check_rollout(&model, name, traj)?;
    }
    let search = plan.search.as_ref().filter(|r| !r.graph.nodes.is_empty());
    let scene = scene::Scene::new(&model, plan, options);
    let title = options.title.clone().unwrap_or_else(|| plan.scenario.name.clone());
    let snapshots = snapshots::snapshots_svg(&scene, &model, plan, options, &title);
    let graph = graph::Graph::new(plan, search);
    let graph_svg = graph.svg(&title);
    let graph_dot = graph.dot(&title);
    let settings = VerifySettings::default();
    let realised: Vec<crate::series::Series> = rollouts
        .iter()
        .map(|(_, traj)| crate::series::series_of(plan, traj, &settings))
        .collect();
    let plots = plots::plots_svg(&model, plan, rollouts, &realised, &title)?;
    let input = html::PageInput {
        scene: &scene,
        model: &model,
        plan,
        verify,
        rollouts,
        realised: &realised,
        options,
        title: &title,
    };
    let page = html::page(&input, [&snapshots, &graph_svg, &plots]);
    Ok(vec![
        RenderedFile {
            name: "snapshots.svg".into(),
            contents: snapshots,
        },
        RenderedFile {
            name: "graph.svg".into(),
            contents: graph_svg,
        },
        RenderedFile {
            name: "graph.dot".into(),
            contents: graph_dot,
        },
        RenderedFile {
            name: "plots.svg".into(),
            contents: plots,
        },
        RenderedFile {
            name: "index.html".into(),
            contents: page,
        },
    ])
}

/// The name of the verifier's rollout in the pictures.
pub const LEMKE_ROLLOUT: &str = "lemke";

/// Verify `plan` with the verifier's default settings, roll its torques out,
/// and [`render`] it with the verdict and the rollout beside the plan: what
/// `wholearm render` and `wholearm plan --render` write. A plan that
/// declares an uncertainty also gets `robust.svg` ([`robust::robust_svg_of`]).
/// Precondition: `plan` validated ([`Plan::validate`]).
pub fn render_verified(plan: &Plan, options: &RenderOptions) -> Result<Vec<RenderedFile>, RenderError> {
    let settings = VerifySettings::default();
    let report = verify_plan(plan, &settings);
    let traj = rollout(&plan.scenario, &plan.initial_state, &plan.tau, plan.dt_s, &settings);
    let mut files = render(plan, Some(&report), &[(LEMKE_ROLLOUT, &traj)], options)?;
    let title = options.title.clone().unwrap_or_else(|| plan.scenario.name.clone());
    if let Some(contents) = robust::robust_svg_of(plan, &title) {
        files.push(RenderedFile {
            name: "robust.svg".into(),
            contents,
        });
    }
    Ok(files)
}

fn check_options(o: &RenderOptions) -> Result<(), RenderError> {
    if o.snapshot_count < 2 {
        return Err(RenderError::Option {
            field: "snapshot_count",
            reason: format!("{} (at least 2: the start and the end)", o.snapshot_count),
        });
    }
    if let Some(s) = o.force_scale_m_per_n
        && !(s.is_finite() && s > 0.0)
    {
        return Err(RenderError::Option {
            field: "force_scale_m_per_n",
            reason: format!("{s} (must be finite and positive)"),
        });
    }
    if !(o.frame_interval_s.is_finite() && o.frame_interval_s > 0.0) {
        return Err(RenderError::Option {
            field: "frame_interval_s",
            reason: format!("{} (must be finite and positive)", o.frame_interval_s),
        });
    }
    Ok(())
}

fn check_rollout(model: &Model, name: &str, traj: &Trajectory) -> Result<(), RenderError> {
    let err = |reason: String| RenderError::Rollout {
        name: name.to_string(),
        reason,
    };
    if traj.states.is_empty() {
        return Err(err("has no states".into()));
    }
    if !(traj.dt_s.is_finite() && traj.dt_s > 0.0) {
        return Err(err(format!("step {} s is not positive", traj.dt_s)));
    }
    for (k, s) in traj.states.iter().enumerate() {
        if s.joint_angles_rad.len() != model.n_joints {
            return Err(err(format!(
                "state {k} has {} joint angles, the hand has {}",
                s.joint_angles_rad.len(),
                model.n_joints
            )));
        }
    }
    Ok(())
}
