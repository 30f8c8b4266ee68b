//! Contact-mode labels (`R1R2`, `S1.1S1R2`, `RP`): parsed and printed here
//! only, by the planner, the verifier, the reference and the renderer alike.
//!
//! Syntax: one token per closed contact, in (finger, link) order, palm last:
//! `R` (rolling) or `S` (sliding), then the 1-based finger number and
//! `.<1-based link>` when the link is not the finger's last one, or `P` for
//! the palm. No contact at all is `-`. For the paper's hand `R1R2` is both
//! second links rolling and `S1.1S1R2` adds finger 1's first link sliding.
//!
//! A [`ModeLabel`] is the label as written: a token without `.<link>` means
//! "the finger's last link", which only the hand can resolve
//! ([`ModeLabel::contacts`], [`ModeLabel::check`]). Serde reads and writes
//! the label's text, so files keep their bytes.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use thiserror::Error;

use crate::scenario::LinkRef;

/// Rolling or sliding; in files `"R"` or `"S"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ContactKind {
    /// Rolling: relative velocity zero in `N` and `T` (16, 17); 2 constraints.
    #[serde(rename = "R")]
    Rolling,
    /// Sliding: only the normal velocity is constrained (16); 1 constraint.
    #[serde(rename = "S")]
    Sliding,
}

impl ContactKind {
    /// The label letter: `'R'` or `'S'`.
    pub fn letter(self) -> char {
        match self {
            ContactKind::Rolling => 'R',
            ContactKind::Sliding => 'S',
        }
    }
}

impl fmt::Display for ContactKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.letter())
    }
}

/// The body a token names, as written in the label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ModeBody {
    /// A link of a finger.
    Link {
        /// Finger index, 0-based (the label's number minus one).
        finger: usize,
        /// Link index, 0-based; `None` when the label leaves it out: the
        /// finger's last link.
        link: Option<usize>,
    },
    /// The palm (`P`).
    Palm,
}

impl ModeBody {
    /// The body of link `l` of a finger with `n_links` links, written the
    /// short way (no `.<link>`) when it is the finger's last link.
    pub fn of_link(l: LinkRef, n_links: usize) -> ModeBody {
        ModeBody::Link {
            finger: l.finger,
            link: (l.link + 1 != n_links).then_some(l.link),
        }
    }
}

/// One token of a label: a contact's kind and its body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ModeToken {
    /// Rolling or sliding.
    pub kind: ContactKind,
    /// The touching body.
    pub body: ModeBody,
}

impl fmt::Display for ModeToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.kind.letter())?;
        match self.body {
            ModeBody::Palm => write!(f, "P"),
            ModeBody::Link { finger, link: None } => write!(f, "{}", finger + 1),
            ModeBody::Link {
                finger,
                link: Some(link),
            } => write!(f, "{}.{}", finger + 1, link + 1),
        }
    }
}

/// A contact-mode label (see the module docs); the empty label is `-`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct ModeLabel {
    tokens: Vec<ModeToken>,
}

/// Why a label does not parse, or does not fit a hand.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ModeLabelError {
    /// The text is empty (no contact is written `-`).
    #[error("empty mode label (no contact is written `-`)")]
    Empty,
    /// A character where `R` or `S` must stand.
    #[error("expected R or S at position {position}, found '{found}'")]
    ExpectedKind {
        /// 1-based character position.
        position: usize,
        /// The character found.
        found: char,
    },
    /// A token without its finger number (or `P`).
    #[error("expected a finger number or P at position {position}")]
    ExpectedFinger {
        /// 1-based character position.
        position: usize,
    },
    /// `.` not followed by a link number.
    #[error("expected a link number at position {position}")]
    ExpectedLink {
        /// 1-based character position.
        position: usize,
    },
    /// Finger or link number 0 (they count from 1).
    #[error("finger and link numbers count from 1 (position {position})")]
    Zero {
        /// 1-based character position.
        position: usize,
    },
    /// A finger the hand does not have.
    #[error("finger {finger} does not exist (the hand has {fingers})")]
    NoFinger {
        /// The label's 1-based finger number.
        finger: usize,
        /// Fingers of the hand.
        fingers: usize,
    },
    /// A link the finger does not have.
    #[error("finger {finger} has no link {link} (it has {links})")]
    NoLink {
        /// The label's 1-based finger number.
        finger: usize,
        /// The label's 1-based link number.
        link: usize,
        /// Links of that finger.
        links: usize,
    },
    /// The same body twice.
    #[error("{body} appears twice")]
    Twice {
        /// `link F.L` or `the palm`, 1-based.
        body: String,
    },
}

impl ModeLabel {
    /// The label of no contact (`-`).
    pub fn new() -> ModeLabel {
        ModeLabel::default()
    }

    /// The tokens, in the label's order.
    pub fn tokens(&self) -> &[ModeToken] {
        &self.tokens
    }

    /// Whether no contact is closed.
    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    /// Remove every token, keeping the storage.
    pub fn clear(&mut self) {
        self.tokens.clear();
    }

    /// Append a token (the caller keeps (finger, link) order, palm last).
    pub fn push(&mut self, token: ModeToken) {
        self.tokens.push(token);
    }

    /// The contacts the label names on a hand with `links_per_finger[f]`
    /// links on finger `f`: each token's kind and link (`None` for the
    /// palm), a token without `.<link>` resolved to the finger's last link.
    /// Tokens naming a finger or link the hand lacks are skipped
    /// ([`ModeLabel::check`] reports them).
    pub fn contacts<'a>(
        &'a self,
        links_per_finger: &'a [usize],
    ) -> impl Iterator<Item = (ContactKind, Option<LinkRef>)> + 'a {
        self.tokens.iter().filter_map(move |t| match t.body {
            ModeBody::Palm => Some((t.kind, None)),
            ModeBody::Link { finger, link } => {
                let n = *links_per_finger.get(finger)?;
                let link = link.unwrap_or(n.checked_sub(1)?);
                (link < n).then_some((t.kind, Some(LinkRef { finger, link })))
            }
        })
    }

    /// Check the label against a hand with `links_per_finger[f]` links on
    /// finger `f`: every finger and link exists and no body appears twice.
    pub fn check(&self, links_per_finger: &[usize]) -> Result<(), ModeLabelError> {
        let mut seen: Vec<Option<LinkRef>> = Vec::with_capacity(self.tokens.len());
        for t in &self.tokens {
            let body = match t.body {
                ModeBody::Palm => None,
                ModeBody::Link { finger, link } => {
                    let n = *links_per_finger.get(finger).ok_or(ModeLabelError::NoFinger {
                        finger: finger + 1,
                        fingers: links_per_finger.len(),
                    })?;
                    let link = link.unwrap_or(n.saturating_sub(1));
                    if link >= n {
                        return Err(ModeLabelError::NoLink {
                            finger: finger + 1,
                            link: link + 1,
                            links: n,
                        });
                    }
                    Some(LinkRef { finger, link })
                }
            };
            if seen.contains(&body) {
                return Err(ModeLabelError::Twice {
                    body: body.map_or("the palm".into(), |l| format!("link {}.{}", l.finger + 1, l.link + 1)),
                });
            }
            seen.push(body);
        }
        Ok(())
    }
}

impl fmt::Display for ModeLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.tokens.is_empty() {
            return f.write_str("-");
        }
        self.tokens.iter().try_for_each(|t| write!(f, "{t}"))
    }
}

/// Reads a 1-based number at `*i` of `b`, advancing `*i`; `None` when no
/// digit stands there (or the number overflows).
fn read_number(text: &str, i: &mut usize) -> Option<usize> {
    let b = text.as_bytes();
    let start = *i;
    while *i < b.len() && b[*i].is_ascii_digit() {
        *i += 1;
    }
    text[start..*i].parse().ok()
}

/// A 1-based number at `*i` made 0-based; `missing` when there is none.
fn index_at(text: &str, i: &mut usize, missing: ModeLabelError) -> Result<usize, ModeLabelError> {
    let position = *i + 1;
    match read_number(text, i) {
        None => Err(missing),
        Some(0) => Err(ModeLabelError::Zero { position }),
        Some(v) => Ok(v - 1),
    }
}

/// The token starting at `*i` of `text` (`*i` on its kind letter).
fn parse_token(text: &str, i: &mut usize) -> Result<ModeToken, ModeLabelError> {
    let b = text.as_bytes();
    let kind = match b[*i] {
        b'R' => ContactKind::Rolling,
        b'S' => ContactKind::Sliding,
        _ => {
            return Err(ModeLabelError::ExpectedKind {
                position: text[..*i].chars().count() + 1,
                found: text[*i..].chars().next().unwrap_or(' '),
            });
        }
    };
    *i += 1;
    if b.get(*i) == Some(&b'P') {
        *i += 1;
        return Ok(ModeToken {
            kind,
            body: ModeBody::Palm,
        });
    }
    let finger = index_at(text, i, ModeLabelError::ExpectedFinger { position: *i + 1 })?;
    let link = if b.get(*i) == Some(&b'.') {
        *i += 1;
        Some(index_at(text, i, ModeLabelError::ExpectedLink { position: *i + 1 })?)
    } else {
        None
    };
    Ok(ModeToken {
        kind,
        body: ModeBody::Link { finger, link },
    })
}

impl FromStr for ModeLabel {
    type Err = ModeLabelError;

    /// Parse the label's syntax (not checked against a hand).
    fn from_str(text: &str) -> Result<ModeLabel, ModeLabelError> {
        match text {
            "" => return Err(ModeLabelError::Empty),
            "-" => return Ok(ModeLabel::new()),
            _ => {}
        }
        let mut label = ModeLabel::new();
        let mut i = 0;
        while i < text.len() {
            label.push(parse_token(text, &mut i)?);
        }
        Ok(label)
    }
}

impl PartialEq<str> for ModeLabel {
    fn eq(&self, other: &str) -> bool {
        other.parse::<ModeLabel>().is_ok_and(|l| l == *self)
    }
}

impl PartialEq<&str> for ModeLabel {
    fn eq(&self, other: &&str) -> bool {
        *self == **other
    }
}

impl Serialize for ModeLabel {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for ModeLabel {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<ModeLabel, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_round_trip_through_text() {
        for text in ["R1R2", "S1R2", "S1.1S1R2", "S1.1S1S2.1S2", "RP", "R1SP", "-", "R12.10"] {
            let label: ModeLabel = text.parse().unwrap();
            assert_eq!(label.to_string(), text);
        }
    }

    #[test]
    fn malformed_labels_are_rejected_with_the_position() {
        for (bad, want) in [
            ("", ModeLabelError::Empty),
            (
                "X1",
                ModeLabelError::ExpectedKind {
                    position: 1,
                    found: 'X',
                },
            ),
            (
                "R1 R2",
                ModeLabelError::ExpectedKind {
                    position: 3,
                    found: ' ',
                },
            ),
            ("R", ModeLabelError::ExpectedFinger { position: 2 }),
            ("R1.", ModeLabelError::ExpectedLink { position: 4 }),
            ("R0", ModeLabelError::Zero { position: 2 }),
            ("R1.0", ModeLabelError::Zero { position: 4 }),
            (
                "--",
                ModeLabelError::ExpectedKind {
                    position: 1,
                    found: '-',
                },
            ),
            ("Ré", ModeLabelError::ExpectedFinger { position: 2 }),
        ] {
            assert_eq!(bad.parse::<ModeLabel>(), Err(want), "{bad}");
        }
    }

    #[test]
    fn contacts_resolve_the_last_link_and_check_names_what_the_hand_lacks() {
        let lpf = [2, 2];
        let label: ModeLabel = "S1.1S1R2RP".parse().unwrap();
        let contacts: Vec<_> = label.contacts(&lpf).collect();
        let l = |finger, link| Some(LinkRef { finger, link });
        assert_eq!(
            contacts,
            [
                (ContactKind::Sliding, l(0, 0)),
                (ContactKind::Sliding, l(0, 1)),
                (ContactKind::Rolling, l(1, 1)),
                (ContactKind::Rolling, None)
            ]
        );
        assert_eq!(label.check(&lpf), Ok(()));
        let check = |s: &str| s.parse::<ModeLabel>().unwrap().check(&lpf);
        assert_eq!(check("R3"), Err(ModeLabelError::NoFinger { finger: 3, fingers: 2 }));
        assert_eq!(
            check("R1.3"),
            Err(ModeLabelError::NoLink {
                finger: 1,
                link: 3,
                links: 2
            })
        );
        assert_eq!(
            check("R1R1.2"),
            Err(ModeLabelError::Twice {
                body: "link 1.2".into()
            })
        );
        assert_eq!(
            check("RPSP"),
            Err(ModeLabelError::Twice {
                body: "the palm".into()
            })
        );
        assert_eq!("R3R1".parse::<ModeLabel>().unwrap().contacts(&lpf).count(), 1);
    }

    #[test]
    fn the_short_form_names_a_last_link() {
        let token = |link| ModeToken {
            kind: ContactKind::Rolling,
            body: ModeBody::of_link(LinkRef { finger: 1, link }, 3),
        };
        assert_eq!(token(2).to_string(), "R2");
        assert_eq!(token(0).to_string(), "R2.1");
    }

    #[test]
    fn serde_writes_the_text() {
        let label: ModeLabel = "S1.1S1R2".parse().unwrap();
        let json = serde_json::to_string(&label).unwrap();
        assert_eq!(json, "\"S1.1S1R2\"");
        assert_eq!(serde_json::from_str::<ModeLabel>(&json).unwrap(), label);
        assert!(serde_json::from_str::<ModeLabel>("\"R1X\"").is_err());
        assert_eq!(serde_json::to_string(&ContactKind::Sliding).unwrap(), "\"S\"");
    }
}
