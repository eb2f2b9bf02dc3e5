//! A small transform buffer over `/tf` and `/tf_static`, like tf2's: each
//! child frame has one parent and a short history of stamped transforms;
//! a lookup walks the tree from the source frame up to the target.
//!
//! Why not tf2 itself: it is C++ (and needs the ROS build). The bridge needs
//! only two chains (map -> base, base -> camera) at one stamp each.

use std::collections::{HashMap, VecDeque};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::msgs::{Time, TransformStamped};

/// Transforms kept per link (about 1 s of a 50 Hz robot_state_publisher).
pub const HISTORY: usize = 64;
/// Longest chain followed: deeper means a loop in what was received.
pub const MAX_DEPTH: usize = 32;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    #[error("transform {parent:?} -> {child:?} rejected: {reason}")]
    Invalid {
        parent: String,
        child: String,
        reason: String,
    },
    #[error("unknown frame {frame:?}: no transform names it as a child (known: {known})")]
    UnknownFrame { frame: String, known: String },
    #[error("frame {source_frame:?} is not connected to {target:?} (its tree ends at {root:?})")]
    NotConnected {
        source_frame: String,
        target: String,
        root: String,
    },
    #[error("the transform tree from {source_frame:?} loops (more than {MAX_DEPTH} links)")]
    Loop { source_frame: String },
    /// No transform of this link is at or after the stamp yet (retry later).
    #[error(
        "no transform {parent:?} -> {child:?} at or after t = {at:.3} s yet (latest {latest:.3} s)"
    )]
    NotYet {
        parent: String,
        child: String,
        at: f64,
        latest: f64,
    },
    #[error(
        "no transform {parent:?} -> {child:?} at or before t = {at:.3} s (oldest kept {oldest:.3} s)"
    )]
    TooOld {
        parent: String,
        child: String,
        at: f64,
        oldest: f64,
    },
}

/// A rigid transform in f64 as received: translation and unit quaternion (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    pub t: [f64; 3],
    pub q: [f64; 4],
}

impl Rigid {
    /// As an f32 isometry. The simulated Fetch publishes f32 values, so this
    /// cast is exact for them (what makes its episodes equal the in-process ones).
    pub fn to_f32(&self) -> Isometry3<f32> {
        let [x, y, z, w] = self.q;
        Isometry3::from_parts(
            Translation3::new(self.t[0] as f32, self.t[1] as f32, self.t[2] as f32),
            UnitQuaternion::new_unchecked(Quaternion::new(w as f32, x as f32, y as f32, z as f32)),
        )
    }

    pub fn to_f64(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.q;
        Isometry3::from_parts(
            Translation3::new(self.t[0], self.t[1], self.t[2]),
            UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)),
        )
    }

    pub fn from_f32(iso: &Isometry3<f32>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion().coords; // (i, j, k, w)
        Self {
            t: [t.x as f64, t.y as f64, t.z as f64],
            q: [q.x as f64, q.y as f64, q.z as f64, q.w as f64],
        }
    }
}

#[derive(Clone, Debug)]
struct Link {
    parent: String,
    is_static: bool,
    /// Oldest first: (first stamp, last stamp, transform). Repeats of one
    /// transform extend its entry, so a robot standing still for minutes
    /// (republishing the same pose) keeps its whole history in one entry.
    history: VecDeque<(Time, Time, Rigid)>,
}

/// Stamped transforms by child frame.
#[derive(Clone, Debug, Default)]
pub struct TfBuffer {
    links: HashMap<String, Link>,
}

impl TfBuffer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one transform; a malformed one is refused (and not stored), as
    /// tf2 refuses NaN and denormalised quaternions.
    pub fn insert(&mut self, t: &TransformStamped, is_static: bool) -> Result<(), TfError> {
        let parent = t.header.frame_id.trim_start_matches('/').to_string();
        let child = t.child_frame_id.trim_start_matches('/').to_string();
        let bad = |reason: String| TfError::Invalid {
            parent: parent.clone(),
            child: child.clone(),
            reason,
        };
        if parent.is_empty() || child.is_empty() {
            return Err(bad("empty frame name".into()));
        }
        if parent == child {
            return Err(bad("a frame cannot be its own parent".into()));
        }
        let tr = t.transform.translation;
        let r = t.transform.rotation;
        let vals = [tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w];
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("non-finite value in {vals:?}")));
        }
        if vals[..3].iter().any(|v| v.abs() > 1e6) {
            return Err(bad(format!("translation beyond 1000 km: {:?}", &vals[..3])));
        }
        let n = (r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w).sqrt();
        if (n - 1.0).abs() > 1e-3 {
            return Err(bad(format!("quaternion of norm {n} (must be 1)")));
        }
        let rigid = Rigid {
            t: [tr.x, tr.y, tr.z],
            q: [r.x, r.y, r.z, r.w],
        };
        let link = self.links.entry(child.clone()).or_insert_with(|| Link {
            parent: parent.clone(),
            is_static,
            history: VecDeque::new(),
        });
        if link.parent != parent || link.is_static != is_static {
            // The tree changed shape (tf2 does the same: the newest parent wins).
            link.parent = parent;
            link.is_static = is_static;
            link.history.clear();
        }
        if is_static {
            link.history.clear();
        }
        // Keep the history sorted by stamp; out-of-order arrivals are inserted in place.
        let stamp = t.header.stamp;
        if let Some(last) = link.history.back_mut()
            && last.2 == rigid
            && stamp >= last.1
        {
            last.1 = stamp;
            return Ok(());
        }
        let pos = link.history.partition_point(|(s, _, _)| *s <= stamp);
        link.history.insert(pos, (stamp, stamp, rigid));
        while link.history.len() > HISTORY {
            link.history.pop_front();
        }
        Ok(())
    }

    /// The links from `target` down to `source` (target-most first), each
    /// the latest transform at or before `at` (`None`: the latest of all).
    pub fn chain(
        &self,
        target: &str,
        source: &str,
        at: Option<Time>,
    ) -> Result<Vec<Rigid>, TfError> {
        let target = target.trim_start_matches('/');
        let mut frame = source.trim_start_matches('/').to_string();
        let mut out = Vec::new();
        while frame != target {
            if out.len() >= MAX_DEPTH {
                return Err(TfError::Loop {
                    source_frame: source.into(),
                });
            }
            let Some(link) = self.links.get(&frame) else {
                if out.is_empty() {
                    let mut known: Vec<&str> = self.links.keys().map(String::as_str).collect();
                    known.sort_unstable();
                    return Err(TfError::UnknownFrame {
                        frame,
                        known: if known.is_empty() {
                            "none".into()
                        } else {
                            known.join(", ")
                        },
                    });
                }
                return Err(TfError::NotConnected {
                    source_frame: source.into(),
                    target: target.into(),
                    root: frame,
                });
            };
            out.push(Self::pick(link, &frame, at)?);
            frame = link.parent.clone();
        }
        out.reverse();
        Ok(out)
    }

    fn pick(link: &Link, child: &str, at: Option<Time>) -> Result<Rigid, TfError> {
        let (Some(first), Some(last)) = (link.history.front(), link.history.back()) else {
            // A link is created with one entry and never emptied below one.
            return Err(TfError::UnknownFrame {
                frame: child.into(),
                known: "(an empty history)".into(),
            });
        };
        match at {
            _ if link.is_static => Ok(last.2),
            None => Ok(last.2),
            Some(at) => {
                if last.1 < at {
                    return Err(TfError::NotYet {
                        parent: link.parent.clone(),
                        child: child.into(),
                        at: at.as_secs_f64(),
                        latest: last.1.as_secs_f64(),
                    });
                }
                if first.0 > at {
                    return Err(TfError::TooOld {
                        parent: link.parent.clone(),
                        child: child.into(),
                        at: at.as_secs_f64(),
                        oldest: first.0.as_secs_f64(),
                    });
                }
                let i = link.history.partition_point(|(s, _, _)| *s <= at);
                Ok(link.history[i - 1].2)
            }
        }
    }

    /// `target <- source` composed in f32, left to right from the target,
    /// the order in which `world::robot::camera_pose` composes the chain.
    pub fn lookup_f32(
        &self,
        target: &str,
        source: &str,
        at: Option<Time>,
    ) -> Result<Isometry3<f32>, TfError> {
        self.lookup_from(Isometry3::identity(), target, source, at)
    }

    /// `start * (target <- source)`, multiplied link by link onto `start`
    /// (float products do not associate: this is the order that reproduces
    /// `world::robot::camera_pose` bit for bit from the base pose).
    pub fn lookup_from(
        &self,
        start: Isometry3<f32>,
        target: &str,
        source: &str,
        at: Option<Time>,
    ) -> Result<Isometry3<f32>, TfError> {
        Ok(self
            .chain(target, source, at)?
            .iter()
            .fold(start, |acc, r| acc * r.to_f32()))
    }

    /// The floor projection `(x, y, yaw)` of `target <- source` (the base's
    /// pose as AMCL reports it), composed in f64.
    pub fn planar(
        &self,
        target: &str,
        source: &str,
        at: Option<Time>,
    ) -> Result<[f64; 3], TfError> {
        let iso = self
            .chain(target, source, at)?
            .iter()
            .fold(Isometry3::<f64>::identity(), |acc, r| acc * r.to_f64());
        let q = iso.rotation.quaternion();
        // Yaw of the rotation's x axis projected to the floor.
        let yaw = (2.0 * (q.w * q.k + q.i * q.j)).atan2(1.0 - 2.0 * (q.j * q.j + q.k * q.k));
        let t = iso.translation.vector;
        Ok([t.x, t.y, yaw])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Quaternion as Q, Transform, Vector3};

    fn ts(parent: &str, child: &str, secs: u32, x: f64, q: [f64; 4]) -> TransformStamped {
        TransformStamped {
            header: Header {
                seq: 0,
                stamp: Time { secs, nsecs: 0 },
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 { x, y: 0.0, z: 0.0 },
                rotation: Q {
                    x: q[0],
                    y: q[1],
                    z: q[2],
                    w: q[3],
                },
            },
        }
    }

    const ID: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    #[test]
    fn chains_compose_and_pick_by_stamp() {
        let mut b = TfBuffer::new();
        b.insert(&ts("map", "base", 10, 1.0, ID), false).unwrap();
        b.insert(&ts("map", "base", 20, 2.0, ID), false).unwrap();
        b.insert(&ts("base", "cam", 0, 0.5, ID), true).unwrap();
        let at = |s| Some(Time { secs: s, nsecs: 0 });
        let p = b.lookup_f32("map", "cam", at(15)).unwrap();
        assert_eq!(p.translation.vector.x, 1.5);
        let p = b.lookup_f32("map", "cam", at(20)).unwrap();
        assert_eq!(p.translation.vector.x, 2.5);
        assert!(matches!(
            b.lookup_f32("map", "cam", at(21)),
            Err(TfError::NotYet { .. })
        ));
        assert!(matches!(
            b.lookup_f32("map", "cam", at(5)),
            Err(TfError::TooOld { .. })
        ));
        let e = b.lookup_f32("map", "gripper", None).unwrap_err();
        assert!(e.to_string().contains("unknown frame \"gripper\""), "{e}");
        let e = b.lookup_f32("odom", "cam", None).unwrap_err();
        assert!(matches!(e, TfError::NotConnected { .. }), "{e}");
    }

    #[test]
    fn malformed_transforms_are_refused() {
        let mut b = TfBuffer::new();
        assert!(
            b.insert(&ts("map", "base", 1, f64::NAN, ID), false)
                .is_err()
        );
        assert!(
            b.insert(&ts("map", "base", 1, 0.0, [0.0, 0.0, 0.0, 2.0]), false)
                .is_err()
        );
        assert!(b.insert(&ts("", "base", 1, 0.0, ID), false).is_err());
        assert!(b.insert(&ts("a", "a", 1, 0.0, ID), false).is_err());
        assert!(b.links.is_empty());
        // a loop a -> b -> a is reported, not followed forever
        b.insert(&ts("a", "b", 1, 0.0, ID), true).unwrap();
        b.insert(&ts("b", "a", 1, 0.0, ID), true).unwrap();
        assert!(matches!(
            b.lookup_f32("map", "a", None),
            Err(TfError::Loop { .. })
        ));
    }

    #[test]
    fn planar_recovers_yaw() {
        let mut b = TfBuffer::new();
        let yaw = 2.5f64;
        let q = [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()];
        b.insert(&ts("map", "odom", 0, 0.0, ID), true).unwrap();
        b.insert(&ts("odom", "base", 3, 1.25, q), false).unwrap();
        let [x, _, y] = b.planar("map", "base", None).unwrap();
        assert_eq!(x, 1.25);
        assert!((y - yaw).abs() < 1e-12);
    }
}
