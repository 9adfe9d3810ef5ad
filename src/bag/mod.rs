//! rosbag2 bags in MCAP: finding a bag's files, reading them robustly, writing bags that
//! `ros2 bag`, Foxglove and `rosbags` open. Conventions: rosbag2_storage_mcap's.

pub mod metadata;
pub mod reader;
pub mod writer;

use metadata::MetadataFile;

use std::path::{Path, PathBuf};

/// A bag to read: its name (the session source) and its files in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagInput {
    /// The bag's name: the directory's (or bare file's) name, stable when the bag is moved.
    pub name: String,
    /// The MCAP files, in recording order.
    pub files: Vec<PathBuf>,
    /// When recording started, from metadata.yaml, if known (nanoseconds).
    pub starting_time: Option<u64>,
    /// What the caller should know (e.g. a directory without metadata.yaml).
    pub warnings: Vec<String>,
}

/// A path that is not a readable bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// Nothing there.
    #[error("{0}: no such file or directory")]
    Missing(PathBuf),
    /// A directory holding neither metadata.yaml nor .mcap files, or a file that is not .mcap.
    #[error("{path} is not a rosbag2 bag: {reason}")]
    NotABag {
        /// The path.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// metadata.yaml cannot be read.
    #[error("{path}: {reason}")]
    Metadata {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// Finds the files of the bag at `path`: a rosbag2 directory (metadata.yaml naming one or
/// several split .mcap files), a directory of .mcap files without metadata.yaml (a recorder
/// that died before writing it), or a bare .mcap file.
pub fn open_bag(path: &Path) -> Result<BagInput, BagError> {
    if !path.exists() {
        return Err(BagError::Missing(path.to_path_buf()));
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    if path.is_file() {
        if path.extension().is_some_and(|e| e == "mcap") {
            return Ok(BagInput {
                name,
                files: vec![path.to_path_buf()],
                starting_time: None,
                warnings: Vec::new(),
            });
        }
        return Err(BagError::NotABag {
            path: path.to_path_buf(),
            reason: "a file that is not .mcap (only the MCAP storage is supported)".into(),
        });
    }
    let metadata = path.join("metadata.yaml");
    if metadata.exists() {
        let bad = |reason: String| BagError::Metadata {
            path: metadata.clone(),
            reason,
        };
        let text = std::fs::read_to_string(&metadata).map_err(|e| bad(e.to_string()))?;
        let info = MetadataFile::parse(&text)
            .map_err(bad)?
            .rosbag2_bagfile_information;
        if info.storage_identifier != "mcap" {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
                reason: format!(
                    "storage '{}' is not supported (only mcap; convert with `ros2 bag convert`)",
                    info.storage_identifier
                ),
            });
        }
        if info.relative_file_paths.is_empty() {
            return Err(bad("relative_file_paths is missing or empty".into()));
        }
        let files: Vec<PathBuf> = info
            .relative_file_paths
            .iter()
            .map(|f| path.join(f))
            .collect();
        let starting_time = info.starting_time.map(|t| t.nanoseconds_since_epoch);
        let mut warnings = Vec::new();
        let present: Vec<PathBuf> = files
            .into_iter()
            .filter(|f| {
                let ok = f.exists();
                if !ok {
                    warnings.push(format!(
                        "{} names {} but it is missing",
                        metadata.display(),
                        f.display()
                    ));
                }
                ok
            })
            .collect();
        if present.is_empty() {
            return Err(BagError::NotABag {
                path: path.to_path_buf(),
                reason: "none of the files metadata.yaml names exists".into(),
            });
        }
        return Ok(BagInput {
            name,
            files: present,
            starting_time,
            warnings,
        });
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| BagError::NotABag {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    if files.is_empty() {
        return Err(BagError::NotABag {
            path: path.to_path_buf(),
            reason: "a directory with neither metadata.yaml nor .mcap files".into(),
        });
    }
    // name_0.mcap, name_1.mcap, ..., name_10.mcap: by the number, not the text.
    files.sort_by_key(|f| {
        let stem = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let number = stem
            .rsplit('_')
            .next()
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or(u64::MAX);
        (number, stem)
    });
    Ok(BagInput {
        name,
        warnings: vec![format!(
            "{} has no metadata.yaml: reading its {} .mcap file(s) in name order",
            path.display(),
            files.len()
        )],
        files,
        starting_time: None,
    })
}
