//! Every CSV table map_scorer writes or reads, as serde row types over the `csv` crate.
//!
//! Other tools read these files (pandas, spreadsheets, the Python tests) and tests compare
//! some byte for byte, so each table's header and text are fixed here, in one place: the
//! scored map, prior maps (replay's pruned map is one), eval.csv, the simulator's ground
//! truth, and the model tables `model fit --csv` reads. The `csv` crate quotes what needs
//! quoting (a bag name with a comma) and reads it back, which splitting lines on commas could
//! not. Floats are written with Rust's `Display` (shortest round-trip text, `NaN`, `inf`), as
//! before, rather than the `csv` crate's own float format (which writes `1.0` for `1`), and
//! eval.csv's sigma and RMSE with six decimals.
//!
//! Readers take a header row (columns in any order, unknown ones ignored), trim whitespace
//! around cells, skip blank lines, and name the 1-based line of every problem.

use crate::model::Predictor;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize, Serializer};
use std::fmt::Display;

/// Serializes a value as its `Display` text (f64: `1`, `0.1`, `NaN`, `inf`).
pub fn display<T: Display, S: Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(value)
}

/// Serializes an f64 with six decimals (`{:.6}`).
pub fn six_decimals<S: Serializer>(value: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{value:.6}"))
}

/// The text of a table: `header`, then one line per row, `\n`-terminated, fields quoted
/// only where needed (RFC 4180, quotes doubled).
pub fn write_csv<R: Serialize>(header: &str, rows: impl IntoIterator<Item = R>) -> String {
    // The header is written as given, so an empty table still has one; serde's own header
    // would appear only with the first row.
    let mut out = Vec::with_capacity(header.len() + 1);
    out.extend_from_slice(header.as_bytes());
    out.push(b'\n');
    let mut writer = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(out);
    for row in rows {
        // The row types below are flat structs of numbers, strings and bools, which the
        // csv serializer always accepts; the writer is a Vec, which never fails.
        writer
            .serialize(row)
            .expect("a flat row serializes into memory");
    }
    let bytes = writer.into_inner().expect("flushing into memory");
    String::from_utf8(bytes).expect("CSV of UTF-8 fields is UTF-8")
}

/// A problem in a table: its 1-based line and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct LineError {
    /// 1-based line in the file.
    pub line: usize,
    /// What is wrong there.
    pub message: String,
}

/// A table being read: its header and the rows after it.
pub struct CsvReader<'a> {
    text: &'a str,
    headers: csv::StringRecord,
    reader: csv::Reader<&'a [u8]>,
}

/// 1-based line numbers of byte offsets into a text, asked for in increasing order.
///
/// csv-core's own line count misses the blank lines it skips, so lines are counted here
/// from the record's byte offset.
struct Lines<'a> {
    text: &'a [u8],
    offset: usize,
    line: usize,
}

impl Lines<'_> {
    fn at(&mut self, position: Option<&csv::Position>) -> usize {
        let Some(p) = position else {
            return self.line;
        };
        let mut end = (p.byte() as usize).clamp(self.offset, self.text.len());
        // The offset may sit before blank lines csv-core skipped: a record starts at its
        // first field, never at a line end.
        while end < self.text.len() && matches!(self.text[end], b'\n' | b'\r') {
            end += 1;
        }
        let newlines = self.text[self.offset..end].iter().filter(|b| **b == b'\n');
        self.line += newlines.count();
        self.offset = end;
        self.line
    }
}

impl<'a> CsvReader<'a> {
    /// Reads the header row of `text`, each name trimmed and passed through `name` (e.g.
    /// to lower-case it); None for a file with no header (empty or blank).
    pub fn new(text: &'a str, name: impl Fn(&str) -> String) -> Option<CsvReader<'a>> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let mut record = csv::StringRecord::new();
        loop {
            match reader.read_record(&mut record) {
                Ok(true) if is_blank(&record) => continue,
                Ok(true) => break,
                // Reading from a &str: the only failures are at its end.
                _ => return None,
            }
        }
        let headers = record
            .iter()
            .map(|h| name(h.trim_start_matches('\u{feff}')));
        Some(CsvReader {
            text,
            headers: headers.collect(),
            reader,
        })
    }

    /// The header's column names, as `name` made them.
    pub fn headers(&self) -> impl Iterator<Item = &str> {
        self.headers.iter()
    }

    /// The header row, comma-joined, for messages.
    pub fn header_text(&self) -> String {
        self.headers.iter().collect::<Vec<_>>().join(",")
    }

    /// The rows, each with its line, deserialized by column name; blank rows are skipped.
    pub fn rows<T: DeserializeOwned>(
        self,
    ) -> impl Iterator<Item = Result<(usize, T), LineError>> + 'a {
        let CsvReader {
            text,
            headers,
            reader,
        } = self;
        let mut lines = Lines {
            text: text.as_bytes(),
            offset: 0,
            line: 1,
        };
        reader.into_records().filter_map(move |record| {
            let record = match record {
                Ok(r) if is_blank(&r) => return None,
                Ok(r) => r,
                Err(e) => {
                    return Some(Err(LineError {
                        line: lines.at(e.position()),
                        message: e.to_string(),
                    }));
                }
            };
            let line = lines.at(record.position());
            Some(
                record
                    .deserialize(Some(&headers))
                    .map(|row| (line, row))
                    .map_err(|e| LineError {
                        line,
                        message: deserialize_message(&e, &headers),
                    }),
            )
        })
    }
}

fn is_blank(record: &csv::StringRecord) -> bool {
    record.iter().all(str::is_empty)
}

/// "column: what serde said", without the csv crate's position prefix (we give the line).
fn deserialize_message(e: &csv::Error, headers: &csv::StringRecord) -> String {
    match e.kind() {
        csv::ErrorKind::Deserialize { err, .. } => {
            let column = err
                .field()
                .and_then(|f| headers.get(f as usize))
                .map(|c| format!("{c}: "))
                .unwrap_or_default();
            format!("{column}{}", err.kind())
        }
        _ => e.to_string(),
    }
}

/// The columns of `scored_map.csv`.
pub const SCORED_MAP_COLUMNS: &str = "id,x,y,class,detections,spanned_angle_deg,track_length_m,detection_area_m2,\
possible_spanned_angle_deg,concentration_ratio,cr_x_detections,distance_observed_m,sessions_observed,sessions_exposed,\
empirical_probability,score,kept,decision,persistence_probability,sessions_since_observed";

/// One row of `scored_map.csv`: a landmark's predictors, label, score and decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(missing_docs)] // the columns, documented on core::LandmarkPredictors
pub struct ScoredMapRow<'a> {
    pub id: u64,
    #[serde(serialize_with = "display")]
    pub x: f64,
    #[serde(serialize_with = "display")]
    pub y: f64,
    pub class: &'a str,
    pub detections: u64,
    #[serde(serialize_with = "display")]
    pub spanned_angle_deg: f64,
    #[serde(serialize_with = "display")]
    pub track_length_m: f64,
    #[serde(serialize_with = "display")]
    pub detection_area_m2: f64,
    #[serde(serialize_with = "display")]
    pub possible_spanned_angle_deg: f64,
    #[serde(serialize_with = "display")]
    pub concentration_ratio: f64,
    #[serde(serialize_with = "display")]
    pub cr_x_detections: f64,
    #[serde(serialize_with = "display")]
    pub distance_observed_m: f64,
    pub sessions_observed: u32,
    pub sessions_exposed: u32,
    #[serde(serialize_with = "display")]
    pub empirical_probability: f64,
    #[serde(serialize_with = "display")]
    pub score: f64,
    pub kept: bool,
    /// The decision's name (`kept_score`, `dropped_vanished`, ...).
    pub decision: &'a str,
    #[serde(serialize_with = "display")]
    pub persistence_probability: f64,
    pub sessions_since_observed: u32,
}

/// The columns of `candidate_map.csv`: scored_map.csv's, then the candidate's detection rate
/// (frames that detected it over frames that had it in a footprint) and the standing
/// landmark that shadows it (empty when none).
pub const CANDIDATE_MAP_COLUMNS: &str = "id,x,y,class,detections,spanned_angle_deg,track_length_m,detection_area_m2,\
possible_spanned_angle_deg,concentration_ratio,cr_x_detections,distance_observed_m,sessions_observed,sessions_exposed,\
empirical_probability,score,kept,decision,persistence_probability,sessions_since_observed,detection_rate,shadowed_by";

/// What `candidate_map.csv` has beyond scored_map.csv's columns; a row is written as the
/// pair ([`ScoredMapRow`], this), which the csv writer flattens (it writes no header of its
/// own: see [`write_csv`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(missing_docs)] // the columns of CANDIDATE_MAP_COLUMNS after scored_map.csv's
pub struct CandidateColumns {
    #[serde(serialize_with = "display")]
    pub detection_rate: f64,
    pub shadowed_by: Option<u64>,
}

/// The columns of a prior-map CSV as we write it.
pub const PRIOR_MAP_COLUMNS: &str = "id,x,y,z,class";

/// One landmark of a prior-map CSV, as written.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PriorMapRow<'a> {
    /// Landmark id.
    pub id: u64,
    /// Position, metres.
    #[serde(serialize_with = "display")]
    pub x: f64,
    /// Position, metres.
    #[serde(serialize_with = "display")]
    pub y: f64,
    /// Height, metres.
    #[serde(serialize_with = "display")]
    pub z: f64,
    /// `pole`, `corner` or `unknown`.
    pub class: &'a str,
}

/// One row of a prior-map CSV, as read: the cells by (lower-cased) column name, parsed by
/// `mapfile`, which reports every bad cell of a row with its own message (typed fields
/// would stop at a row's first bad cell with serde's generic one).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default)]
#[allow(missing_docs)] // the columns
pub struct PriorMapRecord {
    pub id: String,
    pub x: String,
    pub y: String,
    pub z: String,
    pub class: String,
}

/// The columns of eval.csv.
pub const EVAL_COLUMNS: &str = "scorer,drop_rate,bag,sigma_max_m,rmse_m,failed,\
                                wrong_association_rate,missed_association_rate,max_error_m";

/// One row of eval.csv: a scorer's drop rate on one held-out drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    /// `score`, `baseline` or `random`.
    pub scorer: String,
    /// The fraction of the map dropped.
    #[serde(serialize_with = "display")]
    pub drop_rate: f64,
    /// The held-out bag's name (quoted when it holds a comma or a quote).
    pub bag: String,
    /// sigma_max, metres, six decimals.
    #[serde(serialize_with = "six_decimals")]
    pub sigma_max_m: f64,
    /// RMSE, metres, six decimals.
    #[serde(serialize_with = "six_decimals")]
    pub rmse_m: f64,
    /// 0/1, for random the fraction of seeds that failed.
    #[serde(serialize_with = "display")]
    pub failed: f64,
    /// Accepted associations whose landmark is not the detection's true source, as a
    /// fraction of the accepted ones with ground truth; NaN without ground truth or with the
    /// localiser's matches. Absent in older files: NaN.
    #[serde(serialize_with = "six_decimals", default = "not_a_number")]
    pub wrong_association_rate: f64,
    /// Detections whose true source is a kept landmark and that were not associated, as a
    /// fraction of those detections; NaN as above.
    #[serde(serialize_with = "six_decimals", default = "not_a_number")]
    pub missed_association_rate: f64,
    /// The largest position error, metres (NaN without ground truth). Absent in older
    /// files: NaN.
    #[serde(serialize_with = "six_decimals", default = "not_a_number")]
    pub max_error_m: f64,
}

/// serde's default for the columns eval.csv gained later.
fn not_a_number() -> f64 {
    f64::NAN
}

/// Reads eval.csv.
pub fn read_eval_csv(text: &str) -> Result<Vec<EvalRow>, LineError> {
    let reader = CsvReader::new(text, str::to_string).ok_or(LineError {
        line: 1,
        message: format!("empty file: expected the header {EVAL_COLUMNS}"),
    })?;
    reader.rows().map(|r| r.map(|(_, row)| row)).collect()
}

/// The columns of the simulator's ground_truth.csv.
pub const GROUND_TRUTH_COLUMNS: &str = "id,kind,removed_week";

/// One prior-map landmark's truth.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroundTruthRow {
    /// Landmark id.
    pub id: u64,
    /// `static`, `transient` or `removed`.
    pub kind: String,
    /// The week it vanished, -1 for never.
    pub removed_week: i64,
}

/// Reads ground_truth.csv.
pub fn read_ground_truth_csv(text: &str) -> Result<Vec<GroundTruthRow>, LineError> {
    let reader = CsvReader::new(text, str::to_string).ok_or(LineError {
        line: 1,
        message: format!("empty file: expected the header {GROUND_TRUTH_COLUMNS}"),
    })?;
    reader.rows().map(|r| r.map(|(_, row)| row)).collect()
}

/// One row of a model table (`model fit --csv`), as read: each predictor by its name or by
/// its column with units (so replay's scored_map.csv reads as it is), the label (or
/// `empirical_probability`), the id. Cells stay text: only the predictors asked for are
/// parsed, so another column may hold anything.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default)]
#[allow(missing_docs)] // the columns
pub struct ModelTableRecord {
    pub id: Option<String>,
    #[serde(alias = "empirical_probability")]
    pub label: Option<String>,
    pub detections: Option<String>,
    #[serde(alias = "spanned_angle_deg")]
    pub spanned_angle: Option<String>,
    #[serde(alias = "track_length_m")]
    pub track_length: Option<String>,
    #[serde(alias = "detection_area_m2")]
    pub detection_area: Option<String>,
    #[serde(alias = "possible_spanned_angle_deg")]
    pub possible_spanned_angle: Option<String>,
    pub concentration_ratio: Option<String>,
    pub cr_x_detections: Option<String>,
}

impl ModelTableRecord {
    /// The cell of predictor `p` ("" when the row is short).
    pub fn predictor(&self, p: Predictor) -> &str {
        let cell = match p {
            Predictor::Detections => &self.detections,
            Predictor::SpannedAngle => &self.spanned_angle,
            Predictor::TrackLength => &self.track_length,
            Predictor::DetectionArea => &self.detection_area,
            Predictor::PossibleSpannedAngle => &self.possible_spanned_angle,
            Predictor::ConcentrationRatio => &self.concentration_ratio,
            Predictor::CrXDetections => &self.cr_x_detections,
        };
        cell.as_deref().unwrap_or("")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header serde derives from a row type's fields.
    fn derived_header<R: Serialize>(row: R) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        text.lines().next().unwrap().to_string()
    }

    fn eval_row(bag: &str) -> EvalRow {
        EvalRow {
            scorer: "random".into(),
            drop_rate: 0.35,
            bag: bag.into(),
            sigma_max_m: 0.123_456_789,
            rmse_m: f64::INFINITY,
            failed: 0.5,
            wrong_association_rate: 0.0125,
            missed_association_rate: f64::NAN,
            max_error_m: 1.5,
        }
    }

    #[test]
    fn the_constant_headers_are_the_row_types_fields() {
        let scored = ScoredMapRow {
            id: 1,
            x: 0.0,
            y: 0.0,
            class: "pole",
            detections: 0,
            spanned_angle_deg: 0.0,
            track_length_m: 0.0,
            detection_area_m2: 0.0,
            possible_spanned_angle_deg: 0.0,
            concentration_ratio: 0.0,
            cr_x_detections: 0.0,
            distance_observed_m: 0.0,
            sessions_observed: 0,
            sessions_exposed: 0,
            empirical_probability: 0.0,
            score: 0.0,
            kept: true,
            decision: "kept_score",
            persistence_probability: f64::NAN,
            sessions_since_observed: 0,
        };
        assert_eq!(derived_header(&scored), SCORED_MAP_COLUMNS);
        let prior = PriorMapRow {
            id: 1,
            x: 0.0,
            y: 0.0,
            z: 0.0,
            class: "pole",
        };
        assert_eq!(derived_header(&prior), PRIOR_MAP_COLUMNS);
        assert_eq!(derived_header(eval_row("b")), EVAL_COLUMNS);
        let truth = GroundTruthRow {
            id: 1,
            kind: "static".into(),
            removed_week: -1,
        };
        assert_eq!(derived_header(&truth), GROUND_TRUTH_COLUMNS);
    }

    #[test]
    fn floats_are_written_as_display_and_six_decimals() {
        let text = write_csv(EVAL_COLUMNS, [eval_row("week_24"), eval_row("x")]);
        assert_eq!(
            text,
            "scorer,drop_rate,bag,sigma_max_m,rmse_m,failed,wrong_association_rate,\
             missed_association_rate,max_error_m\n\
             random,0.35,week_24,0.123457,inf,0.5,0.012500,NaN,1.500000\n\
             random,0.35,x,0.123457,inf,0.5,0.012500,NaN,1.500000\n"
        );
        let row = PriorMapRow {
            id: 7,
            x: 1.0,
            y: -0.1,
            z: 1e-7,
            class: "corner",
        };
        assert_eq!(
            write_csv(PRIOR_MAP_COLUMNS, [row]),
            "id,x,y,z,class\n7,1,-0.1,0.0000001,corner\n"
        );
        assert_eq!(
            write_csv::<PriorMapRow>(PRIOR_MAP_COLUMNS, []),
            "id,x,y,z,class\n"
        );
    }

    #[test]
    fn a_quoted_bag_name_round_trips_through_eval_csv() {
        let names = ["drive, north", "say \"hi\"", "two\nlines", "plain", ""];
        let rows: Vec<EvalRow> = names.iter().map(|n| eval_row(n)).collect();
        let text = write_csv(EVAL_COLUMNS, &rows);
        assert!(text.contains(",\"drive, north\",") && text.contains(",\"say \"\"hi\"\"\","));
        let back = read_eval_csv(&text).unwrap();
        let bags: Vec<&str> = back.iter().map(|r| r.bag.as_str()).collect();
        assert_eq!(bags, names);
        assert_eq!(back[0].sigma_max_m, 0.123457);
        assert_eq!(back[0].rmse_m, f64::INFINITY);
        assert_eq!(back[0].failed, 0.5);
        assert_eq!(back[0].wrong_association_rate, 0.0125);
        assert!(back[0].missed_association_rate.is_nan());
        assert_eq!(back[0].max_error_m, 1.5);
    }

    #[test]
    fn ground_truth_round_trips() {
        let rows = vec![
            GroundTruthRow {
                id: 1000,
                kind: "static".into(),
                removed_week: -1,
            },
            GroundTruthRow {
                id: 1001,
                kind: "removed".into(),
                removed_week: 12,
            },
        ];
        let text = write_csv(GROUND_TRUTH_COLUMNS, &rows);
        assert_eq!(
            text,
            "id,kind,removed_week\n1000,static,-1\n1001,removed,12\n"
        );
        assert_eq!(read_ground_truth_csv(&text).unwrap(), rows);
    }

    #[test]
    fn readers_skip_blank_lines_and_name_the_line_of_a_bad_row() {
        let text = "\u{feff}scorer , drop_rate,bag,sigma_max_m,rmse_m,failed\n\n\
                    score, 0 ,a,0.1,0.2,0\n   \nscore,0.5,b,zero,0.2,0\n";
        let err = read_eval_csv(text).unwrap_err();
        assert_eq!(err.line, 5, "{err}");
        assert!(
            err.to_string().starts_with("line 5: sigma_max_m: "),
            "{err}"
        );
        let good = read_eval_csv(&text.replace("zero", "0.3")).unwrap();
        assert_eq!(good.len(), 2);
        assert_eq!(good[0].drop_rate, 0.0);
        // A file from before the association columns reads them as NaN.
        assert!(good[0].wrong_association_rate.is_nan() && good[0].max_error_m.is_nan());
        assert!(read_eval_csv("").is_err() && read_eval_csv("\n \n").is_err());
        // Lines are counted in the file, blank lines and line breaks inside quotes included.
        let text = "scorer,drop_rate,bag,sigma_max_m,rmse_m,failed\r\nscore,0,a,0,0,0\r\n\r\n\r\n\
                    score,0,\"two\r\nlines\",0,0,0\r\n\nscore,0,c,0,0,no\r\n";
        let err = read_eval_csv(text).unwrap_err();
        assert_eq!(err.line, 8, "{err}");
        assert!(err.message.starts_with("failed: "), "{err}");
    }
}
