//! Contact modes: which links touch and whether each contact rolls or slides,
//! their labels (`R1R2`, `S1R2`, `S1.1S1R2`), and the modes that the counting
//! conditions (22), (23) allow for a contact set.
//!
//! Label syntax: one token per contact, in (finger, link) order: `R` (rolling)
//! or `S` (sliding), the 1-based finger number, and `.<1-based link>` when
//! the link is not the finger's last one. For the paper's hand `R1R2` is both
//! second links rolling.

use std::fmt;

use wholearm_formats::scenario::LinkRef;

use crate::model::Model;

/// Rolling or sliding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ContactKind {
    /// Rolling: relative velocity zero in `N` and `T` (16, 17); 2 constraints.
    Rolling,
    /// Sliding: only the normal velocity is constrained (16); 1 constraint.
    Sliding,
}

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
    pub fn label(&self, model: &Model) -> String {
        self.contacts
            .iter()
            .map(|c| contact_token(model, c.link, c.kind))
            .collect()
    }

    /// Parse a label such as `S1R2` for `model`.
    pub fn parse(label: &str, model: &Model) -> Result<Mode, String> {
        let mut contacts = Vec::new();
        let chars: Vec<char> = label.trim().chars().collect();
        let mut i = 0;
        if chars.is_empty() {
            return Err("empty mode".into());
        }
        while i < chars.len() {
            let kind = match chars[i] {
                'R' => ContactKind::Rolling,
                'S' => ContactKind::Sliding,
                c => return Err(format!("expected R or S at position {}, found '{c}'", i + 1)),
            };
            i += 1;
            let finger =
                read_number(&chars, &mut i).ok_or_else(|| format!("expected a finger number at position {}", i + 1))?;
            if finger == 0 || finger > model.fingers.len() {
                return Err(format!(
                    "finger {finger} does not exist (the hand has {})",
                    model.fingers.len()
                ));
            }
            let n_links = model.fingers[finger - 1].links.len();
            let link = if i < chars.len() && chars[i] == '.' {
                i += 1;
                let link = read_number(&chars, &mut i)
                    .ok_or_else(|| format!("expected a link number at position {}", i + 1))?;
                if link == 0 || link > n_links {
                    return Err(format!("finger {finger} has no link {link} (it has {n_links})"));
                }
                link
            } else {
                n_links
            };
            let link = LinkRef {
                finger: finger - 1,
                link: link - 1,
            };
            if contacts.iter().any(|c: &ModeContact| c.link == link) {
                return Err(format!("link {}.{} appears twice", link.finger + 1, link.link + 1));
            }
            contacts.push(ModeContact { link, kind });
        }
        contacts.sort();
        Ok(Mode { contacts })
    }
}

fn read_number(chars: &[char], i: &mut usize) -> Option<usize> {
    let start = *i;
    while *i < chars.len() && chars[*i].is_ascii_digit() {
        *i += 1;
    }
    chars[start..*i].iter().collect::<String>().parse().ok()
}

/// The label token of one contact: `R1`, `S2.1`, …
pub fn contact_token(model: &Model, link: LinkRef, kind: ContactKind) -> String {
    let k = match kind {
        ContactKind::Rolling => 'R',
        ContactKind::Sliding => 'S',
    };
    if link.link + 1 == model.fingers[link.finger].links.len() {
        format!("{k}{}", link.finger + 1)
    } else {
        format!("{k}{}.{}", link.finger + 1, link.link + 1)
    }
}

impl fmt::Display for ContactKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ContactKind::Rolling => "R",
            ContactKind::Sliding => "S",
        })
    }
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
    modes.sort_by_key(|m| (std::cmp::Reverse(m.n_rolling()), m.label(model)));
    modes
}

/// Conditions (22), (23) in 2D: `nR + nS ≤ nθ`, `3 ≤ k ≤ nθ`.
pub fn counts_allowed(mode: &Mode, n_joints: usize) -> bool {
    let k = mode.k();
    mode.contacts.len() <= n_joints && (3..=n_joints).contains(&k)
}
