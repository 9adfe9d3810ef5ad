//! One sink per input: what every adapter does with a message of one of the configured
//! inputs, so that the node (DDS samples) and replay (bag payloads) cannot drift apart.
//!
//! An adapter turns what it received into an [`Input`] (replay decodes a payload with
//! [`Router::decode`]; the node gets typed samples from DDS and converts them with the same
//! [`crate::convert`] functions) and hands it to [`Router::handle`], which applies the one
//! frame rule, reassembles maps published in parts, feeds the pipeline and counts what it
//! took and what it dropped. The prior-map file is loaded here too.
//!
//! Two maps: the reference map (`prior_map_topic` or `prior_map_file`: every landmark the
//! scorer scores) and, when `localiser_map_topic` is set, the localiser's active map (what the
//! localiser actually loaded; see [`crate::core::active_map`]). Each has its own assembler, so
//! the parts of one never abandon the other's. With the topic set, the router tells the
//! pipeline before the first input that the localiser's map comes separately; a localiser map
//! that arrives before any reference map is held until one has come, so that its unknown ids
//! (ids the reference map does not hold) are counted against a map, and warned about once.
//!
//! The frame rule: a pose whose `header.frame_id` is neither `map_frame` nor empty is
//! transformed into `map_frame` through /tf; while no transform at all is known it is dropped
//! and counted as `wrong_frame` (a pose in the odom frame scored against map-frame landmarks
//! would be garbage), with one warning per frame naming it and the `map_frame` parameter.
//! With `sensors` configured, a scan belongs to the sensor whose `frame_id` is its
//! `header.frame_id`; a scan whose frame names none is dropped and counted as
//! `unknown_sensor`, with one warning per frame naming it and the sensors' frames. With no
//! sensors, every scan is the one 360-degree sensor's, in whatever frame.
//!
//! Between the frame rule and the pipeline sits the transform tree ([`crate::frames`]):
//! /tf and /tf_static feed its buffer; with `pose_source: tf` each scan's pose comes from
//! it, a pose in another frame is transformed through it, and sensors configured without a
//! mount are placed by it. What waits for transforms that never come is dropped and counted
//! as `no_transform`, with one warning per missing link. An adapter calls
//! [`Router::end_of_input`] where its input ends (a bag's end), so nothing waits across
//! drives.

use crate::convert::{self, MapAssembler, PoseIn, ScanIn};
use crate::core::{ActiveMap, AssociationSource, CoreParams, MapUpdate};
use crate::frames::{Framed, Frames, FramesConfig};
use crate::msgs::map_scorer_msgs::{Detections, LandmarkMap, MatchedLandmarks};
use crate::msgs::tf2_msgs::TFMessage;
use crate::msgs::vision_msgs::Detection3DArray;
use crate::msgs::RosMessage;
use crate::params::{DetectionsType, InputParams};
use crate::pipeline::{EventSink, PipelineError};
use crate::tf::{Inserted, StampedTransform};
use std::collections::BTreeSet;
use std::path::Path;

/// Which of the configured inputs a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum InputKind {
    /// The vehicle pose (`pose_topic`, of `pose_type`).
    Pose,
    /// The localiser's matches (`matches_topic`), with `association_source: localiser`.
    Matches,
    /// Raw detections (`detections_topic`, of `detections_type`), with
    /// `association_source: detections`.
    Detections,
    /// The prior map (`prior_map_topic`), when no `prior_map_file` is given.
    PriorMap,
    /// The localiser's active map (`localiser_map_topic`), when that is set.
    LocaliserMap,
    /// Transforms (/tf).
    Tf,
    /// Static transforms (/tf_static).
    TfStatic,
}

impl InputKind {
    /// The name diagnostics and logs use.
    pub fn name(self) -> &'static str {
        match self {
            InputKind::Pose => "pose",
            InputKind::Matches => "matches",
            InputKind::Detections => "detections",
            InputKind::PriorMap => "prior_map",
            InputKind::LocaliserMap => "localiser_map",
            InputKind::Tf => "tf",
            InputKind::TfStatic => "tf_static",
        }
    }
}

/// One message of an input, decoded.
#[derive(Debug)]
pub enum Input {
    /// A pose and its header's frame.
    Pose(PoseIn),
    /// One scan's matches (or raw detections) and its header's frame.
    Scan(ScanIn),
    /// A prior map, or one part of a map published in parts.
    MapPart(LandmarkMap),
    /// The localiser's map, or one part of it.
    LocaliserMapPart(LandmarkMap),
    /// The transforms of one TFMessage (`is_static`: of /tf_static).
    Transforms {
        /// Its transforms.
        transforms: Vec<StampedTransform>,
        /// Whether they came on /tf_static.
        is_static: bool,
    },
    /// A message of this input that did not decode.
    Undecodable(InputKind),
}

/// What the router took and dropped, per input.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct InputCounts {
    /// Poses taken (in any frame).
    pub poses: u64,
    /// Scans taken.
    pub scans: u64,
    /// Matches in the scans taken.
    pub matches: u64,
    /// Raw detections in the scans taken (with `association_source: detections`).
    pub detections: u64,
    /// Whole prior maps taken (a map in parts counts once, when complete).
    pub prior_maps: u64,
    /// Messages of the inputs that did not decode.
    pub undecodable: u64,
    /// Parts of prior maps published in parts that could not be used (stale, duplicated,
    /// or of a map abandoned for a newer one).
    pub map_parts_dropped: u64,
    /// Poses dropped for their frame (also in the sessions' `wrong_frame` drops).
    pub wrong_frame: u64,
    /// Whole localiser maps taken (a map in parts counts once, when complete).
    pub localiser_maps: u64,
    /// Parts of localiser maps published in parts that could not be used (as
    /// `map_parts_dropped`).
    pub localiser_map_parts_dropped: u64,
    /// Ids of the localiser maps taken that the reference map did not hold when they were
    /// taken (ignored), summed over the maps.
    pub localiser_map_unknown_ids: u64,
    /// Scans dropped because their frame names none of the configured sensors.
    pub unknown_sensor: u64,
    /// Transforms taken into the buffer (of /tf and /tf_static).
    pub transforms: u64,
    /// Transforms the buffer dropped: older than its cache, repeating a stamp it holds, or
    /// not finite (tf2's TF_OLD_DATA and TF_REPEATED_DATA, and invalid ones).
    pub transforms_dropped: u64,
    /// Poses and scans dropped because the transforms they needed never came.
    pub no_transform: u64,
}

impl InputCounts {
    /// Both counts added.
    fn plus(self, other: &InputCounts) -> InputCounts {
        InputCounts {
            poses: self.poses + other.poses,
            scans: self.scans + other.scans,
            matches: self.matches + other.matches,
            detections: self.detections + other.detections,
            prior_maps: self.prior_maps + other.prior_maps,
            undecodable: self.undecodable + other.undecodable,
            map_parts_dropped: self.map_parts_dropped + other.map_parts_dropped,
            wrong_frame: self.wrong_frame + other.wrong_frame,
            localiser_maps: self.localiser_maps + other.localiser_maps,
            localiser_map_parts_dropped: self.localiser_map_parts_dropped
                + other.localiser_map_parts_dropped,
            localiser_map_unknown_ids: self.localiser_map_unknown_ids
                + other.localiser_map_unknown_ids,
            unknown_sensor: self.unknown_sensor + other.unknown_sensor,
            transforms: self.transforms + other.transforms,
            transforms_dropped: self.transforms_dropped + other.transforms_dropped,
            no_transform: self.no_transform + other.no_transform,
        }
    }
}

/// A prior-map file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PriorMapFileError {
    /// It cannot be read.
    #[error("reading prior map {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// It is not a prior-map CSV.
    #[error("prior map {path}: {source}")]
    Parse {
        /// The file.
        path: String,
        /// Why.
        source: crate::mapfile::MapFileError,
    },
    /// The state store failed while taking it.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// The router of one adapter (see the module doc).
#[derive(Debug, Clone)]
pub struct Router {
    inputs: InputParams,
    /// Whether scans come as the localiser's matches or as raw detections.
    association_source: AssociationSource,
    map_frame: String,
    /// The configured sensors' frames, in the order of `CoreParams::sensors` (a scan's
    /// sensor is the index of its frame here); empty: no sensors configured.
    sensor_frames: Vec<String>,
    /// The transform tree, and what waits for it.
    frames: Frames,
    /// The topics of /tf and /tf_static (as the node resolved them; replay: `/tf`,
    /// `/tf_static`).
    tf_topics: [String; 2],
    assembler: MapAssembler,
    localiser_assembler: MapAssembler,
    /// Whether the pipeline has been told that the localiser's map comes separately.
    localiser_declared: bool,
    /// A whole localiser map that came before any reference map (the latest one).
    localiser_waiting: Option<Vec<u64>>,
    warned_unknown_ids: bool,
    counts: InputCounts,
    warned_frames: BTreeSet<String>,
    warned_sensor_frames: BTreeSet<String>,
    /// The links a no_transform warning has named.
    warned_links: BTreeSet<String>,
    warnings: Vec<String>,
}

impl Router {
    /// A router for the configured inputs, and the core's map frame and sensors.
    pub fn new(inputs: &InputParams, core: &CoreParams) -> Router {
        Router {
            inputs: inputs.clone(),
            association_source: core.association_source,
            map_frame: core.map_frame.clone(),
            sensor_frames: core.sensors.iter().map(|s| s.frame_id.clone()).collect(),
            frames: Frames::new(FramesConfig {
                map_frame: core.map_frame.clone(),
                base_frame: inputs.base_frame.clone(),
                pose_source: inputs.pose_source,
                cache_s: inputs.tf_cache_s,
                sensors: core
                    .sensors
                    .iter()
                    .map(|s| (s.frame_id.clone(), s.mount.is_none()))
                    .collect(),
            }),
            tf_topics: [TF_TOPIC.into(), TF_STATIC_TOPIC.into()],
            assembler: MapAssembler::default(),
            localiser_assembler: MapAssembler::default(),
            localiser_declared: false,
            localiser_waiting: None,
            warned_unknown_ids: false,
            counts: InputCounts::default(),
            warned_frames: BTreeSet::new(),
            warned_sensor_frames: BTreeSet::new(),
            warned_links: BTreeSet::new(),
            warnings: Vec::new(),
        }
    }

    /// The same router reading /tf and /tf_static on these topics (the node's, resolved and
    /// remapped).
    pub fn with_tf_topics(mut self, tf: &str, tf_static: &str) -> Router {
        self.tf_topics = [tf.to_string(), tf_static.to_string()];
        self
    }

    /// The topics of /tf and /tf_static.
    pub fn tf_topics(&self) -> &[String; 2] {
        &self.tf_topics
    }

    /// Whether the pose topic is an input (not with `pose_source: tf`).
    pub fn reads_pose_topic(&self) -> bool {
        self.frames.reads_pose_topic()
    }

    /// The input a topic carries (None: not one of ours). The prior-map topic is an input
    /// only when no `prior_map_file` is configured, the localiser-map topic only when set.
    pub fn input_of(&self, topic: &str) -> Option<InputKind> {
        if topic == self.inputs.pose_topic && self.reads_pose_topic() {
            Some(InputKind::Pose)
        } else if topic == self.inputs.matches_topic
            && self.association_source == AssociationSource::Localiser
        {
            Some(InputKind::Matches)
        } else if topic == self.inputs.detections_topic && !topic.is_empty() {
            // With the localiser's matches, the raw detections come beside them: frames
            // of what the localiser may have left (the candidates' input).
            Some(InputKind::Detections)
        } else if topic == self.inputs.prior_map_topic && self.inputs.prior_map_file.is_none() {
            Some(InputKind::PriorMap)
        } else if topic == self.inputs.localiser_map_topic && self.has_localiser_map() {
            Some(InputKind::LocaliserMap)
        } else if topic == self.tf_topics[0] {
            Some(InputKind::Tf)
        } else if topic == self.tf_topics[1] {
            Some(InputKind::TfStatic)
        } else {
            None
        }
    }

    /// The topic scans come on: the localiser's matches, or the raw detections.
    pub fn scan_topic(&self) -> &str {
        match self.association_source {
            AssociationSource::Localiser => &self.inputs.matches_topic,
            AssociationSource::Detections => &self.inputs.detections_topic,
        }
    }

    /// Whether the localiser's map comes on its own topic (else it is the reference map).
    fn has_localiser_map(&self) -> bool {
        !self.inputs.localiser_map_topic.is_empty()
    }

    /// The ROS type an input must carry.
    pub fn expected_type(&self, kind: InputKind) -> &'static str {
        match kind {
            InputKind::Pose => self.inputs.pose_type.ros_name(),
            InputKind::Matches => MatchedLandmarks::ROS_NAME,
            InputKind::Detections => self.inputs.detections_type.ros_name(),
            InputKind::PriorMap | InputKind::LocaliserMap => LandmarkMap::ROS_NAME,
            InputKind::Tf | InputKind::TfStatic => TFMessage::ROS_NAME,
        }
    }

    /// Decodes a CDR payload of `kind`.
    pub fn decode(&self, kind: InputKind, payload: &[u8]) -> Input {
        let decoded = match kind {
            InputKind::Pose => {
                convert::decode_pose(self.inputs.pose_type, payload).map(Input::Pose)
            }
            InputKind::Matches => convert::decode_scan(payload).map(Input::Scan),
            InputKind::Detections => match self.inputs.detections_type {
                DetectionsType::Detections => {
                    Detections::from_cdr(payload).map(|m| Input::Scan(convert::detections(&m)))
                }
                DetectionsType::Detection3DArray => Detection3DArray::from_cdr(payload).map(|m| {
                    Input::Scan(convert::detection3d_array(
                        &m,
                        &self.inputs.detection_classes,
                    ))
                }),
            },
            InputKind::PriorMap => LandmarkMap::from_cdr(payload).map(Input::MapPart),
            InputKind::LocaliserMap => LandmarkMap::from_cdr(payload).map(Input::LocaliserMapPart),
            InputKind::Tf | InputKind::TfStatic => {
                TFMessage::from_cdr(payload).map(|m| Input::Transforms {
                    transforms: convert::transforms(&m),
                    is_static: kind == InputKind::TfStatic,
                })
            }
        };
        let mut decoded = decoded.unwrap_or(Input::Undecodable(kind));
        if let Input::Scan(s) = &mut decoded {
            s.scan.frame_only = kind == InputKind::Detections
                && self.association_source == AssociationSource::Localiser;
        }
        decoded
    }

    /// Feeds one input to the pipeline. Bad input is counted, never an error; an error is
    /// the state store failing. Returns the prior-map update when a whole map was taken.
    pub fn handle(
        &mut self,
        pipeline: &mut impl EventSink,
        input: Input,
    ) -> Result<Option<MapUpdate>, PipelineError> {
        if !self.localiser_declared && self.has_localiser_map() {
            // Before any input reaches the core: sessions wait for the localiser's map.
            self.localiser_declared = true;
            pipeline.handle_active_map(ActiveMap::Awaited);
        }
        match input {
            Input::Pose(p) => {
                self.counts.poses += 1;
                let mut out = Vec::new();
                self.frames.pose(p.pose, &p.frame_id, &mut out);
                self.emit(pipeline, out)?;
            }
            Input::Transforms {
                transforms,
                is_static,
            } => {
                let mut out = Vec::new();
                for t in transforms {
                    match self.frames.transform(t, is_static, &mut out) {
                        Inserted::Stored => self.counts.transforms += 1,
                        _ => self.counts.transforms_dropped += 1,
                    }
                }
                self.emit(pipeline, out)?;
            }
            Input::Scan(ScanIn { mut scan, frame_id }) => {
                if !self.sensor_frames.is_empty() {
                    match self.sensor_frames.iter().position(|f| *f == frame_id) {
                        Some(i) => scan.sensor = i as u16,
                        None => {
                            self.counts.unknown_sensor += 1;
                            if self.warned_sensor_frames.insert(frame_id.clone()) {
                                self.warnings.push(format!(
                                    "{}: scans in frame '{frame_id}' are dropped (counted as \
                                     unknown_sensor): the sensors' frames are [{}]",
                                    self.scan_topic(),
                                    self.sensor_frames.join(", ")
                                ));
                            }
                            return Ok(None);
                        }
                    }
                }
                let mut out = Vec::new();
                self.frames.scan(scan, &frame_id, &mut out);
                self.emit(pipeline, out)?;
            }
            Input::MapPart(part) => {
                let dropped = self.assembler.dropped_parts;
                let whole = self.assembler.push(&part);
                self.counts.map_parts_dropped += self.assembler.dropped_parts - dropped;
                if let Some((map, stamp)) = whole {
                    self.counts.prior_maps += 1;
                    let update = pipeline.handle_prior_map(&map, Some(stamp))?;
                    if let Some(ids) = self.localiser_waiting.take() {
                        self.take_localiser_map(pipeline, ids);
                    }
                    return Ok(Some(update));
                }
            }
            Input::LocaliserMapPart(part) => self.localiser_map_part(pipeline, &part),
            Input::Undecodable(_) => self.counts.undecodable += 1,
        }
        Ok(None)
    }

    /// Hands on what the transform stage released, counting and warning about what it
    /// dropped.
    fn emit(
        &mut self,
        pipeline: &mut impl EventSink,
        out: Vec<Framed>,
    ) -> Result<(), PipelineError> {
        for item in out {
            match item {
                Framed::Pose(pose) => pipeline.handle_pose(pose)?,
                Framed::Scan(scan) => {
                    self.counts.scans += 1;
                    self.counts.matches += scan.matches.len() as u64;
                    self.counts.detections += scan.detections.len() as u64;
                    pipeline.handle_scan(scan)?;
                }
                Framed::Mount { sensor, at } => pipeline.handle_sensor_mount(sensor, at)?,
                Framed::WrongFrame { frame } => {
                    self.counts.wrong_frame += 1;
                    pipeline.handle_wrong_frame_pose();
                    if self.warned_frames.insert(frame.clone()) {
                        self.warnings.push(format!(
                            "{}: poses in frame '{frame}' are dropped (counted as wrong_frame): \
                             the map_frame parameter is '{}', and no transform to it is known \
                             (nothing on {})",
                            self.inputs.pose_topic,
                            self.map_frame,
                            self.tf_topics.join(" or ")
                        ));
                    }
                }
                Framed::NoTransform {
                    held, reason, link, ..
                } => {
                    self.counts.no_transform += 1;
                    if self.warned_links.insert(link) {
                        let what = match held {
                            crate::frames::Held::Pose => "a pose",
                            crate::frames::Held::Scan => "a scan",
                        };
                        self.warnings.push(format!(
                            "{what} was dropped (counted as no_transform; warned once per \
                             link): its transform did not come within tf_cache_s = {} s: \
                             {reason}",
                            self.inputs.tf_cache_s
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The input ended (a bag's end): what waits for transforms is released or dropped,
    /// and the buffer forgets its dynamic transforms (see [`crate::frames`]).
    pub fn end_of_input(&mut self, pipeline: &mut impl EventSink) -> Result<(), PipelineError> {
        let mut out = Vec::new();
        self.frames.finish(&mut out);
        self.emit(pipeline, out)
    }

    /// A new input begins (a bag): the sensors' mounts from tf are resolved afresh from it
    /// (see [`crate::frames::Frames::begin`]).
    pub fn begin_input(&mut self, pipeline: &mut impl EventSink) -> Result<(), PipelineError> {
        let mut out = Vec::new();
        self.frames.begin(&mut out);
        self.emit(pipeline, out)
    }

    /// How many poses and scans wait for transforms.
    pub fn waiting_for_transforms(&self) -> usize {
        self.frames.waiting()
    }

    /// One localiser map, or a part of one: assembled, then handed over once whole (held
    /// while no reference map has come).
    fn localiser_map_part(&mut self, pipeline: &mut impl EventSink, part: &LandmarkMap) {
        let dropped = self.localiser_assembler.dropped_parts;
        let whole = self.localiser_assembler.push(part);
        let now_dropped = self.localiser_assembler.dropped_parts - dropped;
        if now_dropped > 0 {
            self.counts.localiser_map_parts_dropped += now_dropped;
            self.warnings.push(format!(
                "{}: dropped {now_dropped} part(s) of a localiser map published in parts \
                 (stale, repeated, or of a map abandoned for a newer one)",
                self.inputs.localiser_map_topic
            ));
        }
        if let Some((map, _)) = whole {
            self.counts.localiser_maps += 1;
            let ids = map.iter().map(|l| l.id).collect();
            if pipeline.core().landmarks().is_empty() {
                self.localiser_waiting = Some(ids);
            } else {
                self.take_localiser_map(pipeline, ids);
            }
        }
    }

    /// Hands a whole localiser map to the pipeline; counts its unknown ids and warns about
    /// them once.
    fn take_localiser_map(&mut self, pipeline: &mut impl EventSink, ids: Vec<u64>) {
        let update = pipeline.handle_active_map(ActiveMap::Ids(ids));
        self.counts.localiser_map_unknown_ids += update.unknown as u64;
        if update.unknown > 0 && !self.warned_unknown_ids {
            self.warned_unknown_ids = true;
            self.warnings.push(format!(
                "{}: {} id(s) of the localiser's map are not in the reference map (e.g. {:?}): \
                 ignored, counted as localiser_map_unknown_ids (warned once). The reference map \
                 ({}) must be the full map the localiser's map was taken from.",
                self.inputs.localiser_map_topic,
                update.unknown,
                update.unknown_examples,
                self.reference_map_name()
            ));
        }
    }

    /// Where the reference map comes from, for messages.
    fn reference_map_name(&self) -> String {
        match &self.inputs.prior_map_file {
            Some(file) => file.display().to_string(),
            None => self.inputs.prior_map_topic.clone(),
        }
    }

    /// Loads `prior_map_file`, when one is configured, into the pipeline.
    pub fn load_prior_map_file(
        &mut self,
        pipeline: &mut impl EventSink,
    ) -> Result<Option<MapUpdate>, PriorMapFileError> {
        let Some(file) = self.inputs.prior_map_file.clone() else {
            return Ok(None);
        };
        let update = pipeline.handle_prior_map(&read_prior_map_file(&file)?, None)?;
        self.counts.prior_maps += 1;
        if let Some(ids) = self.localiser_waiting.take() {
            self.take_localiser_map(pipeline, ids);
        }
        Ok(Some(update))
    }

    /// Whether another router's worker run of the next bag can stand for this one's: the
    /// state that decides what the next messages do is the same (map assembly, the frames
    /// already warned about), and no localiser's map is routed (its state spans bags).
    /// Counts and warnings are not compared: a worker run starts them afresh and
    /// [`Router::take_worker_state`] adds them.
    pub fn runs_like(&self, other: &Router) -> bool {
        !self.has_localiser_map()
            && self.assembler.same_state(&other.assembler)
            && self.warned_frames == other.warned_frames
            && self.warned_sensor_frames == other.warned_sensor_frames
            && self.warned_links == other.warned_links
            && self.frames.same_state(&other.frames)
    }

    /// A copy to run the next bag with on a worker: the same state, counts and warnings empty.
    pub fn for_worker(&self) -> Router {
        Router {
            counts: InputCounts::default(),
            warnings: Vec::new(),
            ..self.clone()
        }
    }

    /// Takes over the state a worker run of the next bag ended in and adds what it counted;
    /// its warnings are the caller's to take (they were, message by message).
    pub fn take_worker_state(&mut self, finished: Router) {
        let counts = finished.counts.clone();
        let mine = std::mem::take(&mut self.counts);
        *self = Router {
            counts: mine.plus(&counts),
            warnings: std::mem::take(&mut self.warnings),
            ..finished
        };
    }

    /// What was taken and dropped so far.
    pub fn counts(&self) -> &InputCounts {
        &self.counts
    }

    /// Warnings raised since the last call (each frame, and unknown localiser-map ids, are
    /// warned about once).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }
}

/// The topic of /tf, as tf2's listener subscribes to it.
pub const TF_TOPIC: &str = "/tf";
/// The topic of /tf_static.
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// Reads a prior-map CSV file.
pub fn read_prior_map_file(
    file: &Path,
) -> Result<Vec<crate::core::PriorLandmark>, PriorMapFileError> {
    let path = file.display().to_string();
    let text = std::fs::read_to_string(file).map_err(|source| PriorMapFileError::Read {
        path: path.clone(),
        source,
    })?;
    crate::mapfile::parse_prior_map_csv(&text)
        .map_err(|source| PriorMapFileError::Parse { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::tests::part as map_part;
    use crate::core::{CoreParams, Pose};
    use crate::model::ModelParams;
    use crate::pipeline::Pipeline;

    fn pose_in(frame: &str, stamp: i64) -> Input {
        Input::Pose(PoseIn {
            pose: Pose {
                stamp,
                x: 1.0,
                y: 2.0,
                yaw: 0.0,
                covariance: None,
            },
            frame_id: frame.into(),
        })
    }

    #[test]
    fn poses_in_another_frame_are_dropped_counted_and_warned_about_once() {
        let dir = std::env::temp_dir().join(format!("map_scorer_router_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut pipeline, _) =
            Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
        pipeline
            .handle_prior_map(&[crate::core::PriorLandmark {
                id: 1,
                class: crate::core::LandmarkClass::Pole,
                position: [0.0, 0.0, 0.0],
            }])
            .unwrap();
        let mut router = Router::new(&InputParams::default(), &CoreParams::default());
        for (k, frame) in ["map", "", "odom", "odom", "base_link"].iter().enumerate() {
            router
                .handle(&mut pipeline, pose_in(frame, k as i64 * 1_000_000))
                .unwrap();
        }
        router
            .handle(&mut pipeline, Input::Undecodable(InputKind::Pose))
            .unwrap();
        assert_eq!(router.counts().poses, 5);
        assert_eq!(router.counts().wrong_frame, 3);
        assert_eq!(router.counts().undecodable, 1);
        let warnings = router.take_warnings();
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(warnings[0].contains("'odom'") && warnings[0].contains("map_frame"));
        assert!(router.take_warnings().is_empty());
        let (counts, quality) = pipeline.core().session_quality().unwrap();
        assert_eq!(quality.wrong_frame, 3);
        assert_eq!(counts.poses_in, 5);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// With sensors, each scan is its frame's sensor's; a frame of no sensor is dropped,
    /// counted and warned about once per frame. Without, every frame is sensor 0's.
    #[test]
    fn scans_belong_to_the_sensor_of_their_frame_and_other_frames_are_dropped() {
        use crate::core::SensorModel;
        use crate::pipeline::EventSink;
        struct Scans(Vec<crate::core::Scan>, crate::core::Core);
        impl EventSink for Scans {
            fn handle_pose(&mut self, _: Pose) -> Result<(), PipelineError> {
                Ok(())
            }
            fn handle_scan(&mut self, scan: crate::core::Scan) -> Result<(), PipelineError> {
                self.0.push(scan);
                Ok(())
            }
            fn handle_sensor_mount(
                &mut self,
                _: u16,
                _: Option<[f64; 3]>,
            ) -> Result<(), PipelineError> {
                Ok(())
            }
            fn handle_wrong_frame_pose(&mut self) {}
            fn handle_prior_map(
                &mut self,
                _: &[crate::core::PriorLandmark],
                _: Option<crate::core::Stamp>,
            ) -> Result<MapUpdate, PipelineError> {
                Ok(MapUpdate::default())
            }
            fn handle_active_map(&mut self, _: ActiveMap) -> crate::core::ActiveMapUpdate {
                unreachable!("no localiser map topic")
            }
            fn handle_tick(&mut self, _: crate::core::Stamp) -> Result<(), PipelineError> {
                Ok(())
            }
            fn core(&self) -> &crate::core::Core {
                &self.1
            }
        }
        let scan_in = |frame: &str, stamp: i64| {
            Input::Scan(ScanIn {
                scan: crate::core::Scan {
                    stamp,
                    matches: Vec::new(),
                    sensor: 0,
                    detections: Vec::new(),
                    frame_only: false,
                },
                frame_id: frame.into(),
            })
        };
        let sensor = |name: &str, frame: &str| SensorModel {
            frame_id: frame.into(),
            mount: Some([0.0; 3]),
            ..SensorModel::named(name)
        };
        let core = CoreParams {
            sensors: vec![sensor("front", "cam_front"), sensor("rear", "cam_rear")],
            ..CoreParams::default()
        };
        let mut sink = Scans(Vec::new(), crate::core::Core::new(core.clone()).unwrap());
        let mut router = Router::new(&InputParams::default(), &core);
        for (k, frame) in ["cam_rear", "cam_front", "lidar", "", "lidar", "cam_rear"]
            .iter()
            .enumerate()
        {
            router.handle(&mut sink, scan_in(frame, k as i64)).unwrap();
        }
        let got: Vec<(i64, u16)> = sink.0.iter().map(|s| (s.stamp, s.sensor)).collect();
        assert_eq!(got, [(0, 1), (1, 0), (5, 1)]);
        assert_eq!(
            (router.counts().scans, router.counts().unknown_sensor),
            (3, 3)
        );
        let warnings = router.take_warnings();
        assert_eq!(warnings.len(), 2, "one per frame: {warnings:?}");
        assert!(
            warnings[0].contains("'lidar'") && warnings[0].contains("[cam_front, cam_rear]"),
            "{warnings:?}"
        );
        // No sensors: any frame, sensor 0.
        let mut sink = Scans(
            Vec::new(),
            crate::core::Core::new(CoreParams::default()).unwrap(),
        );
        let mut router = Router::new(&InputParams::default(), &CoreParams::default());
        router.handle(&mut sink, scan_in("lidar", 1)).unwrap();
        assert_eq!(
            (
                sink.0.len(),
                sink.0[0].sensor,
                router.counts().unknown_sensor
            ),
            (1, 0, 0)
        );
    }

    /// The localiser's map: in parts, assembled apart from the prior map's parts (interleaved,
    /// neither abandons the other), held until a reference map has come, its unknown ids
    /// counted per map and warned about once; the pipeline awaits it from the first input.
    #[test]
    fn localiser_maps_assemble_apart_wait_for_the_reference_map_and_count_unknown_ids() {
        let dir = std::env::temp_dir().join(format!("map_scorer_router_lm_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut pipeline, _) =
            Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
        let inputs = InputParams {
            localiser_map_topic: "/localiser/map".into(),
            ..InputParams::default()
        };
        let mut router = Router::new(&inputs, &CoreParams::default());
        let mut feed = |router: &mut Router, input: Input| {
            router.handle(&mut pipeline, input).unwrap();
        };
        feed(
            &mut router,
            Input::LocaliserMapPart(map_part(5, 0, 2, &[1, 2])),
        );
        feed(&mut router, Input::MapPart(map_part(3, 1, 2, &[3, 4])));
        feed(
            &mut router,
            Input::LocaliserMapPart(map_part(5, 1, 2, &[9])),
        );
        assert_eq!(router.counts().localiser_maps, 1);
        assert_eq!(
            router.counts().localiser_map_unknown_ids,
            0,
            "held, not counted yet"
        );
        feed(&mut router, Input::MapPart(map_part(3, 0, 2, &[1, 2])));
        assert_eq!(router.counts().prior_maps, 1);
        assert_eq!(router.counts().map_parts_dropped, 0);
        assert_eq!(router.counts().localiser_map_parts_dropped, 0);
        assert_eq!(router.counts().localiser_map_unknown_ids, 1, "id 9");
        feed(
            &mut router,
            Input::LocaliserMapPart(map_part(6, 0, 0, &[1, 8, 9])),
        );
        assert_eq!(router.counts().localiser_map_unknown_ids, 3);
        // A stale part of the older localiser map: dropped, counted, warned.
        feed(
            &mut router,
            Input::LocaliserMapPart(map_part(5, 0, 2, &[1])),
        );
        assert_eq!(router.counts().localiser_map_parts_dropped, 1);
        let warnings = router.take_warnings();
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(warnings[0].contains("not in the reference map") && warnings[0].contains("[9]"));
        assert!(warnings[1].contains("dropped 1 part"));
        let core = pipeline.core();
        assert_eq!(core.landmarks().len(), 4);
        let status = core.active_map_status();
        assert_eq!((status.in_force, status.landmarks), ("localiser", 3));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn without_a_localiser_topic_the_reference_map_stays_in_force() {
        let dir =
            std::env::temp_dir().join(format!("map_scorer_router_ref_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut pipeline, _) =
            Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
        let mut router = Router::new(&InputParams::default(), &CoreParams::default());
        assert_eq!(router.input_of(""), None, "an empty topic is no input");
        router
            .handle(&mut pipeline, Input::MapPart(map_part(1, 0, 0, &[1])))
            .unwrap();
        router.handle(&mut pipeline, pose_in("map", 0)).unwrap();
        assert_eq!(pipeline.core().active_map_status().in_force, "reference");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn topics_route_to_their_input_and_payloads_that_do_not_decode_are_named() {
        let mut inputs = InputParams::default();
        let router = Router::new(&inputs, &CoreParams::default());
        assert_eq!(router.input_of(&inputs.pose_topic), Some(InputKind::Pose));
        assert_eq!(
            router.input_of(&inputs.prior_map_topic),
            Some(InputKind::PriorMap)
        );
        assert_eq!(router.input_of("/other"), None);
        assert_eq!(router.input_of(""), None);
        inputs.localiser_map_topic = "/localiser/map".into();
        let router = Router::new(&inputs, &CoreParams::default());
        assert_eq!(
            router.input_of("/localiser/map"),
            Some(InputKind::LocaliserMap)
        );
        assert_eq!(
            router.expected_type(InputKind::LocaliserMap),
            LandmarkMap::ROS_NAME
        );
        assert!(matches!(
            router.decode(InputKind::LocaliserMap, &[1, 2, 3]),
            Input::Undecodable(InputKind::LocaliserMap)
        ));
        let whole = map_part(1, 0, 0, &[7]).to_cdr();
        assert!(matches!(
            router.decode(InputKind::LocaliserMap, &whole),
            Input::LocaliserMapPart(m) if m.landmarks[0].id == 7
        ));
        assert!(matches!(
            router.decode(InputKind::Matches, &[1, 2, 3]),
            Input::Undecodable(InputKind::Matches)
        ));
        inputs.prior_map_file = Some("map.csv".into());
        let router = Router::new(&inputs, &CoreParams::default());
        assert_eq!(
            router.input_of(&inputs.prior_map_topic),
            None,
            "the file wins"
        );
    }
}
