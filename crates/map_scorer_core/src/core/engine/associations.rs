//! What the core's own association (`association_source: detections`) gives its adapter:
//! each scan's associations to publish, what the association did, and the detections no
//! landmark took.

use super::Core;
use crate::core::session::{AssociatedScan, AssociationTally, UnassociatedDetection};

impl Core {
    /// Whether each scan's associations are kept for [`Core::take_associations`] (the node
    /// publishes them; replay has no use for them, so by default they are not kept).
    /// Without `association_source: detections` there are none.
    pub fn keep_associations(&mut self, keep: bool) {
        if let Some(a) = &mut self.timing.association {
            a.keep_associations = keep;
        }
    }

    /// The associations made since the last call, in the order their scans were committed.
    pub fn take_associations(&mut self) -> Vec<AssociatedScan> {
        let mut out: Vec<AssociatedScan> = self.associations.drain(..).collect();
        let open = self.closing.iter_mut().map(|c| &mut c.session);
        for session in open.chain(self.session.as_mut()) {
            out.append(&mut session.associated);
        }
        out
    }

    /// What the association did, over every session so far (the open ones included).
    pub fn association_tally(&self) -> AssociationTally {
        let open = self.closing.iter().map(|c| &c.session);
        open.chain(self.session.as_ref())
            .fold(self.association_tally, |sum, s| sum.plus(s.tally))
    }

    /// The detections no landmark took: the running session's, or when none is running,
    /// the latest finished session's. Map-frame positions, in commit order.
    pub fn unassociated_detections(&self) -> &[UnassociatedDetection] {
        match &self.session {
            Some(s) => &s.unassociated,
            None => &self.last_unassociated,
        }
    }
}
