//! Contact modes: which links touch and whether each contact rolls or slides,
//! their labels (`R1R2`, `S1R2`, `S1.1S1R2`), and the modes that the counting
//! conditions (22), (23) allow for a contact set.
//!
//! Label syntax: one token per contact, in (finger, link) order: `R` (rolling)
//! or `S` (sliding), the 1-based finger number, and `.<1-based link>` when
//! the link is not the finger's last one. For the paper's hand `R1R2` is both
//! second links rolling.

use wholearm_formats::mode::{ModeBody, ModeLabel, ModeToken};
use wholearm_formats::scenario::LinkRef;

use crate::model::Model;

pub use wholearm_formats::mode::ContactKind;

/// One contact of a mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ModeContact {
    /// The link that touches.
    pub link: LinkRef,
    /// Rolling or sliding.
    pub kind: ContactKind,
}

/// A contact mode: contacts sorted by (finger, link).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Mode {
    /// The contacts, sorted by link.
    pub contacts: Vec<ModeContact>,
}

impl Mode {
    /// Number of rolling contacts `nR`.
    pub fn n_rolling(&self) -> usize {
        self.contacts.iter().filter(|c| c.kind == ContactKind::Rolling).count()
    }

    /// Number of sliding contacts `nS`.
    pub fn n_sliding(&self) -> usize {
        self.contacts.len() - self.n_rolling()
    }

    /// Number of constrained directions `k = 2 nR + nS` (the size of `f_A`).
    pub fn k(&self) -> usize {
        2 * self.n_rolling() + self.n_sliding()
    }

    /// The links in contact.
    pub fn links(&self) -> Vec<LinkRef> {
        self.contacts.iter().map(|c| c.link).collect()
    }

    /// The label of this mode for `model` (see the module docs).
    pub fn label(&self, model: &Model) -> ModeLabel {
        let mut label = ModeLabel::new();
        for c in &self.contacts {
            label.push(token(model, c.link, c.kind));
        }
        label
    }

    /// Parse a label such as `S1R2` for `model`: its syntax
    /// ([`ModeLabel`]), then its fit to the hand; the planner plans no palm
    /// contacts and no contact-free modes.
    pub fn parse(label: &str, model: &Model) -> Result<Mode, String> {
        let label: ModeLabel = label.trim().parse().map_err(|e| format!("{e}"))?;
        Mode::from_label(&label, model)
    }

    /// The mode a label names on `model`'s hand (see [`Mode::parse`]).
    pub fn from_label(label: &ModeLabel, model: &Model) -> Result<Mode, String> {
        if label.is_empty() {
            return Err("a mode needs at least one contact".into());
        }
        let links_per_finger: Vec<usize> = model.fingers.iter().map(|f| f.links.len()).collect();
        label.check(&links_per_finger).map_err(|e| e.to_string())?;
        let mut contacts = Vec::with_capacity(label.tokens().len());
        for (kind, link) in label.contacts(&links_per_finger) {
            let link = link.ok_or("the planner plans no palm contacts")?;
            contacts.push(ModeContact { link, kind });
        }
        contacts.sort();
        Ok(Mode { contacts })
    }
}

fn token(model: &Model, link: LinkRef, kind: ContactKind) -> ModeToken {
    ModeToken {
        kind,
        body: ModeBody::of_link(link, model.fingers[link.finger].links.len()),
    }
}

/// The label token of one contact: `R1`, `S2.1`, …
pub fn contact_token(model: &Model, link: LinkRef, kind: ContactKind) -> String {
    token(model, link, kind).to_string()
}

/// Every mode of the contact set `links` that the counting conditions allow,
/// in the planar form of (22), (23): `nR + nS ≤ nθ` and `3 ≤ 2nR + nS ≤ nθ`.
/// Ordered with more rolling contacts first, then by label.
pub fn allowed_modes(model: &Model, links: &[LinkRef]) -> Vec<Mode> {
    let mut sorted = links.to_vec();
    sorted.sort();
    let nc = sorted.len();
    let mut modes = Vec::new();
    if nc >= usize::BITS as usize {
        return modes;
    }
    for mask in 0..(1usize << nc) {
        let contacts: Vec<ModeContact> = sorted
            .iter()
            .enumerate()
            .map(|(i, &link)| ModeContact {
                link,
                kind: if mask & (1 << i) == 0 {
                    ContactKind::Rolling
                } else {
                    ContactKind::Sliding
                },
            })
            .collect();
        let mode = Mode { contacts };
        if counts_allowed(&mode, model.n_joints) {
            modes.push(mode);
        }
    }
    modes.sort_by_key(|m| (std::cmp::Reverse(m.n_rolling()), m.label(model).to_string()));
    modes
}

/// Conditions (22), (23) in 2D: `nR + nS ≤ nθ`, `3 ≤ k ≤ nθ`.
pub fn counts_allowed(mode: &Mode, n_joints: usize) -> bool {
    let k = mode.k();
    mode.contacts.len() <= n_joints && (3..=n_joints).contains(&k)
}
