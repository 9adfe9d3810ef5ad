//! A session's sightings (`core/candidates.rs`) in the record's bit codes, exactly: the
//! frames as deltas from the frame before (stamp, position, heading: a vehicle moves a few
//! centimetres between frames, so each is a handful of bits), the left-over detections as
//! offsets from their frame's vehicle position (within the sensor's range) and gaps between
//! frame indices. Mounts are f64 bit patterns (a few per session). The record embeds it in
//! its own bit stream; the snapshot stores each session's as bytes.

use super::bits::{Adaptive, BitError, BitReader, BitWriter};
use crate::core::candidates::{Sighting, SightingFrame, Sightings, YAW_QUANTA_PER_TURN};
use crate::core::LandmarkClass;

/// The adaptive states of the sightings' fields.
#[derive(Debug, Default)]
pub(super) struct SightingContexts {
    stamp: Adaptive,
    position: [Adaptive; 2],
    yaw: Adaptive,
    sensor: Adaptive,
    frame_gap: Adaptive,
    offset: [Adaptive; 2],
}

/// The shorter way round from heading `a` to heading `b`, in quanta.
fn yaw_step(a: u32, b: u32) -> i64 {
    let turn = YAW_QUANTA_PER_TURN as i64;
    let d = (b as i64 - a as i64).rem_euclid(turn);
    if d > turn / 2 {
        d - turn
    } else {
        d
    }
}

pub(super) fn put(w: &mut BitWriter, c: &mut SightingContexts, s: &Sightings) {
    w.gamma(s.mounts.len() as u64);
    for m in &s.mounts {
        for v in m {
            w.put(v.to_bits(), 64);
        }
    }
    w.gamma(s.frames.len() as u64);
    let mut prev = SightingFrame {
        stamp: s.frames.first().map_or(0, |f| f.stamp),
        x: 0,
        y: 0,
        yaw: 0,
        sensor: 0,
    };
    if let Some(f) = s.frames.first() {
        w.put(f.stamp as u64, 64);
    }
    for f in &s.frames {
        w.rice_signed(&mut c.stamp, f.stamp.wrapping_sub(prev.stamp));
        w.rice_signed(&mut c.position[0], f.x.wrapping_sub(prev.x));
        w.rice_signed(&mut c.position[1], f.y.wrapping_sub(prev.y));
        w.rice_signed(&mut c.yaw, yaw_step(prev.yaw, f.yaw));
        w.rice(&mut c.sensor, f.sensor as u64);
        prev = *f;
    }
    w.gamma(s.detections.len() as u64);
    let mut prev_frame = 0u32;
    for d in &s.detections {
        w.rice(&mut c.frame_gap, d.frame.wrapping_sub(prev_frame) as u64);
        prev_frame = d.frame;
        w.put(d.class.code() as u64, 2);
        let f = s.frames.get(d.frame as usize);
        w.rice_signed(&mut c.offset[0], d.x.wrapping_sub(f.map_or(0, |f| f.x)));
        w.rice_signed(&mut c.offset[1], d.y.wrapping_sub(f.map_or(0, |f| f.y)));
    }
}

pub(super) fn get(r: &mut BitReader, c: &mut SightingContexts) -> Result<Sightings, BitError> {
    let mounts_len = r.count("mount count")?;
    let mut mounts = Vec::with_capacity(mounts_len.min(1 << 16));
    for _ in 0..mounts_len {
        let mut m = [0.0; 3];
        for v in &mut m {
            *v = f64::from_bits(r.get(64)?);
        }
        mounts.push(m);
    }
    let frames_len = r.count("frame count")?;
    let mut frames = Vec::with_capacity(frames_len.min(1 << 20));
    let mut prev = SightingFrame {
        stamp: 0,
        x: 0,
        y: 0,
        yaw: 0,
        sensor: 0,
    };
    if frames_len > 0 {
        prev.stamp = r.get(64)? as i64;
    }
    for _ in 0..frames_len {
        let stamp = prev.stamp.wrapping_add(r.rice_signed(&mut c.stamp)?);
        let x = prev.x.wrapping_add(r.rice_signed(&mut c.position[0])?);
        let y = prev.y.wrapping_add(r.rice_signed(&mut c.position[1])?);
        let yaw = (prev.yaw as i64 + r.rice_signed(&mut c.yaw)?)
            .rem_euclid(YAW_QUANTA_PER_TURN as i64) as u32;
        let sensor =
            u16::try_from(r.rice(&mut c.sensor)?).map_err(|_| BitError::Invalid("frame sensor"))?;
        prev = SightingFrame {
            stamp,
            x,
            y,
            yaw,
            sensor,
        };
        frames.push(prev);
    }
    let detections_len = r.count("sighting count")?;
    let mut detections = Vec::with_capacity(detections_len.min(1 << 20));
    let mut prev_frame = 0u32;
    for _ in 0..detections_len {
        let frame = u32::try_from(prev_frame as u64 + r.rice(&mut c.frame_gap)?)
            .map_err(|_| BitError::Invalid("sighting frame"))?;
        prev_frame = frame;
        let class = LandmarkClass::from_code(r.get(2)? as u8);
        let f = frames
            .get(frame as usize)
            .ok_or(BitError::Invalid("sighting of a frame not recorded"))?;
        let x = f.x.wrapping_add(r.rice_signed(&mut c.offset[0])?);
        let y = f.y.wrapping_add(r.rice_signed(&mut c.offset[1])?);
        detections.push(Sighting { frame, class, x, y });
    }
    Ok(Sightings {
        mounts,
        frames,
        detections,
    })
}

/// One session's sightings as bytes of their own (the snapshot's).
pub(super) fn to_bytes(s: &Sightings) -> Vec<u8> {
    let mut w = BitWriter::new();
    put(&mut w, &mut SightingContexts::default(), s);
    w.finish()
}

/// The sightings of [`to_bytes`].
pub(super) fn from_bytes(bytes: &[u8]) -> Result<Sightings, BitError> {
    let mut r = BitReader::new(bytes);
    let s = get(&mut r, &mut SightingContexts::default())?;
    if r.remaining() > 7 {
        return Err(BitError::Invalid("trailing data after the sightings"));
    }
    Ok(s)
}
