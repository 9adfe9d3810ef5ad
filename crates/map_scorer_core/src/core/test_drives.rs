//! Test drives through a core: straight passes along a road, matching what they are told to.

use super::{Core, CoreOutput, Match, Pose, Scan, SessionRecord};

/// One session `session` (an hour apart from the next): 60 scans at 10 Hz along y = `y`
/// from x = 0 eastwards, each matching the landmarks `matched`; then the session's end.
/// Returns the records of the sessions it completed.
pub(crate) fn drive_past(
    core: &mut Core,
    session: i64,
    y: f64,
    matched: &[u64],
) -> Vec<SessionRecord> {
    core.set_source(format!("drive{session}"));
    let start = session * 3_600_000_000_000;
    for i in 0..60 {
        let stamp = start + i * 100_000_000;
        core.handle_pose(Pose {
            stamp,
            x: i as f64 * 0.5,
            y,
            yaw: 0.0,
            covariance: None,
        });
        let matches = matched
            .iter()
            .map(|&landmark_id| Match {
                landmark_id,
                observed: [0.0; 3],
            })
            .collect();
        core.handle_scan(Scan {
            stamp,
            matches,
            sensor: 0,
            detections: Vec::new(),
            frame_only: false,
        });
    }
    core.end_session();
    let mut records = Vec::new();
    while let Some(output) = core.poll_output() {
        if let CoreOutput::SessionCompleted(record) = output {
            records.push(record);
        }
    }
    records
}
