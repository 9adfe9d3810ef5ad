//! What the selection reads from the completed sessions beside the predictors: the trails'
//! cells, the recent matches and the persistence estimate.

use super::Core;
use crate::core::events::Stamp;
use crate::core::evidence::RunningEvidence;
use crate::core::trail_cells::TrailCells;
use crate::core::Sessions;
use crate::persistence::{Persistence, PersistenceParams};

impl Core {
    /// The cells of every completed session's trail: where the coverage floor is checked.
    pub fn trail_cells(&self) -> &TrailCells {
        &self.trail_cells
    }

    /// Per landmark, in [`Core::predictors`] row order: matched in at least one of the last
    /// `recent_sessions` completed sessions that exposed it (see
    /// [`super::exposure::ExposureHistory::recently_matched`]).
    pub fn recently_matched(&self, recent_sessions: u32) -> Vec<bool> {
        self.exposure
            .recently_matched(recent_sessions, self.table.len())
    }

    /// Per landmark, in [`Core::predictors`] row order: the persistence estimate from the
    /// completed sessions, plus the open sessions' evidence with [`Sessions::WithRunning`].
    pub fn persistence(&self, params: &PersistenceParams, sessions: Sessions) -> Vec<Persistence> {
        type OpenSession = (Stamp, String, Vec<(usize, u32, u32)>);
        let open: Vec<OpenSession> = if sessions == Sessions::WithRunning {
            self.closing
                .iter()
                .map(|c| &c.session)
                .chain(&self.session)
                .filter_map(|s| {
                    let first = s.first_stamp()?;
                    let entries = s.partial_evidence(&self.table).collect();
                    Some((first, s.key_name(), entries))
                })
                .collect()
        } else {
            Vec::new()
        };
        let running: Vec<RunningEvidence> = open
            .iter()
            .map(|(first_stamp, name, entries)| RunningEvidence {
                first_stamp: *first_stamp,
                name,
                entries,
            })
            .collect();
        self.evidence.estimates(self.table.len(), &running, params)
    }
}
