//! Prior maps from files: CSV `id,x,y,z,class`, one landmark a row.
//!
//! The header row is required and names the columns (in any order; extra columns are
//! ignored, so replay's `pruned_map.csv` and hand-made files both read). `class` is
//! `pole`/`corner`/`unknown` or `0`-`2`; `z` may be empty (0). Cells may be quoted and are
//! trimmed (the `csv` crate through [`crate::tables`]). Every bad row is reported with its
//! line number, and nothing is half-read: a file with a bad row is an error as a whole.

use crate::core::{LandmarkClass, PriorLandmark};
use crate::tables::{write_csv, CsvReader, PriorMapRecord, PriorMapRow, PRIOR_MAP_COLUMNS};
use std::collections::HashSet;

/// A CSV prior map that cannot be used, with the 1-based line of each problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", .problems.iter().map(|(line, m)| format!("line {line}: {m}")).collect::<Vec<_>>().join("; "))]
pub struct MapFileError {
    /// (line, message) for each problem found, at most 20.
    pub problems: Vec<(usize, String)>,
}

/// Parses a prior-map CSV.
pub fn parse_prior_map_csv(text: &str) -> Result<Vec<PriorLandmark>, MapFileError> {
    let Some(reader) = CsvReader::new(text, str::to_ascii_lowercase) else {
        return Err(MapFileError {
            problems: vec![(1, "empty file: expected the header id,x,y,z,class".into())],
        });
    };
    let has = |name: &str| reader.headers().any(|c| c == name);
    if !(has("id") && has("x") && has("y")) {
        return Err(MapFileError {
            problems: vec![(
                1,
                format!(
                    "header '{}' must name the columns id, x, y (and z, class)",
                    reader.header_text()
                ),
            )],
        });
    }
    let mut problems = Vec::new();
    let mut landmarks = Vec::new();
    let mut seen = HashSet::new();
    for row in reader.rows::<PriorMapRecord>() {
        let (line_no, row) = match row {
            Ok(row) => row,
            Err(e) => {
                problems.push((e.line, e.message));
                continue;
            }
        };
        if let Some(landmark) = landmark(line_no, &row, &mut problems) {
            if seen.insert(landmark.id) {
                landmarks.push(landmark);
            } else {
                problems.push((line_no, format!("id {} appears twice", landmark.id)));
            }
        }
        if problems.len() >= 20 {
            break;
        }
    }
    if problems.is_empty() {
        Ok(landmarks)
    } else {
        Err(MapFileError { problems })
    }
}

/// The landmark of one row, or None with every bad cell added to `problems`.
fn landmark(
    line_no: usize,
    row: &PriorMapRecord,
    problems: &mut Vec<(usize, String)>,
) -> Option<PriorLandmark> {
    let id = match row.id.parse::<u64>() {
        Ok(id) => Some(id),
        Err(_) => {
            problems.push((
                line_no,
                format!("id '{}' is not an unsigned integer", row.id),
            ));
            None
        }
    };
    let mut number = |cell: &str, name: &str| match cell.parse::<f64>() {
        Ok(v) if v.is_finite() => Some(v),
        _ => {
            problems.push((line_no, format!("{name} '{cell}' is not a finite number")));
            None
        }
    };
    let x = number(&row.x, "x");
    let y = number(&row.y, "y");
    // z and class may be absent or empty.
    let z = match row.z.as_str() {
        "" => Some(0.0),
        cell => number(cell, "z"),
    };
    let class = match row.class.as_str() {
        "" => Some(LandmarkClass::Unknown),
        cell => LandmarkClass::parse(cell).or_else(|| {
            problems.push((
                line_no,
                format!("class '{cell}' is not pole, corner, unknown or 0-2"),
            ));
            None
        }),
    };
    Some(PriorLandmark {
        id: id?,
        class: class?,
        position: [x?, y?, z?],
    })
}

/// Writes landmarks as the CSV [`parse_prior_map_csv`] reads.
pub fn write_prior_map_csv(landmarks: &[PriorLandmark]) -> String {
    let rows = landmarks.iter().map(|l| PriorMapRow {
        id: l.id,
        x: l.position[0],
        y: l.position[1],
        z: l.position[2],
        class: l.class.name(),
    });
    write_csv(PRIOR_MAP_COLUMNS, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_names_numbers_and_any_column_order() {
        let text = "class,id,x,y,z\npole,3,1.5,-2,0.25\n2,4,0,0,\n\nunknown,5,1e3,2,1\n";
        let map = parse_prior_map_csv(text).unwrap();
        assert_eq!(map.len(), 3);
        assert_eq!(map[0].id, 3);
        assert_eq!(map[0].class, LandmarkClass::Pole);
        assert_eq!(map[0].position, [1.5, -2.0, 0.25]);
        assert_eq!(map[1].class, LandmarkClass::Corner);
        assert_eq!(map[2].position[0], 1000.0);
        assert_eq!(
            parse_prior_map_csv(&write_prior_map_csv(&map)).unwrap(),
            map
        );
    }

    #[test]
    fn quoted_cells_and_spaces_read() {
        // A spreadsheet's export: quoted cells, a quoted column name with a comma, spaces,
        // upper-case names, Windows line ends.
        // (A quote opens a quoted cell only as its first character, as RFC 4180 has it.)
        let text =
            "ID,\"x\", Y ,\"note, free text\",Class\r\n\"7\", 1.5 ,\"-2\",\"a, b\",\"pole \"\r\n";
        let map = parse_prior_map_csv(text).unwrap();
        assert_eq!(map.len(), 1);
        assert_eq!(map[0].id, 7);
        assert_eq!(map[0].position, [1.5, -2.0, 0.0]);
        assert_eq!(map[0].class, LandmarkClass::Pole);
        // A quoted cell that is still not a number names its line.
        let err = parse_prior_map_csv("id,x,y\n1,0,0\n\n2,\"1,5\",0\n").unwrap_err();
        assert_eq!(
            err.problems,
            vec![(4, "x '1,5' is not a finite number".to_string())]
        );
    }

    #[test]
    fn bad_rows_are_reported_by_line() {
        let text = "id,x,y,z,class\n1,0,0,0,pole\n-2,0,0,0,pole\n3,nan,0,0,pole\n4,0,0,0,tree\n1,5,5,0,pole\n";
        let err = parse_prior_map_csv(text).unwrap_err();
        let lines: Vec<usize> = err.problems.iter().map(|(l, _)| *l).collect();
        assert_eq!(lines, vec![3, 4, 5, 6]);
        let message = err.to_string();
        assert!(message.contains("line 3: id '-2'"), "{message}");
        assert!(message.contains("line 5: class 'tree'"), "{message}");
        assert!(message.contains("line 6: id 1 appears twice"), "{message}");
        assert!(parse_prior_map_csv("").is_err());
        assert!(parse_prior_map_csv("a,b,c\n1,2,3\n")
            .unwrap_err()
            .to_string()
            .contains("header"));
    }
}
