//! The predictors the score model can use: the paper's predictor variables and its
//! concentration ratio times detections, by the names the config file uses.

use crate::core::LandmarkPredictors;
use serde::{Deserialize, Serialize};

/// A predictor the model can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Predictor {
    /// n_F.
    Detections,
    /// Detected spanned angle, degrees.
    SpannedAngle,
    /// Ml, metres.
    TrackLength,
    /// Ma, square metres.
    DetectionArea,
    /// Possible spanned angle, degrees.
    PossibleSpannedAngle,
    /// Cr.
    ConcentrationRatio,
    /// Cr x n_F.
    CrXDetections,
}

impl Predictor {
    /// Every predictor, in table order.
    pub const ALL: [Predictor; 7] = [
        Predictor::Detections,
        Predictor::SpannedAngle,
        Predictor::TrackLength,
        Predictor::DetectionArea,
        Predictor::PossibleSpannedAngle,
        Predictor::ConcentrationRatio,
        Predictor::CrXDetections,
    ];

    /// The paper's final model.
    pub const DEFAULT: [Predictor; 4] = [
        Predictor::SpannedAngle,
        Predictor::TrackLength,
        Predictor::DetectionArea,
        Predictor::CrXDetections,
    ];

    /// The parameter and column name.
    pub fn name(self) -> &'static str {
        match self {
            Predictor::Detections => "detections",
            Predictor::SpannedAngle => "spanned_angle",
            Predictor::TrackLength => "track_length",
            Predictor::DetectionArea => "detection_area",
            Predictor::PossibleSpannedAngle => "possible_spanned_angle",
            Predictor::ConcentrationRatio => "concentration_ratio",
            Predictor::CrXDetections => "cr_x_detections",
        }
    }

    /// The column name with units, as `scored_map.csv` writes it.
    pub fn column_with_units(self) -> &'static str {
        match self {
            Predictor::Detections => "detections",
            Predictor::SpannedAngle => "spanned_angle_deg",
            Predictor::TrackLength => "track_length_m",
            Predictor::DetectionArea => "detection_area_m2",
            Predictor::PossibleSpannedAngle => "possible_spanned_angle_deg",
            Predictor::ConcentrationRatio => "concentration_ratio",
            Predictor::CrXDetections => "cr_x_detections",
        }
    }

    /// By name (with or without units).
    pub fn parse(name: &str) -> Option<Predictor> {
        let name = name.trim();
        Predictor::ALL
            .into_iter()
            .find(|p| p.name() == name || p.column_with_units() == name)
    }

    /// Its value in a core row.
    pub fn value(self, row: &LandmarkPredictors) -> f64 {
        match self {
            Predictor::Detections => row.detections as f64,
            Predictor::SpannedAngle => row.spanned_angle_deg,
            Predictor::TrackLength => row.track_length_m,
            Predictor::DetectionArea => row.detection_area_m2,
            Predictor::PossibleSpannedAngle => row.possible_spanned_angle_deg,
            Predictor::ConcentrationRatio => row.concentration_ratio,
            Predictor::CrXDetections => row.cr_x_detections,
        }
    }
}
