//! Poses and scans brought into the map frame through the transform tree, pure: what the
//! router does between the decoded inputs and the core, for the node and replay alike.
//!
//! It holds a [`TransformBuffer`] fed with /tf and /tf_static, and three jobs that need it:
//! - `pose_source: tf`: each scan's vehicle pose is the pose of `base_frame` in `map_frame`
//!   at the scan's stamp, looked up in the buffer and handed to the core just before the
//!   scan (one pose per scan stamp; the pose topic is not read).
//! - A pose of the pose topic in a frame other than `map_frame` is transformed into it at
//!   its stamp (position, heading and the covariance's (x, y) block rotated). While the
//!   buffer holds no transform at all, such a pose is dropped at once as `wrong_frame`,
//!   the rule without tf.
//! - A sensor configured without a mount is placed where tf says: `base_frame` to its
//!   frame at each of its scans' stamps, handed to the core ([`Framed::Mount`]) whenever
//!   it differs from the one before. Until every such sensor's mount has been resolved
//!   once, poses wait too, so that the trail's first points are swept with the sensors the
//!   scans will have.
//!
//! What cannot be transformed yet waits, as tf2's message filter waits: each stream (poses,
//! scans) in its own arrival order, released from its front as soon as the buffer can, so
//! the core sees each stream in the order it came and only the interleaving of the two
//! changes (which it tolerates; see `core::session`). A slow tf is therefore late, never
//! lost. What waits is judged by stamps, never by a clock: an item is given up once any
//! stream (poses, scans, dynamic transforms) has moved more than the buffer's cache past
//! its stamp (its transforms would have left the cache by then), or when the input ends
//! ([`Frames::finish`]); a given-up scan or pose is a [`Framed::NoTransform`] naming the
//! lookup that failed. With nothing to look up (poses in the map frame, every mount
//! configured) everything passes straight through, untouched.

use crate::core::{Pose, Scan, Stamp};
use crate::tf::{planar, to_planar, Inserted, LookupError, StampedTransform, TransformBuffer};
use std::collections::VecDeque;

/// Where the vehicle's pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// The pose topic (`pose_topic` of `pose_type`).
    #[default]
    Topic,
    /// The transform tree: `base_frame` in `map_frame` at each scan's stamp.
    Tf,
}

impl std::str::FromStr for PoseSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "topic" => Ok(PoseSource::Topic),
            "tf" => Ok(PoseSource::Tf),
            other => Err(format!(
                "pose_source must be 'topic' or 'tf', not '{other}'"
            )),
        }
    }
}

impl PoseSource {
    /// The parameter's value.
    pub fn name(self) -> &'static str {
        match self {
            PoseSource::Topic => "topic",
            PoseSource::Tf => "tf",
        }
    }
}

/// What [`Frames`] needs to know of the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct FramesConfig {
    /// The frame of the map and of the poses the core takes.
    pub map_frame: String,
    /// The vehicle's frame (the sensors' mounts are in it).
    pub base_frame: String,
    /// Where poses come from.
    pub pose_source: PoseSource,
    /// The buffer's cache, seconds (`tf_cache_s`); also how long an item waits.
    pub cache_s: f64,
    /// Each configured sensor's frame, and whether its mount comes from tf (in the order of
    /// the core's sensors: a scan's `sensor` indexes it).
    pub sensors: Vec<(String, bool)>,
}

/// What kind of item was given up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Held {
    /// A pose of the pose topic.
    Pose,
    /// A scan.
    Scan,
}

/// What the router hands on, in this order.
#[derive(Debug, Clone, PartialEq)]
pub enum Framed {
    /// A pose in the map frame.
    Pose(Pose),
    /// A scan whose pose and sensor mount the core will find.
    Scan(Scan),
    /// A sensor mounted from tf now sits at (x, y) metres, yaw radians, in `base_frame`
    /// (None: not known any more, at the input's end).
    Mount {
        /// Its index.
        sensor: u16,
        /// x, y, yaw.
        at: Option<[f64; 3]>,
    },
    /// A pose in another frame while the buffer holds no transform: `wrong_frame`.
    WrongFrame {
        /// Its frame.
        frame: String,
    },
    /// A pose or scan whose transforms never came: `no_transform`.
    NoTransform {
        /// Which.
        held: Held,
        /// Its stamp.
        stamp: Stamp,
        /// The lookup that failed: "map -> base_link: ...".
        reason: String,
        /// The link it names, for one warning per link.
        link: String,
    },
}

impl Framed {
    /// What waited for `link` in vain: the lookup's error says why.
    fn no_transform(held: Held, stamp: Stamp, link: String, e: &LookupError) -> Framed {
        Framed::NoTransform {
            held,
            stamp,
            reason: format!("{link}: {e}"),
            link,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct HeldPose {
    pose: Pose,
    frame: String,
}

/// The stage (see the module doc).
#[derive(Debug, Clone)]
pub struct Frames {
    config: FramesConfig,
    buffer: TransformBuffer,
    poses: VecDeque<HeldPose>,
    scans: VecDeque<(Scan, String)>,
    /// The mount last handed to the core, per sensor (None: not yet, or configured).
    mounts_sent: Vec<Option<[f64; 3]>>,
    /// Whether poses may pass without waiting for the tf mounts (all resolved once, or
    /// given up on).
    mounts_settled: bool,
    /// The newest stamp seen on any stream, for giving up.
    newest: Option<Stamp>,
    /// The stamp of the last pose made from tf (two sensors' scans of one instant get one).
    last_tf_pose: Option<Stamp>,
}

impl Frames {
    /// A stage for the configuration, with an empty buffer.
    pub fn new(config: FramesConfig) -> Frames {
        let mounts_settled = !config.sensors.iter().any(|(_, from_tf)| *from_tf);
        Frames {
            buffer: TransformBuffer::new(config.cache_s),
            poses: VecDeque::new(),
            scans: VecDeque::new(),
            mounts_sent: vec![None; config.sensors.len()],
            mounts_settled,
            newest: None,
            last_tf_pose: None,
            config,
        }
    }

    /// The buffer (its counts of dropped transforms, lookups for tests).
    pub fn buffer(&self) -> &TransformBuffer {
        &self.buffer
    }

    /// Whether the pose topic is read at all.
    pub fn reads_pose_topic(&self) -> bool {
        self.config.pose_source == PoseSource::Topic
    }

    /// How many poses and scans wait for transforms.
    pub fn waiting(&self) -> usize {
        self.poses.len() + self.scans.len()
    }

    /// One transform of /tf (`is_static` false) or /tf_static; what it made possible is
    /// appended to `out`.
    pub fn transform(
        &mut self,
        t: StampedTransform,
        is_static: bool,
        out: &mut Vec<Framed>,
    ) -> Inserted {
        let stamp = t.stamp;
        let inserted = self.buffer.insert(t, is_static);
        if !is_static && inserted == Inserted::Stored {
            self.saw(stamp);
        }
        self.release(false, out);
        inserted
    }

    /// A pose of the pose topic in `frame` (ignored with `pose_source: tf`).
    pub fn pose(&mut self, pose: Pose, frame: &str, out: &mut Vec<Framed>) {
        if !self.reads_pose_topic() {
            return;
        }
        let in_map = frame.is_empty() || frame == self.config.map_frame;
        if !in_map && self.buffer.is_empty() {
            out.push(Framed::WrongFrame {
                frame: frame.to_string(),
            });
            return;
        }
        self.saw(pose.stamp);
        if in_map && self.poses.is_empty() && self.mounts_settled {
            out.push(Framed::Pose(pose));
        } else {
            self.poses.push_back(HeldPose {
                pose,
                frame: frame.to_string(),
            });
        }
        self.release(false, out);
    }

    /// A scan of the sensor `scan.sensor`, taken in `frame`.
    pub fn scan(&mut self, scan: Scan, frame: &str, out: &mut Vec<Framed>) {
        self.saw(scan.stamp);
        let direct = self.config.pose_source == PoseSource::Topic
            && !self.mount_from_tf(scan.sensor)
            && self.scans.is_empty();
        if direct {
            out.push(Framed::Scan(scan));
        } else {
            self.scans.push_back((scan, frame.to_string()));
        }
        self.release(false, out);
    }

    /// The input ended (a bag's end): everything waiting is released where the buffer can
    /// place it and given up otherwise, and the dynamic transforms are forgotten (the next
    /// drive brings its own; statics stay).
    pub fn finish(&mut self, out: &mut Vec<Framed>) {
        self.release(true, out);
        self.buffer.clear_dynamic();
        self.newest = None;
        self.last_tf_pose = None;
    }

    /// A new input begins (a bag): the mounts from tf are forgotten and resolved again from
    /// its transforms, so that a drive's result never depends on the drive before it (and
    /// the parallel replay's worker runs, which start afresh, agree with the sequential one).
    pub fn begin(&mut self, out: &mut Vec<Framed>) {
        // Every such sensor, sent or not: the core may hold a mount another stage sent.
        for (i, (_, from_tf)) in self.config.sensors.iter().enumerate() {
            self.mounts_sent[i] = None;
            if *from_tf {
                out.push(Framed::Mount {
                    sensor: i as u16,
                    at: None,
                });
            }
        }
        self.mounts_settled = !self.config.sensors.iter().any(|(_, from_tf)| *from_tf);
    }

    /// Whether another stage would treat the next input exactly as this one once both
    /// [`Frames::begin`] it: nothing waiting in either, no dynamic transforms, the same
    /// statics (the mounts are resolved afresh by `begin`).
    pub fn same_state(&self, other: &Frames) -> bool {
        self.waiting() == 0
            && other.waiting() == 0
            && self.config == other.config
            && self.buffer.same_statics_only(&other.buffer)
            && self.newest == other.newest
            && self.last_tf_pose == other.last_tf_pose
    }

    fn mount_from_tf(&self, sensor: u16) -> bool {
        self.config
            .sensors
            .get(sensor as usize)
            .is_some_and(|(_, from_tf)| *from_tf)
    }

    fn saw(&mut self, stamp: Stamp) {
        self.newest = Some(self.newest.map_or(stamp, |n| n.max(stamp)));
    }

    /// Whether an item at `stamp` has waited as long as it may.
    fn expired(&self, stamp: Stamp) -> bool {
        let cache = crate::core::events::seconds(self.config.cache_s);
        self.newest.is_some_and(|n| n > stamp.saturating_add(cache))
    }

    /// Releases what the buffer can now place, from the front of each stream; with `all`
    /// (or once expired) the front is given up when it cannot be placed.
    fn release(&mut self, all: bool, out: &mut Vec<Framed>) {
        // Scans first: their mounts settle what poses wait for.
        while let Some((scan, frame)) = self.scans.front() {
            match self.place_scan(scan, frame) {
                Ok((pose, mount)) => {
                    let (scan, _) = self.scans.pop_front().expect("front");
                    if let Some(at) = mount {
                        let sent = &mut self.mounts_sent[scan.sensor as usize];
                        if *sent != Some(at) {
                            *sent = Some(at);
                            out.push(Framed::Mount {
                                sensor: scan.sensor,
                                at: Some(at),
                            });
                        }
                    }
                    if let Some(pose) = pose {
                        if self.last_tf_pose != Some(pose.stamp) {
                            self.last_tf_pose = Some(pose.stamp);
                            out.push(Framed::Pose(pose));
                        }
                    }
                    out.push(Framed::Scan(scan));
                }
                Err((link, e)) if all || self.expired(scan.stamp) => {
                    let stamp = scan.stamp;
                    self.scans.pop_front();
                    out.push(Framed::no_transform(Held::Scan, stamp, link, &e));
                }
                Err(_) => break,
            }
        }
        if !self.mounts_settled {
            // A mount tf already holds at the oldest waiting pose's stamp (a static, as a
            // rigid mount is) is handed over without waiting for a scan of the sensor.
            if let Some(stamp) = self.poses.front().map(|p| p.pose.stamp) {
                for (i, (frame, from_tf)) in self.config.sensors.iter().enumerate() {
                    if !*from_tf || self.mounts_sent[i].is_some() {
                        continue;
                    }
                    if let Ok((x, y, yaw)) = self.lookup(&self.config.base_frame, frame, stamp) {
                        self.mounts_sent[i] = Some([x, y, yaw]);
                        out.push(Framed::Mount {
                            sensor: i as u16,
                            at: Some([x, y, yaw]),
                        });
                    }
                }
            }
            let resolved = self
                .config
                .sensors
                .iter()
                .zip(&self.mounts_sent)
                .all(|((_, from_tf), sent)| !from_tf || sent.is_some());
            let oldest = self.poses.front().map(|p| p.pose.stamp);
            if resolved || all || oldest.is_some_and(|s| self.expired(s)) {
                self.mounts_settled = true;
            }
        }
        if !self.mounts_settled {
            return;
        }
        while let Some(held) = self.poses.front() {
            match self.place_pose(held) {
                Ok(pose) => {
                    self.poses.pop_front();
                    out.push(Framed::Pose(pose));
                }
                Err((link, e)) if all || self.expired(held.pose.stamp) => {
                    let stamp = held.pose.stamp;
                    self.poses.pop_front();
                    out.push(Framed::no_transform(Held::Pose, stamp, link, &e));
                }
                Err(_) => break,
            }
        }
    }

    /// A scan's pose (with `pose_source: tf`) and its sensor's mount (mounted from tf).
    #[allow(clippy::type_complexity)]
    fn place_scan(
        &self,
        scan: &Scan,
        frame: &str,
    ) -> Result<(Option<Pose>, Option<[f64; 3]>), (String, LookupError)> {
        let c = &self.config;
        let mount = if self.mount_from_tf(scan.sensor) {
            let (x, y, yaw) = self.lookup(&c.base_frame, frame, scan.stamp)?;
            Some([x, y, yaw])
        } else {
            None
        };
        let pose = match c.pose_source {
            PoseSource::Topic => None,
            PoseSource::Tf => {
                let (x, y, yaw) = self.lookup(&c.map_frame, &c.base_frame, scan.stamp)?;
                Some(Pose {
                    stamp: scan.stamp,
                    x,
                    y,
                    yaw,
                    covariance: None,
                })
            }
        };
        Ok((pose, mount))
    }

    /// A pose of the topic in the map frame.
    fn place_pose(&self, held: &HeldPose) -> Result<Pose, (String, LookupError)> {
        let map = &self.config.map_frame;
        if held.frame.is_empty() || held.frame == *map {
            return Ok(held.pose);
        }
        let t = self
            .buffer
            .lookup(map, &held.frame, held.pose.stamp)
            .map_err(|e| (format!("{map} -> {}", held.frame), e))?;
        let p = held.pose;
        let (x, y, yaw) = to_planar(&(t * planar(p.x, p.y, p.yaw)));
        let (_, _, turn) = to_planar(&t);
        Ok(Pose {
            x,
            y,
            yaw,
            covariance: p.covariance.map(|c| rotate_covariance(&c, turn)),
            ..p
        })
    }

    /// (x, y, yaw) of `source` in `target` at `stamp`; the error names the lookup.
    fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp: Stamp,
    ) -> Result<(f64, f64, f64), (String, LookupError)> {
        self.buffer
            .lookup(target, source, stamp)
            .map(|t| to_planar(&t))
            .map_err(|e| (format!("{target} -> {source}"), e))
    }
}

/// A row-major (x, y, yaw) covariance seen from a frame turned by `turn` radians: R C Rᵀ,
/// R the rotation of the (x, y) plane (yaw's variance unchanged).
fn rotate_covariance(c: &[f64; 9], turn: f64) -> [f64; 9] {
    let (s, co) = turn.sin_cos();
    let r = [[co, -s, 0.0], [s, co, 0.0], [0.0, 0.0, 1.0]];
    let mut rc = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            rc[i][j] = (0..3).map(|k| r[i][k] * c[k * 3 + j]).sum();
        }
    }
    let mut out = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            out[i * 3 + j] = (0..3).map(|k| rc[i][k] * r[j][k]).sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{Match, NANOS_PER_SEC};

    const S: Stamp = NANOS_PER_SEC;

    fn tf(parent: &str, child: &str, stamp: Stamp, x: f64, y: f64, yaw: f64) -> StampedTransform {
        StampedTransform::planar(parent, child, stamp, [x, y, yaw])
    }

    fn scan(stamp: Stamp, sensor: u16) -> Scan {
        Scan {
            stamp,
            matches: vec![Match {
                landmark_id: 1,
                observed: [1.0, 0.0, 0.0],
            }],
            sensor,
            detections: Vec::new(),
            frame_only: false,
        }
    }

    fn pose(stamp: Stamp, x: f64) -> Pose {
        Pose {
            stamp,
            x,
            y: 0.0,
            yaw: 0.0,
            covariance: None,
        }
    }

    fn config(pose_source: PoseSource, camera_from_tf: bool) -> FramesConfig {
        FramesConfig {
            map_frame: "map".into(),
            base_frame: "base_link".into(),
            pose_source,
            cache_s: 10.0,
            sensors: vec![("camera".into(), camera_from_tf)],
        }
    }

    #[test]
    fn with_nothing_to_look_up_everything_passes_straight_through() {
        let mut f = Frames::new(config(PoseSource::Topic, false));
        let mut out = Vec::new();
        f.pose(pose(0, 1.0), "map", &mut out);
        f.pose(pose(1, 2.0), "", &mut out);
        f.scan(scan(1, 0), "camera", &mut out);
        assert_eq!(
            out,
            [
                Framed::Pose(pose(0, 1.0)),
                Framed::Pose(pose(1, 2.0)),
                Framed::Scan(scan(1, 0))
            ]
        );
        // A pose in another frame with no transform known: wrong_frame, as without tf.
        out.clear();
        f.pose(pose(2, 0.0), "odom", &mut out);
        assert_eq!(
            out,
            [Framed::WrongFrame {
                frame: "odom".into()
            }]
        );
    }

    #[test]
    fn poses_from_tf_are_interpolated_at_each_scan_and_a_slow_tf_is_late_never_lost() {
        let mut f = Frames::new(config(PoseSource::Tf, false));
        let mut out = Vec::new();
        f.transform(tf("map", "odom", 0, 10.0, 0.0, 0.0), true, &mut out);
        f.transform(tf("odom", "base_link", 0, 0.0, 0.0, 0.0), false, &mut out);
        // The scan at 0.5 s comes before the odometry that brackets it: it waits.
        f.pose(pose(0, 99.0), "map", &mut out); // the pose topic is not read
        f.scan(scan(S / 2, 0), "camera", &mut out);
        f.scan(scan(S * 3 / 4, 0), "camera", &mut out);
        assert!(out.is_empty(), "{out:?}");
        assert_eq!(f.waiting(), 2);
        f.transform(tf("odom", "base_link", S, 2.0, 0.0, 0.0), false, &mut out);
        let placed: Vec<(Stamp, f64)> = out
            .iter()
            .filter_map(|o| match o {
                Framed::Pose(p) => Some((p.stamp, p.x)),
                _ => None,
            })
            .collect();
        assert_eq!(placed, [(S / 2, 11.0), (S * 3 / 4, 11.5)]);
        assert!(matches!(out[1], Framed::Scan(ref s) if s.stamp == S / 2));
        assert_eq!(f.waiting(), 0);
    }

    #[test]
    fn two_sensors_scans_of_one_instant_get_one_pose() {
        let mut c = config(PoseSource::Tf, false);
        c.sensors.push(("rear".into(), false));
        let mut f = Frames::new(c);
        let mut out = Vec::new();
        f.transform(tf("map", "base_link", 0, 0.0, 0.0, 0.0), false, &mut out);
        f.transform(tf("map", "base_link", S, 1.0, 0.0, 0.0), false, &mut out);
        f.scan(scan(S / 2, 0), "camera", &mut out);
        f.scan(scan(S / 2, 1), "rear", &mut out);
        let poses = out.iter().filter(|o| matches!(o, Framed::Pose(_))).count();
        let scans = out.iter().filter(|o| matches!(o, Framed::Scan(_))).count();
        assert_eq!((poses, scans), (1, 2));
    }

    #[test]
    fn a_missing_link_gives_the_scan_up_once_the_streams_pass_its_stamp_by_the_cache() {
        let mut f = Frames::new(config(PoseSource::Tf, false));
        let mut out = Vec::new();
        // odom -> base_link flows; map -> odom never comes.
        for k in 0..=12 {
            f.transform(
                tf("odom", "base_link", k * S, k as f64, 0.0, 0.0),
                false,
                &mut out,
            );
            if k == 1 {
                f.scan(scan(S, 0), "camera", &mut out);
            }
        }
        // 1 s + 10 s of cache: given up at the transform of 12 s.
        assert_eq!(out.len(), 1, "{out:?}");
        match &out[0] {
            Framed::NoTransform {
                held,
                stamp,
                link,
                reason,
            } => {
                assert_eq!((*held, *stamp), (Held::Scan, S));
                assert_eq!(link, "map -> base_link");
                assert!(reason.contains("'map'"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // At the input's end whatever still waits is given up.
        out.clear();
        f.scan(scan(12 * S, 0), "camera", &mut out);
        f.finish(&mut out);
        assert!(matches!(out[..], [Framed::NoTransform { stamp, .. }] if stamp == 12 * S));
    }

    #[test]
    fn a_pose_in_odom_is_brought_into_the_map_frame_with_its_covariance() {
        let mut f = Frames::new(config(PoseSource::Topic, false));
        let mut out = Vec::new();
        let turn = std::f64::consts::FRAC_PI_2;
        f.transform(tf("map", "odom", 0, 5.0, 0.0, turn), false, &mut out);
        f.transform(tf("map", "odom", 2 * S, 5.0, 0.0, turn), false, &mut out);
        let mut p = pose(S, 1.0);
        p.covariance = Some([4.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5]);
        f.pose(p, "odom", &mut out);
        let Framed::Pose(q) = &out[0] else {
            panic!("{out:?}")
        };
        assert!(
            (q.x - 5.0).abs() < 1e-12 && (q.y - 1.0).abs() < 1e-12,
            "{q:?}"
        );
        assert!((q.yaw - turn).abs() < 1e-12);
        let c = q.covariance.unwrap();
        // x and y swap their variances under a quarter turn.
        assert!((c[0] - 1.0).abs() < 1e-12 && (c[4] - 4.0).abs() < 1e-12 && c[8] == 0.5);
    }

    #[test]
    fn a_mount_from_tf_is_handed_over_once_and_poses_wait_for_it() {
        let mut f = Frames::new(config(PoseSource::Topic, true));
        let mut out = Vec::new();
        f.pose(pose(0, 0.0), "map", &mut out);
        f.scan(scan(S / 10, 0), "camera", &mut out);
        f.pose(pose(S / 5, 0.0), "map", &mut out);
        assert!(out.is_empty(), "{out:?}");
        // The static arrives late: the mount, the scan, then the poses in their order.
        f.transform(
            tf("base_link", "camera", 0, 1.5, 0.0, std::f64::consts::PI),
            true,
            &mut out,
        );
        assert!(matches!(
            out[0],
            Framed::Mount { sensor: 0, at: Some(at) } if at[0] == 1.5 && at[1].abs() < 1e-12
        ));
        assert!(matches!(out[1], Framed::Scan(_)));
        assert_eq!(out[2], Framed::Pose(pose(0, 0.0)));
        assert_eq!(out[3], Framed::Pose(pose(S / 5, 0.0)));
        // The next scan: the same mount, not handed over again.
        out.clear();
        f.scan(scan(S, 0), "camera", &mut out);
        assert_eq!(out, [Framed::Scan(scan(S, 0))]);
    }

    #[test]
    fn a_pose_in_a_frame_the_tree_never_links_is_given_up_naming_the_lookup() {
        let mut f = Frames::new(config(PoseSource::Topic, false));
        let mut out = Vec::new();
        // The tree has map -> odom, but the poses come in `gps`, which nothing links.
        f.transform(tf("map", "odom", 0, 1.0, 0.0, 0.0), true, &mut out);
        f.pose(pose(S, 0.0), "gps", &mut out);
        f.pose(pose(2 * S, 0.0), "map", &mut out);
        assert!(
            out.is_empty(),
            "the map-frame pose waits behind it: {out:?}"
        );
        f.pose(pose(12 * S, 0.0), "map", &mut out);
        match &out[..] {
            [Framed::NoTransform {
                held: Held::Pose,
                stamp,
                link,
                ..
            }, Framed::Pose(a), Framed::Pose(b)] => {
                assert_eq!((*stamp, link.as_str()), (S, "map -> gps"));
                assert_eq!(
                    (a.stamp, b.stamp),
                    (2 * S, 12 * S),
                    "in their arrival order"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_transforms_are_refused_and_counted_not_stored() {
        let mut f = Frames::new(config(PoseSource::Tf, false));
        let mut out = Vec::new();
        let mut nan = tf("map", "base_link", S, 0.0, 0.0, 0.0);
        nan.transform.translation.vector.x = f64::NAN;
        assert_eq!(f.transform(nan, false, &mut out), Inserted::Invalid);
        let own_parent = tf("base_link", "base_link", S, 0.0, 0.0, 0.0);
        assert_eq!(f.transform(own_parent, false, &mut out), Inserted::Invalid);
        assert_eq!(
            f.transform(tf("map", "base_link", S, 1.0, 0.0, 0.0), false, &mut out),
            Inserted::Stored
        );
        assert_eq!(
            f.transform(tf("map", "base_link", S, 2.0, 0.0, 0.0), false, &mut out),
            Inserted::Repeated
        );
        // The first stored value holds at its stamp; the repeat did not replace it.
        f.scan(scan(S, 0), "camera", &mut out);
        assert!(
            matches!(out[..], [Framed::Pose(p), Framed::Scan(_)] if p.x == 1.0),
            "{out:?}"
        );
        f.transform(
            tf("map", "base_link", 20 * S, 3.0, 0.0, 0.0),
            false,
            &mut out,
        );
        assert_eq!(
            f.transform(
                tf("map", "base_link", 5 * S, 3.0, 0.0, 0.0),
                false,
                &mut out
            ),
            Inserted::TooOld
        );
        let b = f.buffer();
        assert_eq!((b.invalid, b.repeated, b.too_old), (2, 1, 1));
    }

    #[test]
    fn a_bags_end_keeps_the_statics_and_forgets_the_rest() {
        let mut a = Frames::new(config(PoseSource::Tf, false));
        let mut b = a.clone();
        let mut out = Vec::new();
        for f in [&mut a, &mut b] {
            f.transform(tf("map", "odom", 0, 1.0, 0.0, 0.0), true, &mut out);
        }
        a.transform(tf("odom", "base_link", 0, 0.0, 0.0, 0.0), false, &mut out);
        assert!(!a.same_state(&b));
        a.finish(&mut out);
        b.finish(&mut out);
        assert!(a.same_state(&b));
    }
}
