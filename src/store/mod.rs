//! The state directory: the prior map, every completed session, the latest model.
//!
//! Files, not a database: each completed session is one file written to a temporary name,
//! flushed to disk, renamed into place and the directory flushed (the POSIX
//! write-then-rename idiom), so a reader sees a session whole or not at all, and a `kill -9`
//! at any instant leaves either the old state or the new one. Nothing is ever rewritten in
//! place: the totals are re-derived from the sessions on open (merging is exact, see
//! `core::accumulator`). Why not SQLite: the store is append-mostly with one writer, its
//! records are read whole, and plain files keep the state copyable between machines.
//! Sessions are binary records ([`record`]: a tenth of their
//! JSON, exact to the bit, checksummed); `map_scorer state inspect --json` prints them.
//!
//! Layout (format version 6, the one this build reads and writes: [`format`]):
//!
//! ```text
//! DIR/state.json              {"format": "map_scorer-state", "version": 6,
//!                              "parameters": {"bearing_bin_deg": 1.0, ...}}
//! DIR/landmarks.json          every landmark ever in a prior map (core::LandmarkInfo)
//! DIR/sessions/<hash>.rec     one core::SessionRecord per completed session (binary)
//! DIR/model.json              the latest model and scores (written by the model stage)
//! DIR/selection.json          the selection in force: prune mode and pins (absent: auto)
//! DIR/in_progress.json        the session running now, if any (see below)
//! DIR/snapshot.bin            the merged state of the sessions it names (a cache, below)
//! ```
//!
//! The snapshot ([`snapshot`]) holds what restoring the core derives from the sessions it
//! names (totals, trail cells, exposure and evidence histories, by landmark index), so that
//! an open decodes and merges only the sessions stored since: a year of daily sessions over
//! a 100k-landmark map opens in ~1.3 s instead of ~50 s. It is a cache, never the truth: it
//! names each session file it covers by id, length and CRC (a record's from its header),
//! and the parameters and landmark ids it was merged with; [`StateStore::load_for_restore`]
//! uses it only while all of that holds, and otherwise ignores it, says so, and the core is
//! rebuilt from the sessions. When it is written: whenever 4 or more sessions are uncovered
//! (`pipeline::SNAPSHOT_AFTER_SESSIONS`), by a writable open (`pipeline::restore_stored`,
//! also when it found none that held) and by the pipeline at a session end, in a state of
//! at least `pipeline::SNAPSHOT_MIN_LANDMARK_SESSIONS` landmark-sessions (a smaller one
//! opens fast without, and a snapshot would only add to its size). Merging up to 3 costs an
//! open less (~0.15 s each at 100k landmarks, decoded and merged) than a rewrite (~1.5 s,
//! 180 MB) and keeps it under 2 s; a node saving daily sessions rewrites it every fourth
//! day. `save_session` itself stays one record (~60 to 80 ms at 100k): the store holds no
//! merged core. Never by a read-only open.
//! Written like every file here (temporary name, flushed, renamed, directory flushed), so a
//! kill leaves the old snapshot or the new one, and either only speeds the next open.
//!
//! `parameters` are the values that shaped the sessions ([`RecordedParams`]): a writable
//! open with other values in force is refused, naming each parameter and both values. A
//! state of another format version is refused ([`StoreError::Older`], [`StoreError::Newer`]).
//! A new state's `state.json` is written before anything else, so a creation killed before
//! it landed leaves a directory that opens as new.
//!
//! Why hand-made codecs ([`record`], [`snapshot`]) and not serde with a binary format:
//! measured (`cargo bench --bench state_codec`) against postcard + zstd, the records of a
//! 100k-landmark year (30 days, 599k landmark-sessions) take 118.9 B a landmark-session
//! with [`record`], 207.7 with postcard + zstd 3 (1.75x) and 194.8 with zstd 19 (1.64x);
//! the bench workload's state (20 drives, 40k landmark-sessions) 145.0 against 366.7
//! (2.53x) and 298.0 (2.06x); bincode 2 + zstd 3 measured as postcard's, within 3%.
//! serde decodes 3-4x faster (0.22-0.32x of [`record`]'s decode time), but the state's
//! size is what a year of a fleet's drives costs, and 1.25x of it was the bar: the
//! records' floats are predicted (ranges as quanta from their neighbours, trails from their
//! curvature) before they are coded, which no general-purpose compressor sees.
//!
//! The session in progress is not persisted event by event: after a crash it is discarded,
//! and [`OpenReport::interrupted`] names it so the adapter can say so. Completed sessions are
//! durable the moment [`StateStore::save_session`] returns.

pub mod bits;
pub mod format;
pub mod record;
mod restore;
mod sightings;
pub mod snapshot;

pub use format::{Mismatch, RecordedParams, FORMAT_VERSION};
pub use restore::Stored;

use crate::core::bins::BinMismatch;
use crate::core::{LandmarkInfo, SessionId, SessionRecord};
use format::{describe_mismatches, Marker};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use snapshot::{FileStamp, Snapshot, SnapshotSource};
use std::collections::{BTreeMap, HashSet};
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

const MARKER: &str = "state.json";
const LANDMARKS: &str = "landmarks.json";
const SESSIONS: &str = "sessions";
const MODEL: &str = "model.json";
const SELECTION: &str = "selection.json";
const IN_PROGRESS: &str = "in_progress.json";
const SNAPSHOT: &str = "snapshot.bin";
const TEMP_PREFIX: &str = ".tmp.";
/// A session file ([`record`]).
const RECORD_EXT: &str = "rec";

/// Why the store could not do what was asked. Every variant names the path involved.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The directory holds something that is not a map_scorer state.
    #[error("{path} is not a map_scorer state directory ({reason}); refusing to write into it")]
    Foreign {
        /// The directory.
        path: PathBuf,
        /// What was found.
        reason: String,
    },
    /// Written by an earlier build, in a format this one does not read.
    #[error(
        "{path} holds state format {found}, which this build does not read (it reads \
             format {FORMAT_VERSION} only, until the first release): replay its bags into a \
             new state directory"
    )]
    Older {
        /// The directory.
        path: PathBuf,
        /// The version found.
        found: u32,
    },
    /// A session file an earlier build kept when it upgraded the state (a JSON session, or a
    /// record of an older layout): the state is of a format this build does not read.
    #[error(
        "{path} is a session of an earlier format, kept when an earlier build upgraded \
             the state, which this build does not read (it reads format {FORMAT_VERSION} only, \
             until the first release): replay the state's bags into a new state directory"
    )]
    OlderSession {
        /// The session file.
        path: PathBuf,
    },
    /// Written by a newer map_scorer.
    #[error("{path} holds state format {found}, newer than this build reads ({FORMAT_VERSION}): upgrade map_scorer")]
    Newer {
        /// The marker file.
        path: PathBuf,
        /// The version found.
        found: u32,
    },
    /// A file could not be read or written (disk full, read-only, permissions...).
    #[error("{action} {path}: {source}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The state was built with other parameters than those in force.
    #[error("state {} was built with {}: use a new state directory or the recorded value(s)", path.display(), describe_mismatches(mismatches))]
    ParameterMismatch {
        /// The directory.
        path: PathBuf,
        /// Each differing parameter.
        mismatches: Vec<Mismatch>,
    },
    /// A stored session's bearing bins do not fit the bin count in force.
    #[error("{path}: landmark {landmark}: {mismatch}; {hint}")]
    Bins {
        /// The session file.
        path: PathBuf,
        /// The landmark whose accumulator does not fit.
        landmark: u64,
        /// How it does not fit.
        mismatch: BinMismatch,
        /// What it means and what to do.
        hint: String,
    },
    /// A file is not what this format says it should be (damaged outside map_scorer).
    #[error("{path} is damaged: {reason} (move it away to open the rest of the state)")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The parse error.
        reason: String,
    },
}

fn io<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> StoreError + 'a {
    move |source| StoreError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// The session that was running when the state was last written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InProgress {
    /// Its source.
    pub source: String,
    /// Why it was marked (e.g. "node started at ...").
    pub note: String,
}

/// What opening found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct OpenReport {
    /// The directory was created (or was empty) and initialised.
    pub created: bool,
    /// Temporary files of interrupted writes, removed.
    pub removed_partial_writes: usize,
    /// A session that was in progress when the writer stopped; it is discarded.
    pub interrupted: Option<InProgress>,
    /// What the adapter must tell its user (a snapshot that was ignored).
    pub warnings: Vec<String>,
}

/// An open state directory.
#[derive(Debug)]
pub struct StateStore {
    dir: PathBuf,
    /// The recorded parameters (a state opened read-only and written by a build that
    /// records none cannot be: its marker is refused).
    parameters: RecordedParams,
    /// Opened for writing.
    writable: bool,
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

impl StateStore {
    /// Opens (creating if need be) the state directory `dir` for writing, with `in_force`
    /// the parameters the caller will extend it with: a new state records them, a state
    /// built with others is refused ([`StoreError::ParameterMismatch`]), and so is another
    /// format (see the module doc). Leftovers of interrupted writes are removed, and an
    /// interrupted session is reported and forgotten.
    pub fn open(
        dir: impl AsRef<Path>,
        in_force: &RecordedParams,
    ) -> Result<(StateStore, OpenReport), StoreError> {
        Self::open_with(dir.as_ref(), Some(in_force))
    }

    /// Opens an existing state directory without changing anything in it (for inspection);
    /// the report counts what [`StateStore::open`] would clean up.
    pub fn open_read_only(dir: impl AsRef<Path>) -> Result<(StateStore, OpenReport), StoreError> {
        let dir = dir.as_ref();
        if !dir.join(MARKER).exists() {
            return Err(StoreError::Foreign {
                path: dir.to_path_buf(),
                reason: format!("no {MARKER} there"),
            });
        }
        Self::open_with(dir, None)
    }

    /// `in_force` is Some for a writable open.
    fn open_with(
        dir: &Path,
        in_force: Option<&RecordedParams>,
    ) -> Result<(StateStore, OpenReport), StoreError> {
        let writable = in_force.is_some();
        let dir = dir.to_path_buf();
        let mut report = OpenReport::default();
        if !dir.exists() {
            fs::create_dir_all(&dir).map_err(io("creating", &dir))?;
        }
        let marker_path = dir.join(MARKER);
        let found = if marker_path.exists() {
            let text = fs::read_to_string(&marker_path).map_err(io("reading", &marker_path))?;
            Some(format::read_marker(&dir, &marker_path, &text)?)
        } else {
            // New: empty, or holding only what a creation killed before its marker was
            // renamed into place leaves (the marker's temporary file, removed below).
            let marker_temp = format!("{TEMP_PREFIX}{MARKER}.");
            for entry in fs::read_dir(&dir).map_err(io("listing", &dir))? {
                let name = entry.map_err(io("listing", &dir))?.file_name();
                if !name.to_string_lossy().starts_with(&marker_temp) {
                    return Err(StoreError::Foreign {
                        path: dir,
                        reason: format!("it holds {:?} but no {MARKER}", name.to_string_lossy()),
                    });
                }
            }
            report.created = true;
            None
        };
        // A read-only open needs a marker (checked before, but the directory may change).
        let Some(parameters) = found.or(in_force.cloned()) else {
            return Err(StoreError::Foreign {
                path: dir,
                reason: format!("no {MARKER} there"),
            });
        };
        let store = StateStore {
            dir,
            parameters,
            writable,
        };
        if let Some(in_force) = in_force {
            // Refused before anything else is touched: a refused open changes nothing.
            let mismatches = store.parameters.differences(in_force);
            if !mismatches.is_empty() {
                return Err(StoreError::ParameterMismatch {
                    path: store.dir,
                    mismatches,
                });
            }
            // The marker first: a kill before it lands leaves a directory that opens as new.
            if report.created {
                store.write_json(&marker_path, &Marker::new(in_force.clone()))?;
            }
            fs::create_dir_all(store.sessions_dir())
                .map_err(io("creating", &store.sessions_dir()))?;
        }
        report.removed_partial_writes = store.partial_writes(writable)?;
        report.interrupted = store.read_json::<InProgress>(&store.dir.join(IN_PROGRESS))?;
        if writable && report.interrupted.is_some() {
            store.clear_in_progress()?;
        }
        Ok((store, report))
    }

    /// Checks that a stored session's accumulators fit `bins` bearing bins, so that no
    /// merge of another bin count reaches the core ([`StoreError::Bins`] names the file and
    /// the landmark).
    pub fn check_bins(&self, record: &SessionRecord, bins: usize) -> Result<(), StoreError> {
        for (landmark, acc) in &record.landmarks {
            if let Err(mismatch) = acc.fits(bins) {
                return Err(StoreError::Bins {
                    path: self.session_path(&record.id),
                    landmark: *landmark,
                    mismatch,
                    hint: format!(
                        "the session was stored with another bin count than the {bins} in \
                         force (damaged, or written outside map_scorer)"
                    ),
                });
            }
        }
        Ok(())
    }

    /// The parameters the state records.
    pub fn recorded_parameters(&self) -> &RecordedParams {
        &self.parameters
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn sessions_dir(&self) -> PathBuf {
        self.dir.join(SESSIONS)
    }

    /// Counts (and, if `remove`, deletes) the temporary files of interrupted writes.
    fn partial_writes(&self, remove: bool) -> Result<usize, StoreError> {
        let mut found = 0;
        for dir in [self.dir.clone(), self.sessions_dir()] {
            let Ok(entries) = fs::read_dir(&dir) else {
                continue;
            };
            for entry in entries {
                let entry = entry.map_err(io("listing", &dir))?;
                if entry.file_name().to_string_lossy().starts_with(TEMP_PREFIX) {
                    if remove {
                        fs::remove_file(entry.path()).map_err(io("removing", &entry.path()))?;
                    }
                    found += 1;
                }
            }
        }
        Ok(found)
    }

    /// The file a session is written to: a binary record named by a stable hash of its
    /// identity.
    pub fn session_path(&self, id: &SessionId) -> PathBuf {
        self.sessions_dir()
            .join(format!("{}.{RECORD_EXT}", session_stem(id)))
    }

    /// The file a stored session is in; None when it is not stored.
    pub fn stored_session_path(&self, id: &SessionId) -> Option<PathBuf> {
        Some(self.session_path(id)).filter(|p| p.exists())
    }

    /// Whether a session with this identity is stored.
    pub fn has_session(&self, id: &SessionId) -> bool {
        self.stored_session_path(id).is_some()
    }

    /// Stores a completed session durably. Storing the same session again is a no-op.
    pub fn save_session(&self, record: &SessionRecord) -> Result<PathBuf, StoreError> {
        if let Some(path) = self.stored_session_path(&record.id) {
            return Ok(path);
        }
        let path = self.session_path(&record.id);
        self.write_bytes(&path, &record::encode(record))?;
        Ok(path)
    }

    /// The session files, one per session, sorted by name.
    pub fn session_files(&self) -> Result<Vec<PathBuf>, StoreError> {
        let dir = self.sessions_dir();
        if !dir.exists() {
            return Ok(Vec::new());
        }
        let mut paths: Vec<PathBuf> = fs::read_dir(&dir)
            .map_err(io("listing", &dir))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
                !name.is_some_and(|n| n.starts_with(TEMP_PREFIX))
                    && p.extension()
                        .is_some_and(|e| e == RECORD_EXT || e == "json")
            })
            .collect();
        paths.sort();
        // A JSON session is what an earlier build's upgrade left beside the records: never
        // skipped silently (its drive would be lost from every total).
        if let Some(json) = paths
            .iter()
            .find(|p| p.extension().is_some_and(|e| e == "json"))
        {
            return Err(StoreError::OlderSession { path: json.clone() });
        }
        Ok(paths)
    }

    /// One stored session file ([`StoreError::Corrupt`] names the file; None when it was
    /// removed meanwhile).
    pub fn read_session(&self, path: &Path) -> Result<Option<SessionRecord>, StoreError> {
        Ok(self.read_session_stamped(path)?.map(|(record, _)| record))
    }

    /// [`StateStore::read_session`], with what a snapshot names the file by.
    fn read_session_stamped(
        &self,
        path: &Path,
    ) -> Result<Option<(SessionRecord, FileStamp)>, StoreError> {
        let Some(bytes) = read_file(path)? else {
            return Ok(None);
        };
        let corrupt = |reason: String| StoreError::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        let len = bytes.len() as u64;
        let (record, crc) = record::decode_with_crc(&bytes).map_err(|e| match e {
            record::RecordError::Version(v) if v < record::RECORD_VERSION => {
                StoreError::OlderSession {
                    path: path.to_path_buf(),
                }
            }
            e => corrupt(e.to_string()),
        })?;
        Ok(Some((record, FileStamp { len, crc })))
    }
}

/// A stable hash of a session's identity: its files' name.
fn session_stem(id: &SessionId) -> String {
    // FNV-1a over the source, the stamp and a named vehicle (a session of no vehicle hashes
    // the source and the stamp alone): stable across builds and platforms.
    let vehicle: &[u8] = if id.vehicle.is_empty() {
        &[]
    } else {
        id.vehicle.as_bytes()
    };
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id
        .source
        .as_bytes()
        .iter()
        .chain(&[0u8])
        .chain(&id.first_stamp.to_le_bytes())
        .chain(if vehicle.is_empty() {
            &[][..]
        } else {
            &[0u8][..]
        })
        .chain(vehicle)
    {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    format!("{h:016x}")
}

impl StateStore {
    /// Every stored session, ordered by first stamp, source, vehicle.
    pub fn sessions(&self) -> Result<Vec<SessionRecord>, StoreError> {
        let paths = self.session_files()?;
        Ok(self
            .read_sessions(paths)?
            .into_iter()
            .map(|(record, _)| record)
            .collect())
    }

    /// The sessions in `paths`, decoded on every core, ordered by first stamp, source, vehicle
    /// (the first damaged file in `paths` order is the error).
    fn read_sessions(
        &self,
        paths: Vec<PathBuf>,
    ) -> Result<Vec<(SessionRecord, FileStamp)>, StoreError> {
        let mut records = Vec::with_capacity(paths.len());
        for read in snapshot::parallel_map(paths, |path| self.read_session_stamped(path)) {
            // A file removed between listing and reading is simply no longer there.
            records.extend(read?);
        }
        records.sort_by(|(a, _), (b, _)| a.id.session_order(&b.id));
        Ok(records)
    }

    /// The landmark table, if a prior map was ever stored.
    pub fn landmarks(&self) -> Result<Option<Vec<LandmarkInfo>>, StoreError> {
        self.read_json(&self.dir.join(LANDMARKS))
    }

    /// Replaces the landmark table.
    pub fn save_landmarks(&self, landmarks: &[LandmarkInfo]) -> Result<(), StoreError> {
        self.write_json(&self.dir.join(LANDMARKS), &landmarks)
    }

    /// The latest model, as the model stage wrote it.
    pub fn model<T: DeserializeOwned>(&self) -> Result<Option<T>, StoreError> {
        self.read_json(&self.dir.join(MODEL))
    }

    /// Replaces the latest model.
    pub fn save_model<T: Serialize>(&self, model: &T) -> Result<(), StoreError> {
        self.write_json(&self.dir.join(MODEL), model)
    }

    /// The selection in force (None: never set, the automatic selection).
    pub fn selection<T: DeserializeOwned>(&self) -> Result<Option<T>, StoreError> {
        self.read_json(&self.dir.join(SELECTION))
    }

    /// Replaces the selection in force.
    pub fn save_selection<T: Serialize>(&self, selection: &T) -> Result<(), StoreError> {
        self.write_json(&self.dir.join(SELECTION), selection)
    }

    /// Notes that a session is running (so a crash can be reported on the next open).
    pub fn mark_in_progress(&self, marker: &InProgress) -> Result<(), StoreError> {
        self.write_json(&self.dir.join(IN_PROGRESS), marker)
    }

    /// The running session ended (completed or discarded).
    pub fn clear_in_progress(&self) -> Result<(), StoreError> {
        let path = self.dir.join(IN_PROGRESS);
        match fs::remove_file(&path) {
            Ok(()) => sync_dir(&self.dir),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(io("removing", &path)(e)),
        }
    }

    fn read_json<T: DeserializeOwned>(&self, path: &Path) -> Result<Option<T>, StoreError> {
        let Some(bytes) = read_file(path)? else {
            return Ok(None);
        };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| StoreError::Corrupt {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })
    }

    /// [`StateStore::write_bytes`] of `value` as JSON.
    fn write_json<T: Serialize + ?Sized>(&self, path: &Path, value: &T) -> Result<(), StoreError> {
        let bytes = serde_json::to_vec(value).map_err(|e| StoreError::Io {
            action: "encoding",
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
        self.write_bytes(path, &bytes)
    }

    /// Write-then-rename: the file at `path` is the old one or the new one, never a mix.
    fn write_bytes(&self, path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
        let dir = path.parent().expect("store paths have a parent");
        let name = path
            .file_name()
            .expect("store paths have a name")
            .to_string_lossy();
        let temp = dir.join(format!(
            "{TEMP_PREFIX}{name}.{}.{}",
            std::process::id(),
            TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let result = (|| {
            let mut file = OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&temp)
                .map_err(io("creating", &temp))?;
            file.write_all(bytes).map_err(io("writing", &temp))?;
            file.sync_all().map_err(io("flushing", &temp))?;
            drop(file);
            fs::rename(&temp, path).map_err(io("renaming into", path))?;
            sync_dir(dir)
        })();
        if result.is_err() {
            let _ = fs::remove_file(&temp);
        }
        result
    }
}

/// The bytes of `path`; None when it is not there.
fn read_file(path: &Path) -> Result<Option<Vec<u8>>, StoreError> {
    match fs::read(path) {
        Ok(bytes) => Ok(Some(bytes)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io("reading", path)(e)),
    }
}

fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io("flushing", dir))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{DataQuality, SessionCounts};

    fn record(source: &str, stamp: i64) -> SessionRecord {
        SessionRecord {
            id: SessionId::new(source, stamp, ""),
            last_stamp: stamp + 10,
            distance_m: 1.25,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
            trail: vec![[0.1, 0.2], [1.0 / 3.0, 2.0]],
            landmarks: vec![],
            evidence: vec![(7, 40, 12)],
            sightings: Default::default(),
        }
    }

    fn in_force() -> RecordedParams {
        RecordedParams::from_core(&crate::core::CoreParams::default())
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("map_scorer_store_{name}_{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn sessions_round_trip_exactly_and_are_stored_once() {
        let dir = temp_dir("roundtrip");
        let (store, report) = StateStore::open(&dir, &in_force()).unwrap();
        assert!(report.created);
        let b = record("b.mcap", 5);
        let a = record("a.mcap", 5);
        let c = record("c.mcap", -3);
        for r in [&b, &a, &c, &a] {
            store.save_session(r).unwrap();
        }
        let (store, report) = StateStore::open(&dir, &in_force()).unwrap();
        assert!(!report.created);
        let loaded = store.sessions().unwrap();
        assert_eq!(loaded, vec![c, a.clone(), b]);
        assert_eq!(loaded[1].trail[1][0].to_bits(), (1.0f64 / 3.0).to_bits());
        assert!(store.has_session(&a.id));
        fs::remove_dir_all(&dir).unwrap();
    }

    /// A creation killed before its marker was renamed into place leaves the marker's
    /// temporary file: the directory opens as a new state (and the file is removed); a
    /// `sessions` directory without a marker is not ours.
    #[test]
    fn a_creation_killed_before_its_marker_opens_as_new() {
        let dir = temp_dir("created_half");
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join(".tmp.state.json.1.2"), "{\"form").unwrap();
        let (_, report) = StateStore::open(&dir, &in_force()).unwrap();
        assert!(report.created);
        assert_eq!(report.removed_partial_writes, 1);
        assert!(dir.join(MARKER).is_file() && dir.join(SESSIONS).is_dir());
        fs::remove_dir_all(&dir).unwrap();
        fs::create_dir_all(dir.join(SESSIONS)).unwrap();
        let e = StateStore::open(&dir, &in_force()).unwrap_err();
        assert!(matches!(e, StoreError::Foreign { .. }), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn foreign_newer_and_damaged_stores_are_clear_errors() {
        let dir = temp_dir("foreign");
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join("notes.txt"), "hello").unwrap();
        let e = StateStore::open(&dir, &in_force()).unwrap_err();
        assert!(matches!(e, StoreError::Foreign { .. }), "{e}");
        assert!(e.to_string().contains("notes.txt"), "{e}");
        fs::remove_file(dir.join("notes.txt")).unwrap();

        let (store, _) = StateStore::open(&dir, &in_force()).unwrap();
        fs::write(
            dir.join(MARKER),
            r#"{"format":"map_scorer-state","version":99}"#,
        )
        .unwrap();
        let e = StateStore::open(&dir, &in_force()).unwrap_err();
        assert!(
            e.to_string().contains("newer") && e.to_string().contains("99"),
            "{e}"
        );
        fs::write(
            dir.join(MARKER),
            r#"{"format":"map_scorer-state","version":1}"#,
        )
        .unwrap();

        store.save_session(&record("x", 1)).unwrap();
        let path = store.session_path(&record("x", 1).id);
        fs::write(&path, "{ not json").unwrap();
        let e = store.sessions().unwrap_err();
        assert!(matches!(e, StoreError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains(&path.display().to_string()), "{e}");
        // A record cut short (a copy that stopped, a disk that lost its tail).
        let whole = record::encode(&record("x", 1));
        fs::write(&path, &whole[..whole.len() - 3]).unwrap();
        let e = store.sessions().unwrap_err().to_string();
        assert!(
            e.contains(&path.display().to_string()) && e.contains("truncated"),
            "{e}"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn partial_writes_and_an_interrupted_session_are_reported_on_open() {
        let dir = temp_dir("partial");
        let (store, _) = StateStore::open(&dir, &in_force()).unwrap();
        fs::write(dir.join("sessions/.tmp.abc.json.1.2"), "{\"half").unwrap();
        store
            .mark_in_progress(&InProgress {
                source: "node@123".into(),
                note: "test".into(),
            })
            .unwrap();
        let (_, report) = StateStore::open_read_only(&dir).unwrap();
        assert_eq!(report.removed_partial_writes, 1, "counted, not removed");
        assert!(report.interrupted.is_some());
        let (_, report) = StateStore::open(&dir, &in_force()).unwrap();
        assert_eq!(report.removed_partial_writes, 1);
        assert_eq!(report.interrupted.unwrap().source, "node@123");
        let (_, report) = StateStore::open(&dir, &in_force()).unwrap();
        assert_eq!(report, OpenReport::default());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn other_parameters_are_refused_naming_each_and_change_nothing() {
        let dir = temp_dir("mismatch");
        let (_, report) = StateStore::open(&dir, &in_force()).unwrap();
        assert!(report.created && report.warnings.is_empty());
        let marker = fs::read_to_string(dir.join(MARKER)).unwrap();
        assert!(
            marker.contains(&format!(r#""version":{FORMAT_VERSION}"#)),
            "{marker}"
        );
        let other = RecordedParams {
            bearing_bin_deg: 2.0,
            trail_spacing_m: 0.5,
            ..in_force()
        };
        let e = StateStore::open(&dir, &other).unwrap_err();
        assert!(matches!(e, StoreError::ParameterMismatch { .. }), "{e}");
        let text = e.to_string();
        assert!(
            text.contains("bearing_bin_deg = 1 but 2 is in force")
                && text.contains("trail_spacing_m = 0.25 but 0.5 is in force")
                && text.contains(&dir.display().to_string()),
            "{text}"
        );
        assert_eq!(fs::read_to_string(dir.join(MARKER)).unwrap(), marker);
        let (store, _) = StateStore::open_read_only(&dir).unwrap();
        assert_eq!(store.recorded_parameters(), &in_force());
        fs::remove_dir_all(&dir).unwrap();
    }
}
