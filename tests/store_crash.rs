//! The state store under violence: a writer killed with SIGKILL at random instants (mid
//! session, mid write), a disk that fills up, a file system that turns read-only. A completed
//! session is never lost, and the store always opens afterwards.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn writer() -> PathBuf {
    // Cargo builds the examples along with the tests.
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_map_scorer"));
    bin.parent().unwrap().join("examples/state_writer")
}

/// The parameters the writer records (its defaults).
fn defaults() -> map_scorer::store::RecordedParams {
    map_scorer::store::RecordedParams::from_core(&map_scorer::core::CoreParams::default())
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_crash_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Checks the store at `dir` opens, and that it holds sessions 0..n in order with
/// `acknowledged <= n <= acknowledged + 1`.
fn check_store(dir: &Path, acknowledged: usize) -> (usize, bool) {
    let (store, report) = map_scorer::store::StateStore::open(dir, &defaults())
        .expect("the store opens after a kill");
    let sessions = store.sessions().expect("every stored session reads");
    assert!(
        sessions.len() >= acknowledged && sessions.len() <= acknowledged + 1,
        "{} sessions stored, {acknowledged} acknowledged",
        sessions.len()
    );
    for (i, s) in sessions.iter().enumerate() {
        assert_eq!(
            s.id.first_stamp,
            i as i64 * 1_000_000_000_000,
            "session {i}"
        );
        assert_eq!(s.counts.poses_used, 1000, "session {i} is whole");
    }
    let landmarks = store.landmarks().unwrap().unwrap_or_default();
    let (core, skipped) =
        map_scorer::core::Core::restore(Default::default(), landmarks, &sessions).unwrap();
    assert_eq!(skipped, 0);
    assert_eq!(core.session_count() as usize, sessions.len());
    // The writer's snapshot, whole or not there (a kill mid-write leaves the old one), is
    // the full restore whenever it is used.
    let (from_snapshot, warnings) =
        map_scorer::pipeline::restore_stored(&Default::default(), &store, false).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(
        from_snapshot.completed_sessions(),
        core.completed_sessions()
    );
    assert_eq!(from_snapshot.totals(), core.totals());
    (sessions.len(), report.removed_partial_writes > 0)
}

#[test]
fn sigkill_at_random_instants_never_loses_a_completed_session() {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut partial_writes_seen = 0;
    let mut total_acknowledged = 0;
    for trial in 0..24 {
        let dir = temp_dir(&format!("kill{trial}"));
        let mut child = Command::new(writer())
            .args([dir.to_str().unwrap(), "30", "3000"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("examples/state_writer is built with the tests");
        let stdout = child.stdout.take().unwrap();
        let reader = std::thread::spawn(move || {
            BufReader::new(stdout)
                .lines()
                .map_while(Result::ok)
                .filter(|l| l.starts_with("committed "))
                .count()
        });
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        // Sessions take ~0.2 s each in a debug build: kill somewhere in the first few.
        let delay = Duration::from_millis(20 + state % 1500);
        let start = Instant::now();
        while start.elapsed() < delay {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        child.kill().ok(); // SIGKILL
        child.wait().unwrap();
        let acknowledged = reader.join().unwrap();
        let (stored, partial) = check_store(&dir, acknowledged);
        partial_writes_seen += partial as usize;
        total_acknowledged += acknowledged;
        // And the writer resumes on top of what survived.
        let status = Command::new(writer())
            .args([dir.to_str().unwrap(), "2", "3000"])
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        let (store, report) = map_scorer::store::StateStore::open(&dir, &defaults()).unwrap();
        assert!(report.interrupted.is_none());
        assert_eq!(
            store.sessions().unwrap().len(),
            stored + 2,
            "resumed on top"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
    eprintln!(
        "24 kills: {total_acknowledged} sessions acknowledged in all, {partial_writes_seen} kills landed mid-write"
    );
}

/// Runs `script` in a private mount namespace. Needs root (the test command runs as root):
/// elsewhere the test fails, saying so, rather than passing without having tested.
fn in_mount_namespace(script: &str, args: &[&str]) -> std::process::Output {
    let probe = Command::new("unshare")
        .args(["-m", "true"])
        .output()
        .expect("unshare (util-linux) runs");
    assert!(
        probe.status.success(),
        "cannot make a mount namespace here (this test mounts a 1 MB tmpfs: run it as root, \
         as scripts/test.sh does): {}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let mut command = Command::new("unshare");
    command.args(["-m", "sh", "-c", script, "sh"]).args(args);
    command.output().unwrap()
}

#[test]
fn a_full_disk_and_a_read_only_disk_are_clear_errors_that_keep_the_old_state() {
    let dir = temp_dir("full");
    std::fs::create_dir_all(&dir).unwrap();
    let bin = env!("CARGO_BIN_EXE_map_scorer");
    // 1 MB holds the landmark table (~250 KB) and two sessions of ~330 KB, not more.
    let script = r#"
        mount -t tmpfs -o size=1m tmpfs "$1" || exit 90
        "$2" "$1" 10 3000; echo "full-exit=$?"
        "$3" state inspect "$1"; echo "inspect-exit=$?"
        mount -o remount,ro "$1" || exit 91
        "$2" "$1" 1 3000; echo "ro-exit=$?"
        "$3" state inspect "$1"; echo "inspect-ro-exit=$?"
    "#;
    let output = in_mount_namespace(
        script,
        &[dir.to_str().unwrap(), writer().to_str().unwrap(), bin],
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    // 90: the tmpfs could not be mounted, 91: not remounted read-only; otherwise the
    // script's status is its last echo's.
    assert_eq!(
        output.status.code(),
        Some(0),
        "the script stopped early (90: no tmpfs, 91: no read-only remount)\n{stdout}\n{stderr}"
    );
    let committed = stdout
        .lines()
        .filter(|l| l.starts_with("committed "))
        .count();
    assert!(
        (1..10).contains(&committed),
        "{committed} sessions fit\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("full-exit=1"), "{stdout}");
    assert!(stderr.contains("No space left on device"), "{stderr}");
    assert!(
        stdout.contains(&format!("sessions: {committed}\n")),
        "{stdout}"
    );
    assert!(stdout.contains("inspect-exit=0"), "{stdout}");
    assert!(stdout.contains("ro-exit=1"), "{stdout}");
    assert!(stderr.contains("Read-only file system"), "{stderr}");
    assert!(stdout.contains("inspect-ro-exit=0"), "{stdout}");
    assert_eq!(
        stdout.matches(&format!("sessions: {committed}\n")).count(),
        2,
        "{stdout}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
