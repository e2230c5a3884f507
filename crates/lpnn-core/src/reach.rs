//! Where the player goes: the region of a level whose light matters.
//!
//! A whole-volume lattice spends probes on air no character stands in (under an atrium's roof,
//! above a ceiling). A [`Reach`] says which candidates and evaluation points count:
//!
//! - [`Reach::Volume`]: all free space (the default).
//! - [`Reach::Walkable`]: points within a height [`Band`] above a walkable surface. A point is
//!   in the band when the first surface straight below it (along −Y, glTF's down) lies
//!   `low..=high` metres under it and faces up within [`MAX_SLOPE_DEG`]: the column between
//!   them is then free by construction. A surface under a table counts, up to the table top;
//!   the top of a ceiling slab counts only if its upper face faces up (a single-sided ceiling
//!   seen from above is a back face and does not).
//! - [`Reach::Mesh`]: a node of the scene marks the region. A closed mesh (every edge shared by
//!   two triangles) marks its inside; an open one, such as a navigation mesh, the band above
//!   it. The node is not geometry.
//!
//! The tests themselves trace rays and live in `lpnn_bake::chain::reach`.
//!
//! ```
//! use lpnn_core::reach::{Band, Reach};
//! let r: Reach = "walkable=0.2,2.0".parse().unwrap();
//! assert_eq!(r, Reach::Walkable(Band { low: 0.2, high: 2.0 }));
//! assert_eq!(r.to_string(), "walkable=0.2,2");
//! assert!("walkable=2,1".parse::<Reach>().is_err());
//! ```

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Steepest surface that counts as walkable, degrees from horizontal (the common character
/// controller default).
pub const MAX_SLOPE_DEG: f32 = 45.0;

/// A height band above a surface, metres along +Y.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Band {
    pub low: f32,
    pub high: f32,
}

impl Default for Band {
    /// 0.1 to 2.5 m: from just over the floor to above a standing character's head.
    fn default() -> Self {
        Band {
            low: 0.1,
            high: 2.5,
        }
    }
}

/// A reach that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReachError {
    #[error(
        "height band {low}..{high} m: both ends must be finite, the low end at least 0 and below the high end"
    )]
    Band { low: f32, high: f32 },
    #[error(
        "reach {0:?}: expected `volume`, `walkable`, `walkable=H0,H1` (metres) or `mesh=NODE_NAME`"
    )]
    Syntax(String),
}

impl Band {
    /// Refuses a band that is empty, inverted, negative or not finite.
    pub fn check(&self) -> Result<(), ReachError> {
        let ok = self.low.is_finite()
            && self.high.is_finite()
            && self.low >= 0.0
            && self.low < self.high;
        if ok {
            Ok(())
        } else {
            Err(ReachError::Band {
                low: self.low,
                high: self.high,
            })
        }
    }

    /// Whether a height above the surface lies in the band (ends included).
    pub fn holds(&self, height: f32) -> bool {
        self.low <= height && height <= self.high
    }
}

/// Which part of the free space counts (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum Reach {
    #[default]
    Volume,
    Walkable(Band),
    /// The scene's region mesh (named at import, `lpnn_bake::scene::Scene::region`); an open
    /// mesh's band is this one.
    Mesh(Band),
}

impl Reach {
    /// Refuses a reach whose band is unusable.
    pub fn check(&self) -> Result<(), ReachError> {
        match self {
            Reach::Volume => Ok(()),
            Reach::Walkable(b) | Reach::Mesh(b) => b.check(),
        }
    }

    /// Whether every free point counts (nothing to test).
    pub fn is_volume(&self) -> bool {
        matches!(self, Reach::Volume)
    }
}

/// A reach as a user writes it: `volume`, `walkable[=H0,H1]`, or `mesh=NAME` (the node's name
/// is the importer's business; see [`ReachSpec`]).
impl FromStr for Reach {
    type Err = ReachError;
    fn from_str(s: &str) -> Result<Reach, ReachError> {
        Ok(ReachSpec::from_str(s)?.reach)
    }
}

impl fmt::Display for Reach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reach::Volume => write!(f, "volume"),
            Reach::Walkable(b) => write!(f, "walkable={},{}", b.low, b.high),
            Reach::Mesh(b) => write!(f, "mesh (band {},{})", b.low, b.high),
        }
    }
}

/// What `--reach` names: the [`Reach`] and, for `mesh=NAME`, the node whose mesh marks it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReachSpec {
    pub reach: Reach,
    pub node: Option<String>,
}

impl FromStr for ReachSpec {
    type Err = ReachError;
    fn from_str(s: &str) -> Result<ReachSpec, ReachError> {
        let bad = || ReachError::Syntax(s.to_string());
        let (mode, arg) = match s.split_once('=') {
            Some((m, a)) => (m.trim(), Some(a)),
            None => (s.trim(), None),
        };
        let spec = match (mode, arg) {
            ("volume", None) => ReachSpec::default(),
            ("walkable", None) => ReachSpec {
                reach: Reach::Walkable(Band::default()),
                node: None,
            },
            ("walkable", Some(a)) => {
                let v: Vec<f32> = a
                    .split(',')
                    .map(|x| x.trim().parse::<f32>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| bad())?;
                let [low, high] = v[..] else {
                    return Err(bad());
                };
                ReachSpec {
                    reach: Reach::Walkable(Band { low, high }),
                    node: None,
                }
            }
            ("mesh", Some(name)) if !name.is_empty() => ReachSpec {
                reach: Reach::Mesh(Band::default()),
                node: Some(name.to_string()),
            },
            _ => return Err(bad()),
        };
        spec.reach.check()?;
        Ok(spec)
    }
}

impl fmt::Display for ReachSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.reach, &self.node) {
            (Reach::Mesh(_), Some(n)) => write!(f, "mesh={n}"),
            (r, _) => r.fmt(f),
        }
    }
}

/// As its `--reach` text (`walkable=0.1,2.5`, `mesh=Nav`), which reads back the same.
impl Serialize for ReachSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for ReachSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<ReachSpec, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// What a layout records of its reach (`provenance.reach`; absent for the whole volume).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReachRecord {
    #[serde(flatten)]
    pub reach: Reach,
    /// The node whose mesh marked the region (`mesh` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node: Option<String>,
    /// Free candidates outside the region, left out.
    pub unreachable_candidates: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_specs_parse_and_refuse() {
        let s: ReachSpec = "mesh=NavMesh".parse().unwrap();
        assert_eq!(s.node.as_deref(), Some("NavMesh"));
        assert_eq!(s.reach, Reach::Mesh(Band::default()));
        assert_eq!(s.to_string(), "mesh=NavMesh");
        assert_eq!("volume".parse::<Reach>().unwrap(), Reach::Volume);
        assert_eq!(
            "walkable".parse::<Reach>().unwrap(),
            Reach::Walkable(Band::default())
        );
        for bad in [
            "walkable=1",
            "walkable=1,2,3",
            "walkable=a,b",
            "mesh=",
            "mesh",
            "floor",
            "volume=1",
        ] {
            assert!(
                matches!(bad.parse::<ReachSpec>(), Err(ReachError::Syntax(_))),
                "{bad}"
            );
        }
        for bad in [
            "walkable=2,1",
            "walkable=1,1",
            "walkable=-1,2",
            "walkable=0,inf",
            "walkable=NaN,1",
        ] {
            assert!(
                matches!(bad.parse::<ReachSpec>(), Err(ReachError::Band { .. })),
                "{bad}"
            );
        }
        assert!(
            Band {
                low: 0.0,
                high: 1.0
            }
            .holds(0.0)
        );
        let r = ReachRecord {
            reach: Reach::Mesh(Band::default()),
            node: Some("Nav".into()),
            unreachable_candidates: 3,
        };
        let j = serde_json::to_string(&r).unwrap();
        assert_eq!(
            j,
            r#"{"mode":"mesh","low":0.1,"high":2.5,"node":"Nav","unreachable_candidates":3}"#
        );
        assert_eq!(serde_json::from_str::<ReachRecord>(&j).unwrap(), r);
        assert!(!Band::default().holds(2.6));
    }
}
