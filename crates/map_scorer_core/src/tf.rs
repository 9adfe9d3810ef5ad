//! A transform buffer with tf2's semantics, pure: the node feeds it /tf and /tf_static, replay
//! feeds it the same messages from bags, and both look up the same transforms.
//!
//! What it keeps and answers, as tf2's `BufferCore` does:
//! - Each child frame has one parent per stamp (a transform `parent -> child` at a stamp);
//!   dynamic transforms are kept for `cache_s` behind the newest of their child frame, static
//!   ones for ever and at every time.
//! - [`TransformBuffer::lookup`] (`target`, `source`, stamp) gives the pose of `source` in
//!   `target` (the transform that maps points in `source` to `target`), through chains of any
//!   length up to a common ancestor: `map -> odom -> base_link -> camera`.
//! - Between two stored stamps it interpolates: translation linearly, rotation by slerp. It
//!   never extrapolates: a stamp before a link's oldest or after its newest is an error naming
//!   the link and its stored span (a transform stored once holds at its stamp only), as is a
//!   frame it has never heard of, and two frames in different trees.
//! - A transform older than `cache_s` behind the newest of its frame is dropped (tf2's
//!   `TF_OLD_DATA`), one repeating a stored stamp is ignored (`TF_REPEATED_DATA`): both
//!   counted. Out-of-order transforms within the cache are put in stamp order.
//! - A static that arrives late (after dynamic lookups began) holds at every time from then on.

use crate::core::Stamp;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::collections::{BTreeMap, HashMap, HashSet};

/// tf2's default cache length, seconds.
pub const DEFAULT_CACHE_S: f64 = 10.0;

/// Chains longer than this are taken for a loop in the tree (tf2 stops at 1000 links too).
const MAX_CHAIN: usize = 1000;

/// One transform: the pose of `child` in `parent` at `stamp` (geometry_msgs/TransformStamped).
#[derive(Debug, Clone, PartialEq)]
pub struct StampedTransform {
    /// header.frame_id.
    pub parent: String,
    /// child_frame_id.
    pub child: String,
    /// header.stamp.
    pub stamp: Stamp,
    /// The pose of the child frame in the parent frame.
    pub transform: Isometry3<f64>,
}

impl StampedTransform {
    /// A planar transform: `child` at (x, y) in `parent`, turned by yaw radians about z.
    pub fn planar(parent: &str, child: &str, stamp: Stamp, [x, y, yaw]: [f64; 3]) -> Self {
        StampedTransform {
            parent: parent.into(),
            child: child.into(),
            stamp,
            transform: planar(x, y, yaw),
        }
    }
}

/// Why a lookup failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LookupError {
    /// A frame no transform has named.
    #[error("frame '{0}' does not exist in the transform tree")]
    UnknownFrame(String),
    /// The two frames have no common ancestor.
    #[error(
        "'{target}' and '{source_frame}' are not part of the same tree (no link between them)"
    )]
    NotConnected {
        /// The target frame.
        target: String,
        /// The source frame.
        source_frame: String,
    },
    /// A link of the chain holds no transform at the stamp.
    #[error(
        "the link '{parent}' -> '{child}' has no transform at {stamp} ns: it holds {oldest} to {newest} \
         ns, and the buffer never extrapolates"
    )]
    Extrapolation {
        /// The link's parent.
        parent: String,
        /// The link's child.
        child: String,
        /// The stamp asked for.
        stamp: Stamp,
        /// Its oldest stored stamp.
        oldest: Stamp,
        /// Its newest.
        newest: Stamp,
    },
    /// A chain of more than 1000 links: a loop in the tree.
    #[error("the chain from '{0}' has a loop")]
    Loop(String),
}

/// What [`TransformBuffer::insert`] did with a transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inserted {
    /// Stored.
    Stored,
    /// Older than the cache behind the newest of its frame: dropped.
    TooOld,
    /// A stamp already stored for the frame: ignored.
    Repeated,
    /// Not finite, or a frame naming itself as its parent: dropped.
    Invalid,
}

/// The dynamic transforms of one child frame, by stamp (each with its parent then).
#[derive(Debug, Clone, Default)]
struct FrameCache {
    by_stamp: BTreeMap<Stamp, (String, Isometry3<f64>)>,
}

/// The buffer (see the module doc).
#[derive(Debug, Clone)]
pub struct TransformBuffer {
    cache: Stamp,
    dynamic: HashMap<String, FrameCache>,
    statics: HashMap<String, (String, Isometry3<f64>)>,
    /// Every frame a stored transform names as its parent.
    parents: HashSet<String>,
    /// Transforms dropped as older than the cache.
    pub too_old: u64,
    /// Transforms ignored as repeating a stored stamp.
    pub repeated: u64,
    /// Transforms dropped as not finite or naming their own frame as parent.
    pub invalid: u64,
}

impl Default for TransformBuffer {
    fn default() -> Self {
        TransformBuffer::new(DEFAULT_CACHE_S)
    }
}

impl TransformBuffer {
    /// An empty buffer keeping `cache_s` seconds of each dynamic frame.
    pub fn new(cache_s: f64) -> TransformBuffer {
        TransformBuffer {
            cache: crate::core::events::seconds(cache_s.max(0.0)),
            dynamic: HashMap::new(),
            statics: HashMap::new(),
            parents: HashSet::new(),
            too_old: 0,
            repeated: 0,
            invalid: 0,
        }
    }

    /// Takes one transform (`is_static`: from /tf_static).
    pub fn insert(&mut self, t: StampedTransform, is_static: bool) -> Inserted {
        let finite = t.transform.translation.vector.iter().all(|v| v.is_finite())
            && t.transform.rotation.coords.iter().all(|v| v.is_finite());
        if !finite || t.parent == t.child || t.parent.is_empty() || t.child.is_empty() {
            self.invalid += 1;
            return Inserted::Invalid;
        }
        if is_static {
            // A static replaces the one before (tf2 keeps the latest static of a frame).
            self.parents.insert(t.parent.clone());
            self.statics.insert(t.child, (t.parent, t.transform));
            return Inserted::Stored;
        }
        let frame = self.dynamic.entry(t.child).or_default();
        if let Some((&newest, _)) = frame.by_stamp.last_key_value() {
            if t.stamp < newest.saturating_sub(self.cache) {
                self.too_old += 1;
                return Inserted::TooOld;
            }
        }
        if frame.by_stamp.contains_key(&t.stamp) {
            self.repeated += 1;
            return Inserted::Repeated;
        }
        let parent = t.parent.clone();
        frame.by_stamp.insert(t.stamp, (t.parent, t.transform));
        let newest = *frame.by_stamp.last_key_value().expect("just inserted").0;
        let keep_from = newest.saturating_sub(self.cache);
        while frame
            .by_stamp
            .first_key_value()
            .is_some_and(|(&s, _)| s < keep_from)
        {
            frame.by_stamp.pop_first();
        }
        self.parents.insert(parent);
        Inserted::Stored
    }

    /// Whether any transform has named `frame` (as child or parent).
    pub fn knows(&self, frame: &str) -> bool {
        self.statics.contains_key(frame)
            || self.dynamic.contains_key(frame)
            || self.parents.contains(frame)
    }

    /// Whether it holds no transform at all.
    pub fn is_empty(&self) -> bool {
        self.statics.is_empty() && self.dynamic.is_empty()
    }

    /// Forgets the dynamic transforms (the statics stay): a new drive's input begins.
    pub fn clear_dynamic(&mut self) {
        self.dynamic.clear();
        self.parents = self.statics.values().map(|(p, _)| p.clone()).collect();
    }

    /// Whether both hold no dynamic transform and the same statics (bit for bit).
    pub fn same_statics_only(&self, other: &TransformBuffer) -> bool {
        let bits = |t: &Isometry3<f64>| {
            let v = t.translation.vector;
            let q = t.rotation.coords;
            [v.x, v.y, v.z, q.x, q.y, q.z, q.w].map(f64::to_bits)
        };
        self.dynamic.is_empty()
            && other.dynamic.is_empty()
            && self.cache == other.cache
            && self.statics.len() == other.statics.len()
            && self.statics.iter().all(|(child, (parent, t))| {
                other
                    .statics
                    .get(child)
                    .is_some_and(|(p, o)| p == parent && bits(o) == bits(t))
            })
    }

    /// The parent of `frame` at `stamp` and the pose of `frame` in it (None: a root, or no
    /// transform of it at all).
    fn link(
        &self,
        frame: &str,
        stamp: Stamp,
    ) -> Result<Option<(String, Isometry3<f64>)>, LookupError> {
        if let Some((parent, t)) = self.statics.get(frame) {
            return Ok(Some((parent.clone(), *t)));
        }
        let Some(cache) = self.dynamic.get(frame) else {
            return Ok(None);
        };
        let (oldest, newest) = match (
            cache.by_stamp.first_key_value(),
            cache.by_stamp.last_key_value(),
        ) {
            (Some((&o, _)), Some((&n, _))) => (o, n),
            _ => return Ok(None),
        };
        let extrapolation = |parent: &str| LookupError::Extrapolation {
            parent: parent.to_string(),
            child: frame.to_string(),
            stamp,
            oldest,
            newest,
        };
        if let Some((parent, t)) = cache.by_stamp.get(&stamp) {
            return Ok(Some((parent.clone(), *t)));
        }
        let before = cache.by_stamp.range(..stamp).next_back();
        let after = cache.by_stamp.range(stamp..).next();
        match (before, after) {
            (Some((&s0, (p0, t0))), Some((&s1, (p1, t1)))) => {
                if p0 != p1 {
                    // The parent changed between the two: tf2 takes the earlier one's
                    // parent; a pose between two trees cannot be interpolated.
                    return Err(extrapolation(p0));
                }
                let f = (stamp - s0) as f64 / (s1 - s0) as f64;
                let translation = t0.translation.vector.lerp(&t1.translation.vector, f);
                let rotation = t0.rotation.slerp(&t1.rotation, f);
                Ok(Some((
                    p0.clone(),
                    Isometry3::from_parts(Translation3::from(translation), rotation),
                )))
            }
            (Some((_, (p, _))), None) | (None, Some((_, (p, _)))) => Err(extrapolation(p)),
            (None, None) => Ok(None),
        }
    }

    /// The chain from `frame` up towards its root at `stamp`: each frame with the pose of
    /// `frame` in it (the first is `frame` itself, at identity), and the error of the link
    /// that stopped it before the root, if one did (a path may still join below it).
    fn chain(
        &self,
        frame: &str,
        stamp: Stamp,
    ) -> (Vec<(String, Isometry3<f64>)>, Option<LookupError>) {
        let mut out = vec![(frame.to_string(), Isometry3::identity())];
        let mut pose = Isometry3::identity();
        let mut at = frame.to_string();
        loop {
            match self.link(&at, stamp) {
                Ok(Some((parent, t))) => {
                    pose = t * pose;
                    out.push((parent.clone(), pose));
                    if out.len() > MAX_CHAIN {
                        return (out, Some(LookupError::Loop(frame.to_string())));
                    }
                    at = parent;
                }
                Ok(None) => return (out, None),
                Err(e) => return (out, Some(e)),
            }
        }
    }

    /// The pose of `source` in `target` at `stamp`: the transform that maps a point given in
    /// `source` to `target` (tf2's `lookupTransform(target, source, time)`). As tf2 walks
    /// it: up from the source, then up from the target until it meets the source's chain,
    /// so only the links between the two and their nearest common ancestor must hold at
    /// `stamp`.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp: Stamp,
    ) -> Result<Isometry3<f64>, LookupError> {
        // As tf2: one frame to itself is the identity, known or not.
        if target == source {
            return Ok(Isometry3::identity());
        }
        for frame in [target, source] {
            if !self.knows(frame) {
                return Err(LookupError::UnknownFrame(frame.to_string()));
            }
        }
        let (up_from_source, source_stopped) = self.chain(source, stamp);
        let mut target_in_frame = Isometry3::identity();
        let mut at = target.to_string();
        for _ in 0..=MAX_CHAIN {
            if let Some((_, source_in_frame)) = up_from_source.iter().find(|(f, _)| *f == at) {
                return Ok(target_in_frame.inverse() * source_in_frame);
            }
            match self.link(&at, stamp)? {
                Some((parent, t)) => {
                    target_in_frame = t * target_in_frame;
                    at = parent;
                }
                None => break,
            }
        }
        Err(source_stopped.unwrap_or_else(|| LookupError::NotConnected {
            target: target.to_string(),
            source_frame: source.to_string(),
        }))
    }
}

/// A planar pose as an isometry: (x, y) and yaw about z.
pub fn planar(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

/// The (x, y, yaw) of an isometry seen from above.
pub fn to_planar(t: &Isometry3<f64>) -> (f64, f64, f64) {
    let (_, _, yaw) = t.rotation.euler_angles();
    (t.translation.vector.x, t.translation.vector.y, yaw)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const S: Stamp = 1_000_000_000;

    fn tf(parent: &str, child: &str, stamp: Stamp, x: f64, y: f64, yaw: f64) -> StampedTransform {
        StampedTransform::planar(parent, child, stamp, [x, y, yaw])
    }

    fn close(got: (f64, f64, f64), want: (f64, f64, f64)) -> bool {
        (got.0 - want.0).abs() < 1e-9
            && (got.1 - want.1).abs() < 1e-9
            && (got.2 - want.2).abs() < 1e-9
    }

    /// map -> odom -> base_link (dynamic), base_link -> camera (static).
    fn vehicle() -> TransformBuffer {
        let mut b = TransformBuffer::default();
        b.insert(tf("map", "odom", 0, 10.0, 0.0, 0.0), false);
        b.insert(tf("map", "odom", 2 * S, 10.0, 2.0, 0.0), false);
        b.insert(tf("odom", "base_link", 0, 0.0, 0.0, 0.0), false);
        b.insert(tf("odom", "base_link", 2 * S, 4.0, 0.0, FRAC_PI_2), false);
        b.insert(tf("base_link", "camera", 0, 1.5, 0.0, 0.0), true);
        b
    }

    #[test]
    fn a_chain_of_any_length_composes_and_inverts() {
        let b = vehicle();
        // At 0: base_link at (10, 0) heading 0 in map; the camera 1.5 m ahead.
        assert!(close(
            to_planar(&b.lookup("map", "camera", 0).unwrap()),
            (11.5, 0.0, 0.0)
        ));
        // At 2 s: odom moved (10, 2), base_link at (4, 0) in odom heading +90: the camera is
        // 1.5 m along +y from (14, 2).
        let cam = to_planar(&b.lookup("map", "camera", 2 * S).unwrap());
        assert!(close(cam, (14.0, 3.5, FRAC_PI_2)), "{cam:?}");
        // The inverse direction, and a lookup within one branch.
        let inv =
            b.lookup("camera", "map", 2 * S).unwrap() * b.lookup("map", "camera", 2 * S).unwrap();
        assert!(close(to_planar(&inv), (0.0, 0.0, 0.0)));
        assert!(close(
            to_planar(&b.lookup("base_link", "camera", 5 * S).unwrap()),
            (1.5, 0.0, 0.0)
        ));
        assert!(close(
            to_planar(&b.lookup("odom", "odom", 7 * S).unwrap()),
            (0.0, 0.0, 0.0)
        ));
    }

    #[test]
    fn between_stamps_translation_is_linear_and_rotation_slerped() {
        let b = vehicle();
        let (x, y, yaw) = to_planar(&b.lookup("odom", "base_link", S).unwrap());
        assert!(
            close((x, y, yaw), (2.0, 0.0, FRAC_PI_2 / 2.0)),
            "{x} {y} {yaw}"
        );
        let (x, y, _) = to_planar(&b.lookup("map", "odom", S / 2).unwrap());
        assert!(close((x, y, 0.0), (10.0, 0.5, 0.0)));
    }

    #[test]
    fn it_never_extrapolates_and_names_the_link() {
        let b = vehicle();
        let e = b.lookup("map", "camera", 3 * S).unwrap_err();
        assert!(
            matches!(&e, LookupError::Extrapolation { child, newest, .. }
                if child == "base_link" && *newest == 2 * S),
            "{e}"
        );
        assert!(e.to_string().contains("never extrapolates"));
        assert!(
            b.lookup("map", "base_link", -1).is_err(),
            "before the oldest"
        );
        // One transform of a frame holds at its stamp only.
        let mut one = TransformBuffer::default();
        one.insert(tf("map", "base_link", 5 * S, 1.0, 2.0, 0.0), false);
        assert!(one.lookup("map", "base_link", 5 * S).is_ok());
        assert!(one.lookup("map", "base_link", 5 * S + 1).is_err());
    }

    #[test]
    fn a_missing_link_or_frame_is_an_error_naming_it() {
        let mut b = vehicle();
        assert_eq!(
            b.lookup("map", "lidar", 0).unwrap_err(),
            LookupError::UnknownFrame("lidar".into())
        );
        b.insert(tf("world", "gps", 0, 0.0, 0.0, 0.0), true);
        assert!(matches!(
            b.lookup("map", "gps", 0).unwrap_err(),
            LookupError::NotConnected { .. }
        ));
    }

    #[test]
    fn out_of_order_and_repeated_transforms_are_taken_as_tf2_does() {
        let mut b = TransformBuffer::new(10.0);
        assert_eq!(
            b.insert(tf("map", "base_link", 4 * S, 4.0, 0.0, 0.0), false),
            Inserted::Stored
        );
        // Older but within the cache: stored in stamp order, interpolated from.
        assert_eq!(
            b.insert(tf("map", "base_link", 2 * S, 2.0, 0.0, 0.0), false),
            Inserted::Stored
        );
        assert!(close(
            to_planar(&b.lookup("map", "base_link", 3 * S).unwrap()),
            (3.0, 0.0, 0.0)
        ));
        // The same stamp again, with other data: ignored, the first kept.
        assert_eq!(
            b.insert(tf("map", "base_link", 4 * S, 9.0, 0.0, 0.0), false),
            Inserted::Repeated
        );
        assert!(close(
            to_planar(&b.lookup("map", "base_link", 4 * S).unwrap()),
            (4.0, 0.0, 0.0)
        ));
        // Newer by more than the cache: the old ones expire; one older than the cache: dropped.
        b.insert(tf("map", "base_link", 20 * S, 20.0, 0.0, 0.0), false);
        assert!(b.lookup("map", "base_link", 3 * S).is_err(), "expired");
        assert_eq!(
            b.insert(tf("map", "base_link", 5 * S, 5.0, 0.0, 0.0), false),
            Inserted::TooOld
        );
        assert_eq!((b.repeated, b.too_old), (1, 1));
        // Non-finite, or a frame its own parent: dropped.
        assert_eq!(
            b.insert(tf("map", "map", 21 * S, 0.0, 0.0, 0.0), false),
            Inserted::Invalid
        );
        assert_eq!(
            b.insert(tf("map", "x", 21 * S, f64::NAN, 0.0, 0.0), false),
            Inserted::Invalid
        );
        assert_eq!(b.invalid, 2);
    }

    #[test]
    fn a_static_that_arrives_late_holds_at_every_time() {
        let mut b = TransformBuffer::default();
        b.insert(tf("map", "base_link", 0, 0.0, 0.0, 0.0), false);
        b.insert(tf("map", "base_link", 10 * S, 10.0, 0.0, 0.0), false);
        assert!(b.lookup("map", "camera", 5 * S).is_err(), "not yet");
        b.insert(tf("base_link", "camera", 99 * S, 0.5, 0.0, 0.0), true);
        assert!(close(
            to_planar(&b.lookup("map", "camera", 5 * S).unwrap()),
            (5.5, 0.0, 0.0)
        ));
        assert!(close(
            to_planar(&b.lookup("map", "camera", 0).unwrap()),
            (0.5, 0.0, 0.0)
        ));
    }
}
