//! Each fast path against the readable function of its equation, on random
//! states of the paper's hand: bit for bit where the fast path claims the
//! same operations, else to the stated round-off tolerance.

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use wholearm_formats::scenario::{LinkRef, Scenario};

use crate::contact_mode::{Mode, allowed_modes};
use crate::dense_qp::{QpOutcome, SmallQp};
use crate::dual::{Dual, V2};
use crate::geometry::{
    ContactKinematics, JacobianRow, StackRow, contact_kinematics, contact_kinematics_at, contact_side,
    contact_velocity, edge_contact, edge_contact_at, link_object_distance, link_object_distance_at,
    palm_object_distance, palm_object_distance_at, point_object_distance, point_object_distance_at,
};
use crate::grasp::{
    GraspMatrices, a_matrix, a_matrix_into, acceleration_constraint_residual, constraint_matrices_into, grasp_matrices,
    grasp_matrices_into, relative_singular_value, relative_singular_value_fast,
};
use crate::inverse::{joint_accelerations, joint_accelerations_fast};
use crate::model::{Model, joint_torques, joint_torques_fast};

fn paper() -> (Scenario, Model) {
    let s = Scenario::paper();
    let m = Model::new(&s);
    (s, m)
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

fn same_bits(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
    a.shape() == b.shape() && bits(a.as_slice()) == bits(b.as_slice())
}

/// Largest entry difference relative to `1 + max|a|`.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = 1.0 + a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// Every mode the counting conditions allow for a few contact sets of the
/// paper hand (k = 3 and 4, rolling and sliding contacts).
fn modes(model: &Model) -> Vec<Mode> {
    let l = |finger, link| LinkRef { finger, link };
    let sets = [
        vec![l(0, 1), l(1, 1)],
        vec![l(0, 0), l(0, 1), l(1, 1)],
        vec![l(0, 1), l(1, 0), l(1, 1)],
        vec![l(0, 0), l(0, 1), l(1, 0), l(1, 1)],
    ];
    sets.iter().flat_map(|s| allowed_modes(model, s)).collect()
}

/// A random instant: object pose near the task's start, joint angles,
/// velocities.
#[derive(Debug, Clone)]
struct Instant {
    q: [f64; 3],
    q_dot: [f64; 3],
    theta: Vec<f64>,
    theta_dot: Vec<f64>,
}

fn arb_instant() -> impl Strategy<Value = Instant> {
    (
        prop::array::uniform3(-0.05f64..0.05),
        prop::array::uniform3(-1.0f64..1.0),
        prop::collection::vec(-3.0f64..3.0, 4),
        prop::collection::vec(-2.0f64..2.0, 4),
    )
        .prop_map(|(dq, q_dot, theta, theta_dot)| {
            let start = Scenario::paper().task.start.to_q();
            Instant {
                q: std::array::from_fn(|i| start[i] + dq[i]),
                q_dot,
                theta,
                theta_dot,
            }
        })
}

/// The kinematics of `mode`'s contacts at `s`, each on the side of its link
/// the object's centre is on.
fn kinematics<J: JacobianRow>(model: &Model, mode: &Mode, s: &Instant) -> Vec<ContactKinematics<J>> {
    let fr = model.frames(s.q, s.q_dot, &s.theta, &s.theta_dot);
    mode.links()
        .iter()
        .map(|&l| {
            let side = contact_side(model, l, s.q, &s.theta);
            contact_kinematics_at(model, &fr, l, side, s.q_dot, &s.theta_dot)
        })
        .collect()
}

/// Random sliding signs, one per contact.
fn signs(mode: &Mode, seed: u32) -> Vec<f64> {
    (0..mode.contacts.len())
        .map(|i| if (seed >> i) & 1 == 0 { 1.0 } else { -1.0 })
        .collect()
}

fn grasp(model: &Model, mode_index: usize, s: &Instant, seed: u32) -> (Mode, GraspMatrices) {
    let all = modes(model);
    let mode = all[mode_index % all.len()].clone();
    let kin = kinematics::<DVector<f64>>(model, &mode, s);
    let g = grasp_matrices(&mode, &kin, &signs(&mode, seed), model.mu);
    (mode, g)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// (18), (12), (13): the grasp matrices written entry by entry into
    /// reused buffers are the column-by-column definition, bit for bit; the
    /// constrained directions alone too.
    #[test]
    fn grasp_matrices_into_matches_columns(s in arb_instant(), mi in 0usize..64, seed in any::<u32>()) {
        let (_, m) = paper();
        let all = modes(&m);
        let mode = &all[mi % all.len()];
        let kin = kinematics::<DVector<f64>>(&m, mode, &s);
        let sigma = signs(mode, seed);
        let readable = grasp_matrices(mode, &kin, &sigma, m.mu);
        // Reused buffers of another mode's size first, then this one's.
        let other = &all[(mi + 1) % all.len()];
        let mut fast = grasp_matrices(other, &kinematics::<DVector<f64>>(&m, other, &s), &signs(other, seed), m.mu);
        grasp_matrices_into(&mut fast, mode, &kin, &sigma, m.mu);
        for (name, a, b) in [
            ("G_A", &readable.G_A, &fast.G_A),
            ("G_Amu", &readable.G_Amu, &fast.G_Amu),
            ("J_A", &readable.J_A, &fast.J_A),
            ("J_Amu", &readable.J_Amu, &fast.J_Amu),
        ] {
            prop_assert!(same_bits(a, b), "{}: {} vs {}", name, a, b);
        }
        for (a, b) in [(&readable.bias, &fast.bias), (&readable.velocity, &fast.velocity), (&readable.gap, &fast.gap)] {
            prop_assert_eq!(bits(a.as_slice()), bits(b.as_slice()));
        }
        prop_assert_eq!(&readable.is_normal, &fast.is_normal);
        let mut constrained = GraspMatrices::empty();
        constraint_matrices_into(&mut constrained, mode, &kin);
        prop_assert!(same_bits(&readable.G_A, &constrained.G_A) && same_bits(&readable.J_A, &constrained.J_A));
        prop_assert_eq!(bits(readable.bias.as_slice()), bits(constrained.bias.as_slice()));
    }

    /// (21): `A` summed on the column-major storage is nalgebra's
    /// `G_Aᵀ Mo⁻¹ G_Aμ + J_A Ma⁻¹ J_Aμᵀ`, bit for bit.
    #[test]
    fn a_matrix_into_matches_a_matrix(s in arb_instant(), mi in 0usize..64, seed in any::<u32>()) {
        let (_, m) = paper();
        let (_, g) = grasp(&m, mi, &s, seed);
        let ma_inv = m.mass_matrix(&s.theta).try_inverse().expect("Ma is invertible");
        let readable = a_matrix(&m, &g, &ma_inv);
        let mut fast = DMatrix::zeros(1, 1);
        a_matrix_into(&m, &g, &ma_inv, &mut fast);
        prop_assert!(same_bits(&readable, &fast), "{} vs {}", readable, fast);
    }

    /// (24)–(27): the one-sided Jacobi rank margin agrees with the SVD's to
    /// 1e-12 (both are backward stable; the margin lies in [0, 1]).
    #[test]
    fn jacobi_rank_margin_matches_svd(s in arb_instant(), mi in 0usize..64, seed in any::<u32>()) {
        let (_, m) = paper();
        let (mode, g) = grasp(&m, mi, &s, seed);
        let k = mode.k();
        for (mat, want) in [(&g.J_A, k), (&g.J_Amu, k), (&g.G_A, 3), (&g.G_Amu, 3)] {
            let readable = relative_singular_value(mat, want);
            let fast = relative_singular_value_fast(mat, want);
            prop_assert!((readable - fast).abs() <= 1e-12, "{} vs {} for {}", readable, fast, mat);
        }
    }

    /// (33): the Gram–Schmidt and fixed-size SVD fast path gives the SVD
    /// pseudo-inverse's `θ̈` to 1e-10 relative when `J_A` is conditioned
    /// better than 1e3 (the round-off is about cond · ε); and `θ̈` meets
    /// the stabilised acceleration constraint (20) to the same accuracy.
    #[test]
    fn joint_accelerations_fast_matches_pseudo_inverse(
        s in arb_instant(), mi in 0usize..64, seed in any::<u32>(),
        q_ddot in prop::array::uniform3(-3.0f64..3.0), reference in prop::collection::vec(-1.0f64..1.0, 4),
    ) {
        let (scenario, m) = paper();
        let (mode, g) = grasp(&m, mi, &s, seed);
        let k = mode.k();
        prop_assume!(relative_singular_value(&g.J_A, k) > 1e-3);
        let settings = &scenario.planner;
        let r = &reference[..k];
        let readable = joint_accelerations(settings, &g, r, q_ddot, &s.theta_dot).expect("solves");
        let fast = joint_accelerations_fast(settings, &g, r, q_ddot, &s.theta_dot).expect("solves");
        prop_assert!(rel_diff(&readable, &fast) <= 1e-10, "{:?} vs {:?}", readable, fast);
        // (20) with the stabilisation: G_Aᵀq̈ − J_Aθ̈ + Ġ_Aᵀq̇ − J̇_Aθ̇ = a*, row by row.
        let w = settings.stabilisation_omega;
        let residual = acceleration_constraint_residual(&g, q_ddot, &readable);
        for i in 0..k {
            let target = g.velocity[i] * (-2.0 * w) - g.gap[i] * (w * w) + r[i];
            // Round-off of the row's sums is relative to the sizes of their
            // terms (|J_A θ̈| can far exceed |target|), not to the target;
            // and θ̈'s own round-off is relative to its largest component
            // (about cond · ε · ‖θ̈‖), which reaches the row through every
            // entry of J_A's row, also where that row's θ̈ components are
            // small (a saved case: ‖θ̈‖ = 2.5e4, a row's terms 2.9e-8).
            let terms: f64 = (0..readable.len()).map(|j| (g.J_A[(i, j)] * readable[j]).abs()).sum::<f64>()
                + (0..3).map(|j| (g.G_A[(j, i)] * q_ddot[j]).abs()).sum::<f64>()
                + g.bias[i].abs();
            let largest = readable.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let row: f64 = (0..readable.len()).map(|j| g.J_A[(i, j)].abs()).sum();
            let scale = 1.0 + target.abs() + terms + row * largest;
            prop_assert!((residual[i] - target).abs() <= 1e-10 * scale, "row {}: {} vs {} (terms {})", i, residual[i], target, terms);
        }
    }

    /// (13): `Ma` from the frames agrees with `Σ m J_cᵀJ_c + I J_ωᵀJ_ω` to
    /// 1e-13 relative.
    #[test]
    fn mass_matrix_into_matches_jacobian_sum(s in arb_instant()) {
        let (_, m) = paper();
        let readable = m.mass_matrix(&s.theta);
        let mut fast = DMatrix::zeros(0, 0);
        m.mass_matrix_into(&m.frames(s.q, s.q_dot, &s.theta, &s.theta_dot), &mut fast);
        prop_assert!(rel_diff(readable.as_slice(), fast.as_slice()) <= 1e-13, "{} vs {}", readable, fast);
    }

    /// (13): `C` and `ga` from the frames agree with `Σ m J_cᵀ J̇_c` and
    /// `C θ̇ − Σ m J_cᵀ g` to 1e-13 relative.
    #[test]
    fn bias_torques_into_matches_jacobian_sum(s in arb_instant()) {
        let (_, m) = paper();
        let fr = m.frames(s.q, s.q_dot, &s.theta, &s.theta_dot);
        let mut c = DMatrix::zeros(0, 0);
        m.coriolis_matrix_into(&fr, &mut c);
        let readable_c = m.coriolis_matrix(&s.theta, &s.theta_dot);
        prop_assert!(rel_diff(readable_c.as_slice(), c.as_slice()) <= 1e-13, "{} vs {}", readable_c, c);
        let mut ga = DVector::zeros(0);
        m.bias_torques_into(&fr, &s.theta_dot, &mut c, &mut ga);
        let readable = m.bias_torques(&s.theta, &s.theta_dot);
        prop_assert!(rel_diff(readable.as_slice(), ga.as_slice()) <= 1e-13, "{} vs {}", readable, ga);
    }

    /// (13): the torques summed in place are nalgebra's
    /// `Ma θ̈ + J_Aμᵀ f_A + ga`, bit for bit.
    #[test]
    fn joint_torques_fast_matches_equation(
        s in arb_instant(), mi in 0usize..64, seed in any::<u32>(),
        theta_ddot in prop::collection::vec(-10.0f64..10.0, 4), f in prop::collection::vec(-5.0f64..5.0, 4),
    ) {
        let (_, m) = paper();
        let (mode, g) = grasp(&m, mi, &s, seed);
        let f_A = DVector::from_column_slice(&f[..mode.k()]);
        let ma = m.mass_matrix(&s.theta);
        let ga = m.bias_torques(&s.theta, &s.theta_dot);
        let readable = joint_torques(&ma, &theta_ddot, &g.J_Amu, &f_A, &ga);
        let fast = joint_torques_fast(&ma, &theta_ddot, &g.J_Amu, &f_A, &ga);
        prop_assert_eq!(bits(readable.as_slice()), bits(&fast));
    }

    /// (15)–(20): the kinematics at the instant's frames are those of the
    /// pose, bit for bit, whatever stores the Jacobian rows; and the
    /// frame-based distances, support points, edge contacts and point
    /// velocities are the pose-based ones, bit for bit.
    #[test]
    fn frame_based_kinematics_match_pose_based(s in arb_instant(), fi in 0usize..2, li in 0usize..2, px in -0.3f64..0.3, pz in -0.1f64..0.4) {
        let (_, m) = paper();
        let l = LinkRef { finger: fi, link: li };
        let fr = m.frames(s.q, s.q_dot, &s.theta, &s.theta_dot);
        let side = contact_side(&m, l, s.q, &s.theta);
        let pose = contact_kinematics(&m, l, side, s.q, s.q_dot, &s.theta, &s.theta_dot);
        let stack: ContactKinematics<StackRow> = contact_kinematics_at(&m, &fr, l, side, s.q_dot, &s.theta_dot);
        prop_assert_eq!(bits(pose.j_n.as_slice()), bits(stack.j_n.as_slice()));
        prop_assert_eq!(bits(pose.j_t.as_slice()), bits(stack.j_t.as_slice()));
        prop_assert_eq!(
            bits(&[pose.gap, pose.s, pose.v_n, pose.v_t, pose.bias_n, pose.bias_t]),
            bits(&[stack.gap, stack.s, stack.v_n, stack.v_t, stack.bias_n, stack.bias_t])
        );
        // (15) and the normal velocity product of (20) by the generic
        // relative velocity, in f64 and in dual numbers seeded along the motion.
        let (gap, v_n, v_t) = contact_velocity(&m, l, side, s.q, &s.theta, s.q_dot, &s.theta_dot);
        prop_assert_eq!(bits(&[gap, v_n, v_t]), bits(&[pose.gap, pose.v_n, pose.v_t]));
        let q_d: [Dual; 3] = std::array::from_fn(|i| Dual::new(s.q[i], s.q_dot[i]));
        let theta_d: Vec<Dual> = s.theta.iter().zip(&s.theta_dot).map(|(&x, &v)| Dual::new(x, v)).collect();
        let (_, v_n_d, _) = contact_velocity(&m, l, side, q_d, &theta_d, s.q_dot, &s.theta_dot);
        prop_assert_eq!(bits(&[v_n_d.re, v_n_d.du]), bits(&[pose.v_n, pose.bias_n]));
        let (c, u) = (V2::new(fr.q[0].re, fr.q[1].re), fr.u.value());
        prop_assert_eq!(link_object_distance(&m, l, s.q, &s.theta).to_bits(), link_object_distance_at(&m, &fr, l).to_bits());
        prop_assert_eq!(palm_object_distance(&m, s.q).to_bits(), palm_object_distance_at(&m, c, u).to_bits());
        prop_assert_eq!(point_object_distance(&m, s.q, [px, pz]).to_bits(), point_object_distance_at(&m, c, u, [px, pz]).to_bits());
        let d = V2::unit(0.3 + px);
        prop_assert_eq!(m.object_support(s.q, d).re(), m.object_support_at(c, u, d).re());
        let k = m.joint_index(l);
        let (gap, n, x_o, at) = edge_contact(&m, l, side, s.q, &s.theta);
        let (gap_f, n_f, x_o_f, at_f) = edge_contact_at(&m, l, side, c, u, fr.p[k].value(), fr.e[k].value());
        prop_assert_eq!(bits(&[gap, at]), bits(&[gap_f, at_f]));
        prop_assert_eq!((n.re(), x_o.re()), (n_f.re(), x_o_f.re()));
        // The velocity of a point carried by the link.
        let (p_k, e_k) = m.link_frame(l, &s.theta);
        let x = p_k + e_k.scale(px) + e_k.perp().scale(pz);
        let v = m.point_velocity(l, x, &s.theta, &s.theta_dot);
        let x_d = V2::new(Dual::new(x.x, 0.0), Dual::new(x.z, 0.0));
        let v_f = m.point_velocity_at(&fr, l, x_d, &s.theta_dot);
        prop_assert_eq!(v.re(), [v_f.x.re, v_f.z.re]);
    }

    /// (29), (30): a rest-to-rest segment's velocity is the derivative of its
    /// pose (central differences, straight or along a via-pose path), and it
    /// vanishes at both ends.
    #[test]
    fn rest_to_rest_velocity_is_the_derivative_of_the_pose(
        q0 in prop::array::uniform3(-1.0f64..1.0), q1 in prop::array::uniform3(-1.0f64..1.0),
        via in prop::array::uniform3(-1.0f64..1.0), x in 0.001f64..0.999, t0 in 0.0f64..1.0, len in 0.05f64..1.0,
        along in any::<bool>(),
    ) {
        use crate::trajectory::{NominalTrajectory, RestToRest};
        use wholearm_formats::scenario::Nominal;
        let path = NominalTrajectory {
            start: q0, goal: q1, duration: 2.0, shape: Nominal::MinJerk, via: vec![(1.0, via)],
        };
        let t1 = t0 + len;
        let seg = if along {
            RestToRest::new(&path, t0, t1)
        } else {
            RestToRest { t0, t1, q0, q1, along: None, u: [t0, t1], law: crate::trajectory::TimingLaw::MIN_JERK }
        };
        let (t, h) = (t0 + x * len, 1e-6 * len);
        let (a, b) = (seg.at(t + h), seg.at(t - h));
        let fd: [f64; 3] = std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h));
        let v = seg.velocity(t);
        prop_assert!(rel_diff(&v, &fd) <= 1e-6, "{:?} vs {:?}", v, fd);
        prop_assert_eq!(seg.velocity(t0), [0.0; 3]);
        prop_assert_eq!(seg.velocity(t1), [0.0; 3]);
    }

    /// The dense QP of (32) in the smallest stack buffers that fit gives the
    /// same bits as in the largest (the capacities only size the buffers).
    #[test]
    fn dense_qp_capacities_give_the_same_bits(
        e in prop::collection::vec(-1.0f64..1.0, 12), w in prop::array::uniform3(-5.0f64..5.0), mu_r in 0.1f64..1.0,
    ) {
        let small = force_like_qp::<4, 9, 9>(&e, w, mu_r);
        let large = force_like_qp::<16, 40, 16>(&e, w, mu_r);
        match (small.solve(), large.solve()) {
            (QpOutcome::Solved(a), QpOutcome::Solved(b)) => prop_assert_eq!(bits(&a), bits(&b)),
            (a, b) => prop_assert_eq!(a, b),
        }
        prop_assert_eq!(small.equality_least_norm().map(|f| bits(&f)), large.equality_least_norm().map(|f| bits(&f)));
    }
}

/// A QP shaped like (32) for two rolling contacts: three equality rows `e`
/// (3 × 4, row-major) with right-hand side `w`, then per contact
/// `−f_N ≤ 0`, `±f_T − μ_r f_N ≤ 0`.
fn force_like_qp<const K: usize, const R: usize, const A: usize>(
    e: &[f64],
    w: [f64; 3],
    mu_r: f64,
) -> SmallQp<K, R, A> {
    let mut qp = SmallQp::<K, R, A>::new(4);
    for i in 0..3 {
        assert!(qp.equality(&e[4 * i..4 * i + 4], w[i]));
    }
    for c in 0..2 {
        let mut row = [0.0; 4];
        row[2 * c] = -1.0;
        assert!(qp.inequality(&row));
        row[2 * c] = -mu_r;
        for sign in [1.0, -1.0] {
            row[2 * c + 1] = sign;
            assert!(qp.inequality(&row));
        }
    }
    qp
}

/// The per-instant API reproduces the segment runner: at every planned
/// state of the paper's first segment (both contacts rolling, closed),
/// [`crate::inverse::InverseInstant::solve_step`] for the planned object
/// acceleration gives the planned `θ̈`, forces and torques, bit for bit, with
/// either storage of the Jacobian rows.
#[test]
fn inverse_instant_reproduces_the_segment_runner() {
    use crate::initial_grasp::initial_grasps;
    use crate::inverse::{InverseInstant, SegmentProblem, run_segment};
    use crate::trajectory::{NominalTrajectory, RestToRest};

    let (scenario, model) = paper();
    let grasp = initial_grasps(&model, &scenario, 1)
        .expect("the paper task has a grasp")
        .remove(0);
    let start = grasp.state(scenario.task.start.to_q());
    let mode = Mode::parse("R1R2", &model).expect("a mode of the paper hand");
    let sides: Vec<f64> = mode
        .links()
        .iter()
        .map(|&l| contact_side(&model, l, start.q, &start.theta))
        .collect();
    let (k0, k1) = (0, 60);
    let dt = scenario.planner.dt_s;
    let nominal = NominalTrajectory::new(&scenario.task, scenario.planner.nominal);
    let traj = RestToRest::new(&nominal, k0 as f64 * dt, k1 as f64 * dt);
    let problem = SegmentProblem {
        model: &model,
        settings: &scenario.planner,
        mode: &mode,
        sides: &sides,
        traj: &traj,
        k0,
        k1,
    };
    let outcome = run_segment(&problem, &start).expect("the paper's first segment is feasible");
    let sigma = [0.0; 2];
    let mut on_stack = InverseInstant::<StackRow>::new(&model, &scenario.planner, &mode, &sides);
    let mut on_heap = InverseInstant::<DVector<f64>>::new(&model, &scenario.planner, &mode, &sides);
    for step in &outcome.steps {
        let a = on_stack
            .solve_step(&step.state, step.q_ddot, &sigma, dt)
            .expect("feasible instant");
        let b = on_heap
            .solve_step(&step.state, step.q_ddot, &sigma, dt)
            .expect("feasible instant");
        for x in [&a.theta_ddot, &b.theta_ddot] {
            assert_eq!(bits(x), bits(&step.theta_ddot), "t = {}", step.t);
        }
        for x in [&a.dynamics.tau, &b.dynamics.tau] {
            assert_eq!(bits(x), bits(&step.tau), "t = {}", step.t);
        }
        let f_n: Vec<f64> = step.contacts.iter().map(|c| c.f_n).collect();
        assert_eq!(
            bits(&f_n),
            bits(&[a.dynamics.f_A[0], a.dynamics.f_A[2]]),
            "t = {}",
            step.t
        );
        assert_eq!(a.dynamics, b.dynamics);
    }
}
