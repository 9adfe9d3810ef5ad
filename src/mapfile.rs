//! Prior maps from files: CSV `id,x,y,z,class`, one landmark a row.
//!
//! The header row is required and names the columns (in any order; extra columns are
//! ignored, so replay's `pruned_map.csv` and hand-made files both read). `class` is
//! `pole`/`corner`/`unknown` or `0`-`2`; `z` may be empty (0). Every bad row is reported with
//! its line number, and nothing is half-read: a file with a bad row is an error as a whole.

use crate::core::{LandmarkClass, PriorLandmark};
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
    let mut problems = Vec::new();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(MapFileError {
            problems: vec![(1, "empty file: expected the header id,x,y,z,class".into())],
        });
    };
    let columns: Vec<String> = header
        .split(',')
        .map(|c| c.trim().trim_start_matches('\u{feff}').to_ascii_lowercase())
        .collect();
    let find = |name: &str| columns.iter().position(|c| c == name);
    let (Some(id_col), Some(x_col), Some(y_col)) = (find("id"), find("x"), find("y")) else {
        return Err(MapFileError {
            problems: vec![(
                1,
                format!("header '{header}' must name the columns id, x, y (and z, class)"),
            )],
        });
    };
    let (z_col, class_col) = (find("z"), find("class"));
    let mut landmarks = Vec::new();
    let mut seen = HashSet::new();
    for (index, line) in lines {
        let line_no = index + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let cell = |col: usize| cells.get(col).copied().unwrap_or("");
        let number = |col: usize, name: &str, problems: &mut Vec<(usize, String)>| match cell(col)
            .parse::<f64>(
        ) {
            Ok(v) if v.is_finite() => Some(v),
            _ => {
                problems.push((
                    line_no,
                    format!("{name} '{}' is not a finite number", cell(col)),
                ));
                None
            }
        };
        let id = match cell(id_col).parse::<u64>() {
            Ok(id) => Some(id),
            Err(_) => {
                problems.push((
                    line_no,
                    format!("id '{}' is not an unsigned integer", cell(id_col)),
                ));
                None
            }
        };
        let x = number(x_col, "x", &mut problems);
        let y = number(y_col, "y", &mut problems);
        let z = match z_col {
            Some(col) if !cell(col).is_empty() => number(col, "z", &mut problems),
            _ => Some(0.0),
        };
        let class = match class_col {
            Some(col) if !cell(col).is_empty() => match LandmarkClass::parse(cell(col)) {
                Some(c) => Some(c),
                None => {
                    problems.push((
                        line_no,
                        format!("class '{}' is not pole, corner, unknown or 0-2", cell(col)),
                    ));
                    None
                }
            },
            _ => Some(LandmarkClass::Unknown),
        };
        if let Some(id) = id {
            if !seen.insert(id) {
                problems.push((line_no, format!("id {id} appears twice")));
                continue;
            }
        }
        if let (Some(id), Some(x), Some(y), Some(z), Some(class)) = (id, x, y, z, class) {
            landmarks.push(PriorLandmark {
                id,
                class,
                position: [x, y, z],
            });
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

/// Writes landmarks as the CSV [`parse_prior_map_csv`] reads.
pub fn write_prior_map_csv(landmarks: &[PriorLandmark]) -> String {
    let mut out = String::from("id,x,y,z,class\n");
    for l in landmarks {
        out.push_str(&format!(
            "{},{},{},{},{}\n",
            l.id,
            l.position[0],
            l.position[1],
            l.position[2],
            l.class.name()
        ));
    }
    out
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
