//! Logging: every command logs to stderr through `tracing`; the node also sends its own
//! records to `/rosout` (rcl_interfaces/msg/Log), as rclcpp nodes do, and takes its level
//! from `--ros-args --log-level`.
//!
//! [`init`] installs one global subscriber whose level filter can be changed later
//! ([`set_filter`]: the node reads `--log-level` after the subscriber exists) and whose
//! `/rosout` layer forwards records once a sink is attached ([`attach_rosout`]). Only this
//! crate's records go to `/rosout`: the DDS libraries' own logs stay on stderr, as rclcpp
//! keeps external libraries' logs off `/rosout`. The layer never blocks the code that logs:
//! records go through a bounded queue, and a full queue drops them (counted).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Mutex, OnceLock};
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{reload, EnvFilter, Layer, Registry};

/// The filter when neither RUST_LOG nor `--log-level` says otherwise.
pub const DEFAULT_FILTER: &str = "info,rustdds=warn,ros2_client=warn";

/// Records waiting for the `/rosout` publisher; more are dropped.
const ROSOUT_QUEUE: usize = 1024;

/// One record for `/rosout`.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// rcl_interfaces/msg/Log level: 10 debug, 20 info, 30 warn, 40 error.
    pub level: u8,
    /// The message, with the event's other fields after it as `name=value`.
    pub msg: String,
    /// Source file, function (the module path: Rust events do not carry the function) and
    /// line.
    pub file: String,
    /// ...
    pub function: String,
    /// ...
    pub line: u32,
    /// Wall-clock nanoseconds since the Unix epoch.
    pub stamp_ns: i64,
}

/// Records waiting for `/rosout` before it exists (the node's start-up warnings); more are
/// dropped (counted).
const EARLY_RECORDS: usize = 256;

/// Where the `/rosout` layer puts a record.
enum Sink {
    /// Nowhere: not a node.
    Off,
    /// A node starting: kept until the publisher is attached.
    Early(Vec<Record>),
    /// The publisher's queue.
    Publisher(SyncSender<Record>),
}

static FILTER: OnceLock<reload::Handle<EnvFilter, Registry>> = OnceLock::new();
static ROSOUT: Mutex<Sink> = Mutex::new(Sink::Off);
static ROSOUT_DROPPED: AtomicU64 = AtomicU64::new(0);

/// Installs the global subscriber: stderr, the reloadable filter (RUST_LOG, else
/// [`DEFAULT_FILTER`]) and the `/rosout` layer. Later calls change nothing.
pub fn init() {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let (filter, handle) = reload::Layer::new(filter);
    let installed = tracing_subscriber::registry()
        .with(filter)
        .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr))
        .with(RosoutLayer)
        .try_init();
    if installed.is_ok() {
        let _ = FILTER.set(handle);
    }
}

/// Replaces the level filter (a `tracing_subscriber` directive string).
pub fn set_filter(directives: &str) -> Result<(), String> {
    let filter = EnvFilter::try_new(directives).map_err(|e| format!("'{directives}': {e}"))?;
    match FILTER.get() {
        Some(handle) => handle.reload(filter).map_err(|e| e.to_string()),
        None => Ok(()),
    }
}

/// A ROS log level name (debug, info, warn, error, fatal; any case) as a `tracing` level.
/// `fatal` is `error`: tracing has no level above it.
pub fn ros_level(name: &str) -> Option<Level> {
    match name.to_ascii_lowercase().as_str() {
        "debug" => Some(Level::DEBUG),
        "info" => Some(Level::INFO),
        "warn" | "warning" => Some(Level::WARN),
        "error" | "fatal" => Some(Level::ERROR),
        _ => None,
    }
}

/// The filter that gives this crate's records `level` and keeps the DDS libraries at warn
/// (their debug output is a firehose and rclcpp's `--log-level` does not reach them either).
pub fn filter_for(level: Level) -> String {
    // tracing orders levels by verbosity: DEBUG > INFO > WARN.
    let others = if level > Level::INFO {
        Level::INFO
    } else {
        level
    };
    format!(
        "{},map_scorer={},rustdds=warn,ros2_client=warn",
        others.as_str().to_ascii_lowercase(),
        level.as_str().to_ascii_lowercase()
    )
}

/// Keeps this crate's records from now on for `/rosout`, until [`attach_rosout`]: a node's
/// start-up warnings (its arguments, its parameters) are logged before its publisher exists.
pub fn hold_rosout() {
    let mut sink = ROSOUT.lock().unwrap_or_else(|e| e.into_inner());
    if matches!(*sink, Sink::Off) {
        *sink = Sink::Early(Vec::new());
    }
}

/// Starts sending this crate's records to `/rosout`: returns the queue the publisher takes
/// them from, holding first the records kept since [`hold_rosout`].
pub fn attach_rosout() -> Receiver<Record> {
    let (tx, rx) = std::sync::mpsc::sync_channel(ROSOUT_QUEUE + EARLY_RECORDS);
    let mut sink = ROSOUT.lock().unwrap_or_else(|e| e.into_inner());
    if let Sink::Early(records) = std::mem::replace(&mut *sink, Sink::Off) {
        for record in records {
            let _ = tx.try_send(record);
        }
    }
    *sink = Sink::Publisher(tx);
    rx
}

/// Stops sending to `/rosout` (the publisher's queue closes once drained).
pub fn detach_rosout() {
    *ROSOUT.lock().unwrap_or_else(|e| e.into_inner()) = Sink::Off;
}

/// Records dropped because the `/rosout` queue was full.
pub fn rosout_dropped() -> u64 {
    ROSOUT_DROPPED.load(Ordering::Relaxed)
}

/// rcl_interfaces/msg/Log's level for a tracing level.
pub fn log_level(level: &Level) -> u8 {
    match *level {
        Level::TRACE | Level::DEBUG => 10,
        Level::INFO => 20,
        Level::WARN => 30,
        Level::ERROR => 40,
    }
}

/// Forwards this crate's events to the attached `/rosout` sink.
struct RosoutLayer;

impl<S: Subscriber> Layer<S> for RosoutLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        if !meta.target().starts_with("map_scorer") {
            return;
        }
        let mut sink = ROSOUT.lock().unwrap_or_else(|e| e.into_inner());
        if matches!(*sink, Sink::Off) {
            return;
        }
        let mut text = MessageText::default();
        event.record(&mut text);
        let record = Record {
            level: log_level(meta.level()),
            msg: text.0,
            file: meta.file().unwrap_or("").to_string(),
            function: meta.module_path().unwrap_or("").to_string(),
            line: meta.line().unwrap_or(0),
            stamp_ns: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as i64),
        };
        let kept = match &mut *sink {
            Sink::Off => true,
            Sink::Early(records) if records.len() < EARLY_RECORDS => {
                records.push(record);
                true
            }
            Sink::Early(_) => false,
            Sink::Publisher(tx) => !matches!(tx.try_send(record), Err(TrySendError::Full(_))),
        };
        if !kept {
            ROSOUT_DROPPED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The event's `message` first, then its other fields as `name=value`.
#[derive(Default)]
struct MessageText(String);

impl Visit for MessageText {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        use std::fmt::Write;
        if field.name() == "message" {
            let rest = std::mem::take(&mut self.0);
            let _ = write!(self.0, "{value:?}");
            if !rest.is_empty() {
                self.0.push(' ');
                self.0.push_str(&rest);
            }
        } else {
            if !self.0.is_empty() {
                self.0.push(' ');
            }
            let _ = write!(self.0, "{}={value:?}", field.name());
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.record_debug(field, &format_args!("{value}"));
        } else {
            self.record_debug(field, &value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_level_names_map_to_tracing_levels() {
        assert_eq!(ros_level("DEBUG"), Some(Level::DEBUG));
        assert_eq!(ros_level("Warn"), Some(Level::WARN));
        assert_eq!(ros_level("fatal"), Some(Level::ERROR));
        assert_eq!(ros_level("verbose"), None);
        assert_eq!(
            filter_for(Level::DEBUG),
            "info,map_scorer=debug,rustdds=warn,ros2_client=warn"
        );
        assert_eq!(
            filter_for(Level::WARN),
            "warn,map_scorer=warn,rustdds=warn,ros2_client=warn"
        );
        assert!(EnvFilter::try_new(filter_for(Level::ERROR)).is_ok());
        assert_eq!(log_level(&Level::WARN), 30);
    }

    #[test]
    fn the_rosout_layer_sends_this_crates_records_with_their_source() {
        // A local subscriber: the global one belongs to the binary.
        let subscriber = tracing_subscriber::registry().with(RosoutLayer);
        hold_rosout();
        let rx = tracing::subscriber::with_default(subscriber, || {
            tracing::error!("before the publisher");
            let rx = attach_rosout();
            tracing::warn!(count = 3, "a warning");
            tracing::info!(target: "rustdds::x", "not ours");
            rx
        });
        detach_rosout();
        let records: Vec<Record> = rx.try_iter().collect();
        assert_eq!(records.len(), 2, "{records:?}");
        assert_eq!(
            (records[0].level, records[0].msg.as_str()),
            (40, "before the publisher")
        );
        let r = &records[1];
        assert_eq!(r.level, 30);
        assert_eq!(r.msg, "a warning count=3");
        assert!(r.file.ends_with("logging.rs"), "{}", r.file);
        assert_eq!(r.function, "map_scorer::logging::tests");
        assert!(r.line > 0 && r.stamp_ns > 0);
    }
}
