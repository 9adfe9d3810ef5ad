//! Replay with `--jobs` above 1: bags run on worker threads from the state the pipeline is
//! in, taken in bag order where that state still holds (see [`Replay::bags`]), so that any
//! `--jobs` gives the same state and outputs bit for bit.

use super::read::{damage_warnings, read_bag, BagEvent, Intake};
use super::{MessageCounts, Replay, ReplayOptions};
use crate::bag::reader::FileReport;
use crate::bag::BagInput;
use crate::core::{Core, LandmarkInfo};
use crate::pipeline::{BagWorker, EventSink, WorkerStep};
use crate::router::Router;
use anyhow::Result;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Condvar, Mutex};
use std::time::Instant;

/// How many bags per job a round's workers may run ahead of the bag being taken: enough
/// that a worker never waits on the taking of one slow bag, few enough that the sessions
/// held in finished worker runs stay a handful of bags' worth.
const AHEAD_PER_JOB: usize = 2;

/// How far a round's workers may run ahead (see [`Replay::round`]): a worker may start bag
/// `i` once fewer than `ahead` bags before it are still to be taken, and none after a stop.
struct Gate {
    ahead: usize,
    /// (bags taken, stopped).
    state: Mutex<(usize, bool)>,
    changed: Condvar,
}

impl Gate {
    fn new(ahead: usize) -> Self {
        Gate {
            ahead,
            state: Mutex::new((0, false)),
            changed: Condvar::new(),
        }
    }

    /// Waits until bag `i` may be started: true, or false once stopped.
    fn wait_for(&self, i: usize) -> bool {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        while !state.1 && i >= state.0 + self.ahead {
            state = self.changed.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        !state.1
    }

    /// `taken` bags have been taken.
    fn advance(&self, taken: usize) {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).0 = taken;
        self.changed.notify_all();
    }

    fn stop(&self) {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).1 = true;
        self.changed.notify_all();
    }
}

/// Stops a [`Gate`] when dropped.
struct StopOnDrop<'a>(&'a Gate);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.stop();
    }
}

impl Replay<'_> {
    /// Every bag, in order. With `jobs` > 1 the bags are run on `jobs` worker threads, each
    /// through a core that starts from this pipeline's landmark table
    /// (`pipeline::BagWorker`): reading, decoding and accumulating, the bulk of a replay,
    /// run in parallel, while this thread takes the finished ones in bag order
    /// ([`Replay::commit`]: persisted, refitted, written) exactly as if this pipeline had
    /// taken the events. That holds while the state a bag's events meet is the one the
    /// worker run started from: the same landmark table, no session open, the same router
    /// state, a clock not past the bag's first message. A bag whose worker run no longer
    /// matches (an earlier bag changed the map, say) starts a new round of worker runs from
    /// the new state, or is replayed here when it is the first of its round (the first bag
    /// is, when no map is known before it: it most likely brings one); with a
    /// localiser-map topic every bag is replayed here (that map's state spans bags). So any
    /// `jobs` gives the same state and outputs, bit for bit.
    pub(super) fn bags(&mut self, inputs: &[BagInput]) -> Result<()> {
        let jobs = self.options.jobs.max(1);
        if jobs == 1
            || inputs.len() < 2
            || !self.options.params.input.localiser_map_topic.is_empty()
        {
            for input in inputs {
                self.bag(input)?;
            }
            return Ok(());
        }
        let mut next = 0;
        if self.pipeline.core().landmarks().is_empty() {
            // No map known yet: the first bag most likely brings one, which every worker run
            // started beside it would miss (and be redone). It is replayed here, alone.
            self.bag(&inputs[0])?;
            next = 1;
        }
        while next < inputs.len() {
            next += self.round(&inputs[next..], jobs)?;
        }
        Ok(())
    }

    /// One round of [`Replay::bags`]: `jobs` workers run `bags` in order from the
    /// state the pipeline is in now, at most [`AHEAD_PER_JOB`] x `jobs` bags ahead of the
    /// one being taken (each finished worker run holds its bag's sessions), while this thread
    /// takes them in order. Returns how many bags it took: all, or up to the first whose
    /// worker run no longer matches.
    fn round(&mut self, bags: &[BagInput], jobs: usize) -> Result<usize> {
        let start = WorkerStart {
            landmarks: self.pipeline.core().landmarks().to_vec(),
            router: self.router.for_worker(),
        };
        let options = self.options;
        let gate = Gate::new(AHEAD_PER_JOB * jobs);
        let claimed = AtomicUsize::new(0);
        let finished_runs = AtomicUsize::new(0);
        let (tx, rx) = mpsc::channel::<(usize, Result<WorkerResult>)>();
        let (taken, outcome) = std::thread::scope(|scope| {
            for _ in 0..jobs.min(bags.len()) {
                let (tx, gate, claimed, finished_runs, start) =
                    (tx.clone(), &gate, &claimed, &finished_runs, &start);
                scope.spawn(move || loop {
                    let i = claimed.fetch_add(1, Ordering::Relaxed);
                    if i >= bags.len() || !gate.wait_for(i) {
                        break;
                    }
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        run_on_worker(&bags[i], start, options)
                    }))
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a replay worker panicked")));
                    finished_runs.fetch_add(1, Ordering::Relaxed);
                    if tx.send((i, result)).is_err() {
                        break;
                    }
                });
            }
            drop(tx);
            // Stops the workers however this returns (an error included), so that the
            // scope's join never waits on a worker held at the gate.
            let _stop = StopOnDrop(&gate);
            self.take_in_order(bags, &start, rx, &gate)
        });
        // Worker runs done but not taken: the bag that ended the round and any after it.
        self.report.worker_runs_redone += finished_runs.into_inner() - taken;
        self.report.worker_runs_taken += taken;
        outcome
    }

    /// Takes the worker runs of `bags` from `results` in bag order (see [`Replay::round`]):
    /// (worker runs taken, bags taken or the error that stopped it).
    fn take_in_order(
        &mut self,
        bags: &[BagInput],
        start: &WorkerStart,
        results: mpsc::Receiver<(usize, Result<WorkerResult>)>,
        gate: &Gate,
    ) -> (usize, Result<usize>) {
        let mut waiting: BTreeMap<usize, Result<WorkerResult>> = BTreeMap::new();
        let mut taken = 0;
        for (position, input) in bags.iter().enumerate() {
            let outcome = loop {
                if let Some(r) = waiting.remove(&position) {
                    break r;
                }
                match results.recv() {
                    Ok((i, r)) => {
                        waiting.insert(i, r);
                    }
                    // Every worker gone before this bag's worker run: cannot happen (each
                    // claimed bag is sent), but if it did, the bag is replayed here.
                    Err(_) => break Err(anyhow::anyhow!("no worker run")),
                }
            };
            let step = match outcome {
                Ok(r) if self.still_matches(start, &r) => {
                    taken += 1;
                    self.commit(input, r)
                }
                // Replayed here: exactly what one-by-one does, errors included.
                _ if position == 0 => self.bag(input),
                _ => return (taken, Ok(position)),
            };
            if let Err(e) = step {
                return (taken, Err(e));
            }
            gate.advance(position + 1);
        }
        (taken, Ok(bags.len()))
    }

    /// Whether a worker run's start is the state the pipeline is in now (see [`Replay::bags`]).
    fn still_matches(&self, start: &WorkerStart, r: &WorkerResult) -> bool {
        let core = self.pipeline.core();
        let clock_ok = match (core.clock(), r.first_tick) {
            (Some(now), Some(first)) => now <= first,
            _ => true,
        };
        r.ended_between_sessions
            && core.between_sessions()
            && clock_ok
            && same_but_stamps(core.landmarks(), &start.landmarks)
            && self.router.runs_like(&start.router)
    }

    /// Takes a bag run on a worker: its maps and sessions in the order they happened, then the
    /// bag's end as [`Replay::bag`] has it.
    fn commit(&mut self, input: &BagInput, r: WorkerResult) -> Result<()> {
        self.pipeline.begin_source(&input.name)?;
        self.report.messages.add(&r.counts);
        for effect in r.steps {
            match effect {
                WorkerStep::PriorMap(map, stamp) => {
                    self.pipeline.handle_stamped_prior_map(&map, stamp)?;
                }
                WorkerStep::Session(output) => {
                    let t = Instant::now();
                    self.pipeline.take_computed_session(*output)?;
                    self.write_completed()?;
                    self.session_end_s += t.elapsed().as_secs_f64();
                }
            }
        }
        self.write_associations(r.associations)?;
        if let Some(clock) = r.last_clock {
            self.pipeline.advance_clock(clock);
        }
        self.router.take_worker_state(r.router);
        self.warnings.extend(r.warnings);
        self.report.files.extend(r.files);
        if let Some(progress) = self.options.progress {
            progress(
                self.report.messages.read,
                self.expected,
                self.started.elapsed().as_secs_f64(),
            );
        }
        self.end_bag()
    }
}

/// Where a group of worker runs starts (see [`Replay::bags`]).
struct WorkerStart {
    landmarks: Vec<LandmarkInfo>,
    router: Router,
}

/// One bag run on a worker thread: what [`Replay::commit`] takes over.
struct WorkerResult {
    steps: Vec<WorkerStep>,
    router: Router,
    counts: MessageCounts,
    files: Vec<FileReport>,
    warnings: Vec<String>,
    /// The clock at the bag's first routed message, and at its end.
    first_tick: Option<i64>,
    last_clock: Option<i64>,
    ended_between_sessions: bool,
    /// The bag's associations (`association_source: detections`), for the output bag.
    associations: Vec<crate::core::AssociatedScan>,
}

/// Runs one bag on a worker from `start` (see [`Replay::bags`]); pure but for reading the bag.
fn run_on_worker(
    input: &BagInput,
    start: &WorkerStart,
    options: &ReplayOptions,
) -> Result<WorkerResult> {
    let (mut core, _) = Core::restore(options.params.core.clone(), start.landmarks.clone(), &[])?;
    core.keep_associations(super::keeps_associations(&options.params));
    let mut sink = BagWorker::new(core);
    sink.begin_source(&input.name);
    let mut router = start.router.clone();
    router.begin_input(&mut sink)?;
    let (mut counts, mut warnings) = (MessageCounts::default(), Vec::new());
    let mut checked = BTreeSet::new();
    let mut first_tick = None;
    let mut files = Vec::new();
    read_bag(input, |event| {
        match event {
            BagEvent::Message(channel, log_time, payload, file) => {
                let mut intake = Intake {
                    router: &mut router,
                    counts: &mut counts,
                    checked: &mut checked,
                    warnings: &mut warnings,
                    time: options.time,
                };
                if let Some(tick) = intake.message(&mut sink, channel, log_time, payload, file)? {
                    first_tick.get_or_insert(tick);
                }
            }
            BagEvent::FileDone(file, report) => {
                warnings.extend(damage_warnings(file, &report));
                files.push(report);
            }
        }
        Ok(())
    })?;
    router.end_of_input(&mut sink)?;
    warnings.extend(router.take_warnings());
    sink.end_session()?;
    let last_clock = sink.core().clock();
    let ended_between_sessions = sink.core().between_sessions();
    let (steps, mut core) = sink.finish();
    Ok(WorkerResult {
        associations: core.take_associations(),
        steps,
        router,
        counts,
        files,
        warnings,
        first_tick,
        last_clock,
        ended_between_sessions,
    })
}

/// The same landmark tables but for the maps' stamps ([`LandmarkInfo::map_stamp`]): every
/// bag's map restamps the table, but nothing the core computes reads a stamp, and the
/// commit applies the bag's maps (stamps included) to the pipeline itself, so a worker run
/// that started under other stamps did exactly what the pipeline would have done.
fn same_but_stamps(a: &[LandmarkInfo], b: &[LandmarkInfo]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.id == y.id
                && x.class == y.class
                && x.position == y.position
                && x.in_latest_map == y.in_latest_map
        })
}
