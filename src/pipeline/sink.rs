//! Where an adapter's router feeds events: the [`EventSink`] trait, its two sinks (the
//! pipeline and a parallel replay's [`BagWorker`]), and the one way both hold events back
//! until a prior map is known.

use super::*;

/// Events held until the first prior map arrives (a latched map can reach a live node a few
/// seconds after the first poses and scans); beyond this many they are let through, and
/// their matches count as unknown ids.
pub const MAX_WAITING_FOR_MAP: usize = 2_000_000;

#[derive(Debug)]
pub(super) enum WaitingEvent {
    Pose(Pose),
    Scan(Scan),
    /// A sensor's mount from tf (in order with the poses and scans held beside it).
    Mount(u16, Option<[f64; 3]>),
}

/// What an adapter's router feeds (see [`crate::router`]): the pipeline, or a [`BagWorker`]
/// of one bag's events for the parallel replay. Both hold events back while no prior map
/// is known, by the same code (`take`, `release_held`).
pub trait EventSink {
    /// A pose; a session it ends is concluded before this returns.
    fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError>;
    /// A scan.
    fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError>;
    /// Where a sensor mounted from tf sits from now on (see [`Core::set_sensor_mount`]).
    fn handle_sensor_mount(
        &mut self,
        sensor: u16,
        at: Option<[f64; 3]>,
    ) -> Result<(), PipelineError>;
    /// A pose dropped by its adapter for its frame: counted.
    fn handle_wrong_frame_pose(&mut self);
    /// A (new) prior map with its header stamp (None: a map file's); events held for it
    /// are fed now.
    fn handle_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError>;
    /// The localiser's active map.
    fn handle_active_map(&mut self, map: crate::core::ActiveMap) -> crate::core::ActiveMapUpdate;
    /// The adapter's clock reached `now` (see [`Core::handle_tick`]).
    fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError>;
    /// The core (read-only).
    fn core(&self) -> &Core;
}

/// The parts a sink holds events with: its core, its held events, and what it does with
/// the core's outputs.
pub(super) trait WaitsForMap {
    fn core_and_held(&mut self) -> (&mut Core, &mut Vec<WaitingEvent>);
    fn drain(&mut self) -> Result<(), PipelineError>;
}

/// Feeds the events held for the first prior map, in the order they came.
pub(super) fn release_held(sink: &mut impl WaitsForMap) -> Result<(), PipelineError> {
    let held = std::mem::take(sink.core_and_held().1);
    for event in held {
        event.feed(sink.core_and_held().0);
        sink.drain()?;
    }
    Ok(())
}

/// Whether an event must wait for a prior map (once too many wait, they all go in).
pub(super) fn must_hold(sink: &mut impl WaitsForMap) -> Result<bool, PipelineError> {
    let (core, held) = sink.core_and_held();
    if !core.landmarks().is_empty() {
        return Ok(false);
    }
    if held.len() < MAX_WAITING_FOR_MAP {
        return Ok(true);
    }
    release_held(sink)?;
    Ok(false)
}

/// A pose or scan: held while no prior map is known, else fed and its outputs drained.
pub(super) fn take(sink: &mut impl WaitsForMap, event: WaitingEvent) -> Result<(), PipelineError> {
    if must_hold(sink)? {
        sink.core_and_held().1.push(event);
        return Ok(());
    }
    event.feed(sink.core_and_held().0);
    sink.drain()
}

impl WaitingEvent {
    fn feed(self, core: &mut Core) {
        match self {
            WaitingEvent::Pose(p) => core.handle_pose(p),
            WaitingEvent::Scan(s) => core.handle_scan(s),
            WaitingEvent::Mount(sensor, at) => {
                core.set_sensor_mount(sensor, at);
            }
        }
    }
}

/// What a bag run on a worker did, in order: what the main pipeline repeats to end up exactly
/// where it would have been had it taken the events itself.
#[derive(Debug)]
pub enum WorkerStep {
    /// A whole prior map was taken, with its header stamp.
    PriorMap(Vec<PriorLandmark>, Option<crate::core::Stamp>),
    /// A session ended (completed or discarded).
    Session(Box<CoreOutput>),
}

/// One bag's events through a core of its own, no store and no model: the parallel
/// replay's worker. Given a core restored with the main pipeline's landmark table, between
/// sessions, it computes the sessions the main core would, and records the
/// [`WorkerStep`]s for [`Pipeline::take_computed_session`] and
/// [`Pipeline::handle_prior_map`] to repeat in order. (Whether its start still matches the main pipeline is the caller's check.)
#[derive(Debug)]
pub struct BagWorker {
    core: Core,
    waiting_for_map: Vec<WaitingEvent>,
    steps: Vec<WorkerStep>,
}

impl BagWorker {
    /// A worker run on `core`.
    pub fn new(core: Core) -> Self {
        BagWorker {
            core,
            waiting_for_map: Vec::new(),
            steps: Vec::new(),
        }
    }

    /// Names the source of the next events.
    pub fn begin_source(&mut self, source: &str) {
        self.core.set_source(source);
    }

    /// Ends the running session, as [`Pipeline::end_session`] does.
    pub fn end_session(&mut self) -> Result<(), PipelineError> {
        release_held(self)?;
        self.core.end_session();
        self.drain()
    }

    /// What happened, in order, and the core it happened to.
    pub fn finish(self) -> (Vec<WorkerStep>, Core) {
        (self.steps, self.core)
    }
}

impl WaitsForMap for BagWorker {
    fn core_and_held(&mut self) -> (&mut Core, &mut Vec<WaitingEvent>) {
        (&mut self.core, &mut self.waiting_for_map)
    }

    fn drain(&mut self) -> Result<(), PipelineError> {
        while let Some(output) = self.core.poll_output() {
            self.steps.push(WorkerStep::Session(Box::new(output)));
        }
        Ok(())
    }
}

impl EventSink for BagWorker {
    fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Pose(pose))
    }
    fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Scan(scan))
    }
    fn handle_sensor_mount(
        &mut self,
        sensor: u16,
        at: Option<[f64; 3]>,
    ) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Mount(sensor, at))
    }
    fn handle_wrong_frame_pose(&mut self) {
        self.core.handle_wrong_frame_pose();
    }
    fn handle_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError> {
        let update = self.core.handle_stamped_prior_map(map, stamp);
        self.steps.push(WorkerStep::PriorMap(map.to_vec(), stamp));
        if !self.core.landmarks().is_empty() {
            release_held(self)?;
        }
        Ok(update)
    }
    fn handle_active_map(&mut self, map: crate::core::ActiveMap) -> crate::core::ActiveMapUpdate {
        self.core.handle_active_map(map)
    }
    fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError> {
        self.core.handle_tick(now);
        self.drain()
    }
    fn core(&self) -> &Core {
        &self.core
    }
}

impl WaitsForMap for Pipeline {
    fn core_and_held(&mut self) -> (&mut Core, &mut Vec<WaitingEvent>) {
        (&mut self.core, &mut self.waiting_for_map)
    }

    fn drain(&mut self) -> Result<(), PipelineError> {
        let mut refit = false;
        while let Some(output) = self.core.poll_output() {
            match output {
                CoreOutput::SessionCompleted(record) => {
                    self.store.save_session(&record)?;
                    match self.store.session_stamp(&record.id) {
                        Some(stamp) => {
                            self.snapshot_basis.files.insert(record.id.clone(), stamp);
                            self.snapshot_basis.uncovered += 1;
                        }
                        None => self.snapshot_basis.named_all = false,
                    }
                    self.completed.push(record);
                    refit = true;
                }
                CoreOutput::SessionDiscarded { source, reason, .. } => {
                    self.discarded.push((source, reason));
                }
            }
        }
        if refit {
            let basis = &mut self.snapshot_basis;
            if basis.uncovered >= SNAPSHOT_AFTER_SESSIONS
                && basis.named_all
                && snapshot_pays(&self.core, SNAPSHOT_MIN_LANDMARK_SESSIONS)
            {
                self.warnings
                    .extend(write_snapshot(&self.store, &self.core, basis));
            }
            self.refit()?;
        }
        Ok(())
    }
}

impl EventSink for Pipeline {
    fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError> {
        Pipeline::handle_pose(self, pose)
    }
    fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError> {
        Pipeline::handle_scan(self, scan)
    }
    fn handle_sensor_mount(
        &mut self,
        sensor: u16,
        at: Option<[f64; 3]>,
    ) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Mount(sensor, at))
    }
    fn handle_wrong_frame_pose(&mut self) {
        Pipeline::handle_wrong_frame_pose(self)
    }
    fn handle_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError> {
        Pipeline::handle_stamped_prior_map(self, map, stamp)
    }
    fn handle_active_map(&mut self, map: crate::core::ActiveMap) -> crate::core::ActiveMapUpdate {
        Pipeline::handle_active_map(self, map)
    }
    fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError> {
        Pipeline::handle_tick(self, now)
    }
    fn core(&self) -> &Core {
        Pipeline::core(self)
    }
}
