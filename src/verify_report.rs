//! The parts of `wholearm verify`'s printed verdict beyond the basic checks:
//! the mode verdict (agreement, unplanned and lost contacts) and the
//! actuator saturation.

use wholearm_verify::VerifyReport;
use wholearm_verify::mode_verdict::{ContactInterval, ModeVerdict};
use wholearm_verify::saturation::JointSaturation;

/// The mode verdict's lines: the agreement, then one line per unplanned or
/// lost contact interval (`beyond the window` marks those that fail).
pub fn print_modes(modes: &ModeVerdict) {
    out!(
        "mode agreement: {:.2} % of the time; {} unplanned, {} lost contact intervals",
        100.0 * modes.mode_agreement,
        modes.unplanned_contacts.len(),
        modes.lost_contacts.len()
    );
    let line = |what: &str, i: &ContactInterval| {
        out!(
            "  {what} {:<9} {:.3}–{:.3} s ({:.1} ms, {:.1} ms outside the grace){}",
            i.body,
            i.t0_s,
            i.t1_s,
            1e3 * i.duration_s,
            1e3 * i.outside_grace_s,
            if i.beyond_window { ": beyond the window" } else { "" }
        );
    };
    modes.unplanned_contacts.iter().for_each(|i| line("unplanned", i));
    modes.lost_contacts.iter().for_each(|i| line("lost     ", i));
}

/// One line per torque-limited joint: the limit, the peak commanded ratio and
/// the saturated fraction (nothing without limits).
pub fn print_saturation(saturation: &[JointSaturation]) {
    for s in saturation {
        out!(
            "torque limit of {}: {} N·m; peak |τ|/max {:.3}; saturated {:.1} % of the substeps",
            s.joint,
            s.max_torque_n_m,
            s.peak_ratio,
            100.0 * s.saturated_fraction
        );
    }
}

/// Both, for a report.
pub fn print_extras(report: &VerifyReport) {
    if let Some(m) = &report.modes {
        print_modes(m);
    }
    print_saturation(&report.saturation);
}
