//! Restoring a pipeline's core from its state, and the merge cache (the store's snapshot)
//! that makes a large state open fast: when a writable open or a session end writes one.

use super::*;

/// A writable open whose snapshot leaves at least this many stored sessions uncovered (or
/// that finds none, or a stale one) writes a new one once the core is restored: merging
/// fewer costs an open less than rewriting the snapshot would (~0.15 s a session against
/// ~1.5 s a write on a year of daily sessions at 100k landmarks (benches/state_open.rs); see
/// `crate::store`).
pub const SNAPSHOT_AFTER_SESSIONS: usize = 4;

/// Below this many landmark-sessions (sessions x landmarks) a state opens in well under a
/// second from its sessions alone (~1.5 us each on a year of daily sessions at 100k
/// landmarks, benches/state_open.rs), so it gets no snapshot: one would only add its ~1.8 KB
/// a landmark to a small state's size.
pub const SNAPSHOT_MIN_LANDMARK_SESSIONS: u64 = 500_000;

/// Whether `core`'s state is large enough for a snapshot to pay (see
/// [`SNAPSHOT_MIN_LANDMARK_SESSIONS`]).
pub(super) fn snapshot_pays(core: &Core, min_landmark_sessions: u64) -> bool {
    core.session_count() as u64 * core.landmarks().len() as u64 >= min_landmark_sessions
}

/// What [`restore_stored`] gives besides the core: what a later snapshot needs.
#[derive(Debug, Default)]
pub(super) struct SnapshotBasis {
    /// Every merged session's file.
    pub(super) files:
        std::collections::BTreeMap<crate::core::SessionId, crate::store::snapshot::FileStamp>,
    /// Accumulator entries skipped for unknown ids.
    pub(super) skipped: u64,
    /// Merged sessions the snapshot on disk does not cover.
    pub(super) uncovered: usize,
    /// False once a saved session's file could not be stamped: no snapshot can name it
    /// until the next open.
    pub(super) named_all: bool,
}

/// The core of every session stored in `store` (its landmark table, its recorded parameters
/// applied over `base`), from its snapshot and the sessions the snapshot does not cover
/// when the snapshot holds, else from every session. A writable open (`write`) checks every
/// session it merges against the bins in force and writes a new snapshot when there was none
/// that held or it left [`SNAPSHOT_AFTER_SESSIONS`] or more uncovered; a read-only one
/// (`state inspect`, eval, export) never writes. Returns the core and what its caller must
/// tell the user (a snapshot ignored, or not written).
pub fn restore_stored(
    base: &CoreParams,
    store: &StateStore,
    write: bool,
) -> Result<(Core, Vec<String>), PipelineError> {
    restore_with_basis(base, store, write, 0).map(|(core, warnings, _)| (core, warnings))
}

/// [`restore_stored`], with what a later snapshot needs; a snapshot is written only for a
/// state of at least `min_landmark_sessions` (`Pipeline::open` asks
/// [`SNAPSHOT_MIN_LANDMARK_SESSIONS`]; an explicit [`restore_stored`] none).
pub(super) fn restore_with_basis(
    base: &CoreParams,
    store: &StateStore,
    write: bool,
    min_landmark_sessions: u64,
) -> Result<(Core, Vec<String>, SnapshotBasis), PipelineError> {
    let params = store.recorded_parameters().apply(base.clone());
    let landmarks = store.landmarks()?.unwrap_or_default();
    let ids: Vec<u64> = landmarks.iter().map(|l| l.id).collect();
    let mut warnings = Vec::new();
    let mut stored = store.load_for_restore(&ids, true)?;
    let check = |sessions: &[SessionRecord]| -> Result<(), StoreError> {
        // The core merges stored sessions unchecked: a damaged one stops here instead.
        if write {
            for record in sessions {
                store.check_bins(record, params.bin_count())?;
            }
        }
        Ok(())
    };
    check(&stored.sessions)?;
    let mut restored = None;
    if let Some(snapshot) = stored.snapshot.take() {
        let skipped = snapshot.skipped as usize;
        match Core::restore_merged(
            params.clone(),
            landmarks.clone(),
            snapshot.parts,
            &stored.sessions,
        ) {
            Ok((core, more)) => restored = Some((core, skipped + more, stored.sessions.len())),
            Err(RestoreError::Params(e)) => return Err(e.into()),
            Err(RestoreError::Parts(reason)) => {
                warnings.push(format!(
                    "{} ignored ({reason}): the core is rebuilt from the sessions",
                    store.snapshot_path().display()
                ));
                stored = store.load_for_restore(&ids, false)?;
                check(&stored.sessions)?;
            }
        }
    }
    warnings.extend(stored.ignored.take());
    let (core, skipped, uncovered) = match restored {
        Some(r) => r,
        None => {
            let (core, skipped) = Core::restore(params, landmarks, &stored.sessions)?;
            (core, skipped, usize::MAX)
        }
    };
    let mut basis = SnapshotBasis {
        files: stored.files,
        skipped: skipped as u64,
        uncovered: uncovered.min(core.session_count() as usize),
        named_all: true,
    };
    if write && snapshot_pays(&core, min_landmark_sessions) && uncovered >= SNAPSHOT_AFTER_SESSIONS
    {
        warnings.extend(write_snapshot(store, &core, &mut basis));
    }
    Ok((core, warnings, basis))
}

/// Writes the snapshot of `core` (the sessions of `basis`); a warning when it could not be
/// written. The sessions are the state: a snapshot that cannot be written costs the next
/// open time, nothing else.
pub(super) fn write_snapshot(
    store: &StateStore,
    core: &Core,
    basis: &mut SnapshotBasis,
) -> Option<String> {
    let ids: Vec<u64> = core.landmarks().iter().map(|l| l.id).collect();
    match store.save_snapshot(core.merged(), &ids, basis.skipped, &basis.files) {
        Ok(true) => {
            basis.uncovered = 0;
            None
        }
        Ok(false) => None,
        Err(e) => Some(format!("snapshot not written: {e}")),
    }
}
