//! The adapter's clock and the idle gap: the core reads no clock of its own, so the adapter
//! tells it the instant each input arrived ([`Core::advance_clock`]) and when a deadline it
//! asked for ([`Core::poll_timeout`]) has passed ([`Core::handle_tick`]).

use super::{seconds, Core};
use crate::core::events::Stamp;

impl Core {
    /// The adapter's clock (None until it first ticks).
    pub fn clock(&self) -> Option<Stamp> {
        self.clock
    }

    /// The adapter's clock reads `now` (it never goes back: an earlier `now` is taken as the
    /// latest one), and nothing is decided: call it before each input with the instant the
    /// input arrived, so that the idle gap counts from arrivals.
    pub fn advance_clock(&mut self, now: Stamp) -> Stamp {
        let now = self.clock.map_or(now, |c| c.max(now));
        self.clock = Some(now);
        now
    }

    /// The adapter's clock has reached `now` ([`Core::advance_clock`]), and the adapter knows
    /// nothing is waiting for the core (its queues are empty): call it when
    /// [`Core::poll_timeout`] falls due. Ends the running session when no pose has arrived
    /// for more than `session_gap_s`, and finishes a closing session that long after its gap
    /// began. (A clock that jumps, /clock between two bags, must not end a session whose
    /// messages are still on their way: hence the separate step.)
    pub fn handle_tick(&mut self, now: Stamp) {
        let now = self.advance_clock(now);
        let gap = seconds(self.params.session_gap_s);
        let overdue = |since: Option<Stamp>| since.is_some_and(|t| now - t > gap);
        if self.closing.as_ref().is_some_and(|c| overdue(c.since)) {
            self.finish_closing();
        }
        if self.session.is_some() && overdue(self.last_pose_clock) {
            self.end_session();
        }
    }

    /// The adapter-clock instant by which [`Core::handle_tick`] must next be called if nothing
    /// else arrives (None: no deadline).
    pub fn poll_timeout(&self) -> Option<Stamp> {
        let gap = seconds(self.params.session_gap_s);
        let closing = self.closing.as_ref().and_then(|c| c.since);
        let running = self.session.as_ref().and(self.last_pose_clock);
        [closing, running]
            .into_iter()
            .flatten()
            .min()
            .map(|t| t.saturating_add(gap).saturating_add(1))
    }
}
