//! What an open restores from: the merge cache ([`super::snapshot`]) when it still holds
//! for the state as it is, and the sessions it does not cover.

use super::*;

/// What [`StateStore::load_for_restore`] found: a snapshot that holds for the state as it
/// is, and the sessions it does not cover.
#[derive(Debug)]
pub struct Stored {
    /// The snapshot, when there is one and it covers only sessions still stored unchanged,
    /// with the parameters and landmark table in force.
    pub snapshot: Option<Snapshot>,
    /// The sessions the snapshot does not cover (every one without it), ordered by first
    /// stamp then source.
    pub sessions: Vec<SessionRecord>,
    /// Why a snapshot there was not used (damaged, or stale): for [`OpenReport::warnings`].
    pub ignored: Option<String>,
    /// Every stored session's file (covered or read), for [`StateStore::save_snapshot`].
    pub files: BTreeMap<SessionId, FileStamp>,
}

impl StateStore {
    /// The stamp a snapshot would name a stored session's file by (None: not stored, or
    /// not readable as the file it should be).
    pub fn session_stamp(&self, id: &SessionId) -> Option<FileStamp> {
        file_stamp(&self.stored_session_path(id)?).ok()
    }

    /// The snapshot file.
    pub fn snapshot_path(&self) -> PathBuf {
        self.dir.join(SNAPSHOT)
    }

    /// Reads what a restore needs: the snapshot, when `use_snapshot` and it holds for the
    /// state as it is (every session it covers stored unchanged, the recorded parameters,
    /// `landmark_ids` the table's ids in index order: the snapshot's, or more after them when
    /// no covered entry was skipped), and the sessions it does not cover, decoded on every
    /// core. A snapshot that does not hold is ignored and said so in [`Stored::ignored`],
    /// never an error; a damaged session is ([`StoreError::Corrupt`]).
    pub fn load_for_restore(
        &self,
        landmark_ids: &[u64],
        use_snapshot: bool,
    ) -> Result<Stored, StoreError> {
        let paths = self.session_files()?;
        let mut stored = Stored {
            snapshot: None,
            sessions: Vec::new(),
            ignored: None,
            files: BTreeMap::new(),
        };
        let mut covered = HashSet::new();
        if use_snapshot {
            match self.valid_snapshot(&paths, landmark_ids) {
                Ok(None) => {}
                Ok(Some((snapshot, paths))) => {
                    covered = paths;
                    stored.files = snapshot.sessions.iter().cloned().collect();
                    stored.snapshot = Some(snapshot);
                }
                Err(reason) => {
                    stored.ignored = Some(format!(
                        "{} ignored ({reason}): the core is rebuilt from the sessions",
                        self.snapshot_path().display()
                    ))
                }
            }
        }
        let rest = paths.into_iter().filter(|p| !covered.contains(p)).collect();
        for (record, stamp) in self.read_sessions(rest)? {
            stored.files.insert(record.id.clone(), stamp);
            stored.sessions.push(record);
        }
        Ok(stored)
    }

    /// The snapshot and the session files it covers; None when there is none, Err(why)
    /// when it does not hold.
    fn valid_snapshot(
        &self,
        paths: &[PathBuf],
        landmark_ids: &[u64],
    ) -> Result<Option<(Snapshot, HashSet<PathBuf>)>, String> {
        let path = self.snapshot_path();
        let bytes = match read_file(&path) {
            Ok(Some(bytes)) => bytes,
            Ok(None) => return Ok(None),
            Err(e) => return Err(e.to_string()),
        };
        let snapshot = snapshot::decode(&bytes).map_err(|e| format!("damaged: {e}"))?;
        if !self.parameters.differences(&snapshot.params).is_empty() {
            return Err("merged with other parameters".into());
        }
        let n = snapshot.landmark_ids.len();
        if landmark_ids.get(..n) != Some(&snapshot.landmark_ids[..])
            || (landmark_ids.len() > n && snapshot.skipped > 0)
        {
            return Err("merged over another landmark table".into());
        }
        let listed: HashSet<&PathBuf> = paths.iter().collect();
        let mut covered = HashSet::with_capacity(snapshot.sessions.len());
        for (id, stamp) in &snapshot.sessions {
            let file = self.session_path(id);
            if !listed.contains(&file) {
                return Err(format!("it covers {}, which is gone", file.display()));
            }
            if file_stamp(&file).ok().as_ref() != Some(stamp) {
                return Err(format!("it covers {}, which changed", file.display()));
            }
            covered.insert(file);
        }
        Ok(Some((snapshot, covered)))
    }

    /// Writes the snapshot of `merged` (write-then-rename, flushed), covering the sessions
    /// its histories name, each file as `files` stamps it (from [`Stored::files`], plus
    /// the sessions saved since). Returns false, writing nothing, when a session it holds
    /// has no stamped file (merged but not stored: a snapshot must cover exactly what is on
    /// disk) or the store is read-only.
    pub fn save_snapshot(
        &self,
        merged: crate::core::MergedView,
        landmark_ids: &[u64],
        skipped: u64,
        files: &BTreeMap<SessionId, FileStamp>,
    ) -> Result<bool, StoreError> {
        if !self.writable {
            return Ok(false);
        }
        let params = &self.parameters;
        let keys = merged.exposure.parts().0;
        if keys != merged.evidence.parts().0 {
            return Ok(false);
        }
        let mut stamps = Vec::with_capacity(keys.len());
        for key in keys {
            match files.get(&SessionId::from_key(key)) {
                Some(stamp) => stamps.push(*stamp),
                None => return Ok(false),
            }
        }
        let bytes = snapshot::encode(&SnapshotSource {
            params,
            landmark_ids,
            skipped,
            files: &stamps,
            merged,
        });
        self.write_bytes(&self.snapshot_path(), &bytes)?;
        Ok(true)
    }
}

/// A session file's stamp as it is on disk: a record's from its header (20 bytes read).
fn file_stamp(path: &Path) -> std::io::Result<FileStamp> {
    let mut file = File::open(path)?;
    let len = file.metadata()?.len();
    let mut header = [0u8; record::HEADER_LEN];
    file.read_exact(&mut header)?;
    let promised = u64::from_le_bytes(header[8..16].try_into().expect("8 bytes"));
    if header[0..4] != record::MAGIC
        || u32::from_le_bytes(header[4..8].try_into().expect("4 bytes")) != record::RECORD_VERSION
        || promised + record::HEADER_LEN as u64 != len
    {
        return Err(std::io::Error::other("not the record it was"));
    }
    let crc = u32::from_le_bytes(header[16..20].try_into().expect("4 bytes"));
    Ok(FileStamp { len, crc })
}
