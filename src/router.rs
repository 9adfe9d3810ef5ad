//! One door per input: what every adapter does with a message of one of the configured
//! inputs, so that the node (DDS samples) and replay (bag payloads) cannot drift apart.
//!
//! An adapter turns what it received into an [`Input`] (replay decodes a payload with
//! [`Router::decode`]; the node gets typed samples from DDS and converts them with the same
//! [`crate::convert`] functions) and hands it to [`Router::handle`], which applies the one
//! frame rule, reassembles prior maps published in parts, feeds the pipeline and counts what
//! it took and what it dropped. The prior-map file is loaded here too.
//!
//! The frame rule: a pose whose `header.frame_id` is neither `map_frame` nor empty is dropped
//! and counted as `wrong_frame` (a pose in the odom frame scored against map-frame landmarks
//! would be garbage), with one warning per frame naming it and the `map_frame` parameter.

use crate::convert::{self, MapAssembler, PoseIn};
use crate::core::{MapUpdate, Scan};
use crate::msgs::map_scorer_msgs::{LandmarkMap, MatchedLandmarks};
use crate::msgs::RosMessage;
use crate::params::InputParams;
use crate::pipeline::{Pipeline, PipelineError};
use std::collections::BTreeSet;
use std::path::Path;

/// Which of the configured inputs a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum InputKind {
    /// The vehicle pose (`pose_topic`, of `pose_type`).
    Pose,
    /// The localiser's matches (`matches_topic`).
    Matches,
    /// The prior map (`prior_map_topic`), when no `prior_map_file` is given.
    PriorMap,
}

impl InputKind {
    /// The name diagnostics and logs use.
    pub fn name(self) -> &'static str {
        match self {
            InputKind::Pose => "pose",
            InputKind::Matches => "matches",
            InputKind::PriorMap => "prior_map",
        }
    }
}

/// One message of an input, decoded.
#[derive(Debug)]
pub enum Input {
    /// A pose and its header's frame.
    Pose(PoseIn),
    /// One scan's matches.
    Scan(Scan),
    /// A prior map, or one part of a map published in parts.
    MapPart(LandmarkMap),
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
    /// Whole prior maps taken (a map in parts counts once, when complete).
    pub prior_maps: u64,
    /// Messages of the inputs that did not decode.
    pub undecodable: u64,
    /// Parts of prior maps published in parts that could not be used (stale, duplicated,
    /// or of a map abandoned for a newer one).
    pub map_parts_dropped: u64,
    /// Poses dropped for their frame (also in the sessions' `wrong_frame` drops).
    pub wrong_frame: u64,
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
#[derive(Debug)]
pub struct Router {
    inputs: InputParams,
    map_frame: String,
    assembler: MapAssembler,
    counts: InputCounts,
    warned_frames: BTreeSet<String>,
    warnings: Vec<String>,
}

impl Router {
    /// A router for the configured inputs and map frame.
    pub fn new(inputs: &InputParams, map_frame: &str) -> Router {
        Router {
            inputs: inputs.clone(),
            map_frame: map_frame.to_string(),
            assembler: MapAssembler::default(),
            counts: InputCounts::default(),
            warned_frames: BTreeSet::new(),
            warnings: Vec::new(),
        }
    }

    /// The input a topic carries (None: not one of ours). The prior-map topic is an input
    /// only when no `prior_map_file` is configured.
    pub fn input_of(&self, topic: &str) -> Option<InputKind> {
        if topic == self.inputs.pose_topic {
            Some(InputKind::Pose)
        } else if topic == self.inputs.matches_topic {
            Some(InputKind::Matches)
        } else if topic == self.inputs.prior_map_topic && self.inputs.prior_map_file.is_none() {
            Some(InputKind::PriorMap)
        } else {
            None
        }
    }

    /// The ROS type an input must carry.
    pub fn expected_type(&self, kind: InputKind) -> &'static str {
        match kind {
            InputKind::Pose => self.inputs.pose_type.ros_name(),
            InputKind::Matches => MatchedLandmarks::ROS_NAME,
            InputKind::PriorMap => LandmarkMap::ROS_NAME,
        }
    }

    /// Decodes a CDR payload of `kind`.
    pub fn decode(&self, kind: InputKind, payload: &[u8]) -> Input {
        let decoded = match kind {
            InputKind::Pose => {
                convert::decode_pose(self.inputs.pose_type, payload).map(Input::Pose)
            }
            InputKind::Matches => {
                MatchedLandmarks::from_cdr(payload).map(|m| Input::Scan(convert::scan(&m)))
            }
            InputKind::PriorMap => LandmarkMap::from_cdr(payload).map(Input::MapPart),
        };
        decoded.unwrap_or(Input::Undecodable(kind))
    }

    /// Feeds one input to the pipeline. Bad input is counted, never an error; an error is
    /// the state store failing. Returns the prior-map update when a whole map was taken.
    pub fn handle(
        &mut self,
        pipeline: &mut Pipeline,
        input: Input,
    ) -> Result<Option<MapUpdate>, PipelineError> {
        match input {
            Input::Pose(p) => {
                self.counts.poses += 1;
                if p.frame_id.is_empty() || p.frame_id == self.map_frame {
                    pipeline.handle_pose(p.pose)?;
                } else {
                    self.counts.wrong_frame += 1;
                    pipeline.handle_wrong_frame_pose();
                    if self.warned_frames.insert(p.frame_id.clone()) {
                        self.warnings.push(format!(
                            "{}: poses in frame '{}' are dropped (counted as wrong_frame): \
                             the map_frame parameter is '{}'",
                            self.inputs.pose_topic, p.frame_id, self.map_frame
                        ));
                    }
                }
            }
            Input::Scan(scan) => {
                self.counts.scans += 1;
                self.counts.matches += scan.matches.len() as u64;
                pipeline.handle_scan(scan)?;
            }
            Input::MapPart(part) => {
                let dropped = self.assembler.dropped_parts;
                let whole = self.assembler.push(&part);
                self.counts.map_parts_dropped += self.assembler.dropped_parts - dropped;
                if let Some(map) = whole {
                    self.counts.prior_maps += 1;
                    return pipeline.handle_prior_map(&map).map(Some);
                }
            }
            Input::Undecodable(_) => self.counts.undecodable += 1,
        }
        Ok(None)
    }

    /// Loads `prior_map_file`, when one is configured, into the pipeline.
    pub fn load_prior_map_file(
        &mut self,
        pipeline: &mut Pipeline,
    ) -> Result<Option<MapUpdate>, PriorMapFileError> {
        let Some(file) = self.inputs.prior_map_file.clone() else {
            return Ok(None);
        };
        let update = pipeline.handle_prior_map(&read_prior_map_file(&file)?)?;
        self.counts.prior_maps += 1;
        Ok(Some(update))
    }

    /// What was taken and dropped so far.
    pub fn counts(&self) -> &InputCounts {
        &self.counts
    }

    /// Warnings raised since the last call (each frame is warned about once).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }
}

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
    use crate::core::{CoreParams, Pose};
    use crate::model::ModelParams;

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
        let mut router = Router::new(&InputParams::default(), "map");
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

    #[test]
    fn topics_route_to_their_input_and_payloads_that_do_not_decode_are_named() {
        let mut inputs = InputParams::default();
        let router = Router::new(&inputs, "map");
        assert_eq!(router.input_of(&inputs.pose_topic), Some(InputKind::Pose));
        assert_eq!(
            router.input_of(&inputs.prior_map_topic),
            Some(InputKind::PriorMap)
        );
        assert_eq!(router.input_of("/other"), None);
        assert!(matches!(
            router.decode(InputKind::Matches, &[1, 2, 3]),
            Input::Undecodable(InputKind::Matches)
        ));
        inputs.prior_map_file = Some("map.csv".into());
        let router = Router::new(&inputs, "map");
        assert_eq!(
            router.input_of(&inputs.prior_map_topic),
            None,
            "the file wins"
        );
    }
}
