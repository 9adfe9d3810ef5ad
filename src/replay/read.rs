//! Reading a bag for a replay: every file's messages in order, each routed into an event
//! sink (the pipeline, or a worker's core) with the bag's log time as the adapter clock,
//! and what the files' damage means for the user.

use super::{MessageCounts, TimeSource};
use crate::bag::reader::{read_file, ChannelInfo, FileReport, ReadError};
use crate::bag::BagInput;
use crate::pipeline::EventSink;
use crate::router::{Input, Router};
use anyhow::{bail, Result};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// What reading a bag yields, in order.
pub(super) enum BagEvent<'a> {
    /// One message: its channel, log time, payload and file.
    Message(&'a ChannelInfo, u64, &'a [u8], &'a Path),
    /// A file read to its end (or to its damage).
    FileDone(&'a Path, FileReport),
}

/// Reads every file of a bag, handing each message and then each file's report to
/// `on_event`; an error it returns stops the read and is returned.
pub(super) fn read_bag(
    input: &BagInput,
    mut on_event: impl FnMut(BagEvent) -> Result<()>,
) -> Result<()> {
    for file in &input.files {
        let mut failure: Option<anyhow::Error> = None;
        let read = read_file(file, |channel, log_time, payload| {
            on_event(BagEvent::Message(channel, log_time, payload, file)).map_err(|e| {
                let message = format!("{e:#}");
                failure = Some(e);
                message
            })
        });
        if let Some(e) = failure {
            return Err(e);
        }
        match read {
            Ok(report) => on_event(BagEvent::FileDone(file, report))?,
            Err(ReadError::Rejected(message)) => bail!(message),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// What a file's damage means for the user.
pub(super) fn damage_warnings(file: &Path, file_report: &FileReport) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(cut) = &file_report.cut_short {
        warnings.push(format!(
            "{} ends early ({cut}): recovered the {} messages before the damage",
            file.display(),
            file_report.messages
        ));
    }
    if file_report.corrupt_chunks > 0 {
        warnings.push(format!(
            "{}: skipped {} corrupt chunk(s), {} message(s) lost",
            file.display(),
            file_report.corrupt_chunks,
            file_report.lost_messages
        ));
    }
    warnings
}

/// What routing a bag's messages into a sink takes besides the sink.
pub(super) struct Intake<'a> {
    pub(super) router: &'a mut Router,
    pub(super) counts: &'a mut MessageCounts,
    pub(super) checked: &'a mut BTreeSet<String>,
    pub(super) warnings: &'a mut Vec<String>,
    pub(super) time: TimeSource,
}

impl Intake<'_> {
    /// One message of a bag: routed, fed to the sink with the bag's log time as the
    /// adapter clock (what the recorder saw is what a node beside it would have seen).
    /// Returns the clock it ticked to (None: not one of our topics).
    pub(super) fn message(
        &mut self,
        sink: &mut impl EventSink,
        channel: &ChannelInfo,
        log_time: u64,
        payload: &[u8],
        file: &Path,
    ) -> Result<Option<i64>> {
        self.counts.read += 1;
        let topic = channel.topic.as_str();
        let Some(kind) = self.router.input_of(topic) else {
            self.counts.ignored += 1;
            return Ok(None);
        };
        if !self.checked.contains(topic) {
            let expected = self.router.expected_type(kind);
            let found = channel.type_name.replacen("/msg/", "/", 1);
            if found != expected.replacen("/msg/", "/", 1) {
                bail!(
                    "{}: topic {topic} carries {}, but {expected} is expected (see pose_type and the topic parameters)",
                    file.display(),
                    channel.type_name
                );
            }
            self.checked.insert(topic.to_string());
        }
        let mut input = self.router.decode(kind, payload);
        if self.time == TimeSource::Log {
            match &mut input {
                Input::Pose(p) => p.pose.stamp = log_time as i64,
                Input::Scan(s) => s.scan.stamp = log_time as i64,
                Input::Transforms { transforms, .. } => transforms
                    .iter_mut()
                    .for_each(|t| t.stamp = log_time as i64),
                _ => {}
            }
        }
        match &input {
            Input::Undecodable(_) => self.counts.failed += 1,
            _ => self.counts.decoded += 1,
        }
        sink.handle_tick(log_time as i64)?;
        self.router.handle(sink, input)?;
        self.warnings.extend(self.router.take_warnings());
        Ok(Some(log_time as i64))
    }
}

/// A read-only map of a file (bags can be far larger than memory).
pub(super) fn map_file(path: &Path) -> Option<memmap2::Mmap> {
    let file = std::fs::File::open(path).ok()?;
    // SAFETY: read-only, local to the caller; a file changed underneath reads as damage.
    unsafe { memmap2::Mmap::map(&file) }.ok()
}

pub(super) fn first_log_time(files: &[PathBuf]) -> Option<u64> {
    let file = files.first()?;
    let map = map_file(file)?;
    if let Ok(Some(summary)) = mcap::Summary::read(&map) {
        if let Some(stats) = summary.stats {
            return Some(stats.message_start_time);
        }
    }
    let mut first = None;
    let _ = read_file(file, |_, log_time, _| {
        first = Some(log_time);
        Err("stop".into())
    });
    first
}

pub(super) fn message_count(file: &Path) -> Option<u64> {
    let map = map_file(file)?;
    mcap::Summary::read(&map)
        .ok()??
        .stats
        .map(|s| s.message_count)
}
