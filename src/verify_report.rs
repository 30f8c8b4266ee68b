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

/// One line on the mode verdict of an execution judged as the Monte Carlo
/// judges its worlds (reported, not required): its agreement, the interval
/// counts and the intervals beyond the window.
pub fn modes_line(name: &str, r: &VerifyReport) -> Option<String> {
    let m = r.modes.as_ref()?;
    let beyond: Vec<String> = [("unplanned", &m.unplanned_contacts), ("lost", &m.lost_contacts)]
        .into_iter()
        .flat_map(|(what, list)| {
            list.iter().filter(|i| i.beyond_window).map(move |i| {
                format!(
                    "{what} {} {:.3}–{:.3} s ({:.1} ms)",
                    i.body,
                    i.t0_s,
                    i.t1_s,
                    1e3 * i.duration_s
                )
            })
        })
        .collect();
    Some(format!(
        "{name} modes (reported, not judged): agreement {:.2} %, {} unplanned and {} lost contact intervals{}",
        100.0 * m.mode_agreement,
        m.unplanned_contacts.len(),
        m.lost_contacts.len(),
        if beyond.is_empty() {
            String::new()
        } else {
            format!("; beyond the window: {}", beyond.join(", "))
        }
    ))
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
