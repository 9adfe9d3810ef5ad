//! `/rosout`: the node's own log records as rcl_interfaces/msg/Log, with its logger name
//! (rclcpp's: `robot1.map_scorer`), level, file, function (the module path) and line, on
//! ROS's `/rosout` QoS (reliable, transient local). stderr keeps every record too.

use crate::logging::{self, Record};
use anyhow::Result;
use ros2_client::log::Log;
use ros2_client::{Context, Node};
use std::thread::JoinHandle;

/// The thread that publishes the records [`logging`] queues for `/rosout`.
pub struct Rosout {
    thread: JoinHandle<()>,
}

/// Starts publishing this crate's log records on `/rosout` under `logger`.
pub fn spawn(node: &mut Node, context: &Context, logger: String) -> Result<Rosout> {
    let publisher = node.create_publisher::<Log>(&context.get_rosout_topic(), None)?;
    let records = logging::attach_rosout();
    let thread = std::thread::Builder::new()
        .name("map_scorer-rosout".into())
        .spawn(move || {
            for record in records {
                // A failed write is not logged: that record would come straight back here.
                let _ = publisher.publish(log_message(&logger, record));
            }
        })?;
    Ok(Rosout { thread })
}

impl Rosout {
    /// Stops sending records and waits until those queued are written.
    pub fn stop(self) {
        logging::detach_rosout();
        let _ = self.thread.join();
        let dropped = logging::rosout_dropped();
        if dropped > 0 {
            tracing::warn!("{dropped} log records did not reach /rosout (its queue was full)");
        }
    }
}

fn log_message(logger: &str, r: Record) -> Log {
    Log {
        stamp: ros2_client::builtin_interfaces::Time::from_nanos(r.stamp_ns),
        level: r.level,
        name: logger.to_string(),
        msg: r.msg,
        file: r.file,
        function: r.function,
        line: r.line,
    }
}
