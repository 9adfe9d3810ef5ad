//! Hand-written walks of the two messages every scan and pose brings, for the hot path:
//! they read the same bytes the serde derive would (a test compares them on random
//! messages) without building the message first.

use super::{CdrError, Reader};

/// What [`pose_with_covariance_stamped`] reads: the header stamp `(sec, nanosec)` and
/// frame_id, the position (x, y, z) and orientation (x, y, z, w), the 6x6 covariance.
pub type PoseWithCovarianceParts<'a> = ((i32, u32), &'a str, [f64; 3], [f64; 4], [f64; 36]);

/// What [`matched_landmarks`] reads: the header stamp `(sec, nanosec)` and frame_id, and one
/// element per match.
pub type MatchedLandmarksParts<'a, T> = ((i32, u32), &'a str, Vec<T>);

/// A `geometry_msgs/PoseWithCovarianceStamped` payload (the default pose type: one per
/// pose, tens of thousands a bag) read without building the message: [`from_slice`](super::from_slice)'s reads
/// for that type in its order (`Header`, then `Pose { Point, Quaternion }`, then
/// `float64[36]`), so the same payloads are accepted with the same values and errors
/// (checked in tests/codec.rs as [`matched_landmarks`] is).
pub fn pose_with_covariance_stamped(
    payload: &[u8],
) -> Result<PoseWithCovarianceParts<'_>, CdrError> {
    let mut r = Reader::of(payload)?;
    let (stamp, frame_id) = r.header()?;
    let f64s = |r: &mut Reader, out: &mut [f64]| -> Result<(), CdrError> {
        for v in out {
            *v = f64::from_bits(r.u64("float64")?);
        }
        Ok(())
    };
    let (mut position, mut orientation, mut covariance) = ([0.0; 3], [0.0; 4], [0.0; 36]);
    // The 43 float64s in one bounds check where they are all there (each is 8-aligned once
    // the first is); otherwise one at a time, for the error the first missing one gives.
    if let Some(words) = r.aligned_words(43) {
        let out = position
            .iter_mut()
            .chain(&mut orientation)
            .chain(&mut covariance);
        for (v, w) in out.zip(words.iter()) {
            *v = f64::from_bits(w);
        }
    } else {
        f64s(&mut r, &mut position)?;
        f64s(&mut r, &mut orientation)?;
        f64s(&mut r, &mut covariance)?;
    }
    r.end()?;
    Ok((stamp, frame_id, position, orientation, covariance))
}

/// A `map_scorer_msgs/MatchedLandmarks` payload read straight into its header stamp
/// `(sec, nanosec)` and `element(landmark_id, [x, y, z])` of each match, without building
/// the message (its frame_id String, its Vec of matches): the replay's hot path, a few
/// hundred thousand scans a bag. The reads are [`from_slice`](super::from_slice)'s for that type, in its order
/// (`Header { Time { int32, uint32 }, string }`, then `MatchedLandmark { uint64, Point {
/// float64 x3 } }[]`), so the same payloads are accepted with the same values and the same
/// errors (tests/codec.rs checks it against the generated type on random payloads).
pub fn matched_landmarks<T>(
    payload: &[u8],
    mut element: impl FnMut(u64, [f64; 3]) -> T,
) -> Result<MatchedLandmarksParts<'_, T>, CdrError> {
    let mut r = Reader::of(payload)?;
    let (stamp, frame_id) = r.header()?;
    let count = r.sequence_length()?;
    let mut out = Vec::with_capacity(count);
    // Each match is four 8-byte values, 8-aligned once the first is: all of them in one
    // bounds check where they are all there; otherwise one at a time, for the error the
    // first missing value gives. (None: no alignment is read, so none is taken.)
    let words = (count > 0)
        .then(|| count.checked_mul(4).and_then(|n| r.aligned_words(n)))
        .flatten();
    if let Some(words) = words {
        let mut values = words.iter();
        while let (Some(id), Some(x), Some(y), Some(z)) =
            (values.next(), values.next(), values.next(), values.next())
        {
            out.push(element(id, [x, y, z].map(f64::from_bits)));
        }
    } else {
        for _ in 0..count {
            let id = r.u64("uint64")?;
            let x = f64::from_bits(r.u64("float64")?);
            let y = f64::from_bits(r.u64("float64")?);
            let z = f64::from_bits(r.u64("float64")?);
            out.push(element(id, [x, y, z]));
        }
    }
    r.end()?;
    Ok((stamp, frame_id, out))
}
