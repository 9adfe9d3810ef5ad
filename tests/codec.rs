//! The CDR codec on its own: hand-checked byte layouts, every error path, and properties over
//! arbitrary values of every type (round trip, no panic on any input, and the same bytes as
//! rustdds' codec, which ros2-client uses on the wire).

mod common;

use common::arbitrary::{arbitrary, Rng};
use common::canonical::to_canonical;
use map_scorer::msgs::cdr::{self, CdrError, Endianness};
use map_scorer::msgs::{
    builtin_interfaces, geometry_msgs, map_scorer_msgs, nav_msgs, std_msgs, std_srvs,
    visit_all_types, RosMessage, TypeVisitor,
};
use proptest::prelude::*;

fn header(sec: i32, nanosec: u32, frame: &str) -> std_msgs::Header {
    std_msgs::Header {
        stamp: builtin_interfaces::Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

#[test]
fn header_layout_by_hand() {
    let bytes = header(1, 2, "map").to_cdr();
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // CDR_LE, no options
        1, 0, 0, 0,             // sec
        2, 0, 0, 0,             // nanosec
        4, 0, 0, 0,             // string length including the NUL
        b'm', b'a', b'p', 0,
    ];
    assert_eq!(bytes, expected);
}

#[test]
fn float64_after_string_is_aligned_to_eight_from_the_body_start() {
    // PoseStamped: header (sec, nanosec, "ab" = 4+3 bytes -> body offset 15), then f64 x at 16.
    let msg = geometry_msgs::PoseStamped {
        header: header(0, 0, "ab"),
        pose: geometry_msgs::Pose {
            position: geometry_msgs::Point {
                x: 1.5,
                y: 0.0,
                z: 0.0,
            },
            ..Default::default()
        },
    };
    let bytes = msg.to_cdr();
    // body: 0..4 sec, 4..8 nanosec, 8..12 len=3, 12..15 "ab\0", 15 pad, 16..24 x
    assert_eq!(&bytes[4 + 8..4 + 12], &3u32.to_le_bytes());
    assert_eq!(bytes[4 + 15], 0, "one padding byte");
    assert_eq!(&bytes[4 + 16..4 + 24], &1.5f64.to_le_bytes());
    // Quaternion w defaults to 1 as its .msg says.
    assert_eq!(msg.pose.orientation.w, 1.0);
    assert_eq!(bytes.len(), 4 + 16 + 7 * 8);
}

#[test]
fn fixed_array_has_no_length_prefix_and_sequences_do() {
    let mut pose = geometry_msgs::PoseWithCovariance::default();
    pose.covariance[0] = 2.0;
    pose.covariance[35] = -3.0;
    let bytes = pose.to_cdr();
    assert_eq!(bytes.len(), 4 + 7 * 8 + 36 * 8);
    assert_eq!(&bytes[4 + 56..4 + 64], &2.0f64.to_le_bytes());
    assert_eq!(&bytes[bytes.len() - 8..], &(-3.0f64).to_le_bytes());

    let map = map_scorer_msgs::LandmarkMap {
        header: header(0, 0, ""),
        landmarks: vec![map_scorer_msgs::Landmark::default(); 2],
        part: 1,
        parts: 3,
    };
    let bytes = map.to_cdr();
    // header: 4+4+4+1 = 13 -> count aligned at 16
    assert_eq!(&bytes[4 + 16..4 + 20], &2u32.to_le_bytes());
    // part and parts close the message.
    assert_eq!(
        &bytes[bytes.len() - 8..bytes.len() - 4],
        &1u32.to_le_bytes()
    );
    assert_eq!(&bytes[bytes.len() - 4..], &3u32.to_le_bytes());
    assert_eq!(map_scorer_msgs::LandmarkMap::from_cdr(&bytes).unwrap(), map);
}

#[test]
fn empty_message_carries_one_byte() {
    let bytes = std_srvs::TriggerRequest::default().to_cdr();
    assert_eq!(bytes, [0, 1, 0, 0, 0]);
}

#[test]
fn big_endian_payloads_decode() {
    let msg = header(-7, 123_456_789, "base_link");
    let be = cdr::to_vec_with(&msg, Endianness::Big).unwrap();
    assert_eq!(&be[..4], &[0, 0, 0, 0]);
    assert_eq!(&be[4..8], &(-7i32).to_be_bytes());
    assert_eq!(std_msgs::Header::from_cdr(&be).unwrap(), msg);
    // And by hand, independently of our writer: a Point in CDR_BE.
    let mut raw = vec![0u8, 0, 0, 0];
    for v in [1.0f64, -2.0, 0.5] {
        raw.extend_from_slice(&v.to_be_bytes());
    }
    let p = geometry_msgs::Point::from_cdr(&raw).unwrap();
    assert_eq!((p.x, p.y, p.z), (1.0, -2.0, 0.5));
}

#[test]
fn option_bytes_and_up_to_three_padding_bytes_are_ignored() {
    let msg = header(3, 4, "odom");
    let mut bytes = msg.to_cdr();
    bytes[2] = 0x00;
    bytes[3] = 0x03; // Fast CDR: "3 bytes of padding at the end"
    bytes.extend_from_slice(&[0, 0, 0]);
    assert_eq!(std_msgs::Header::from_cdr(&bytes).unwrap(), msg);
    bytes.push(0);
    assert_eq!(
        std_msgs::Header::from_cdr(&bytes),
        Err(CdrError::TrailingBytes { count: 4 })
    );
}

#[test]
fn fast_cdrs_size_estimate_after_empty_sequences_is_padding_too() {
    // rclpy's PruneMap request with empty keep_ids, drop_ids, accept_ids and reject_ids:
    // Fast CDR's length is its size estimate, which aligns to 8 after each empty uint64[]'s
    // count; the data ends earlier (measured on Jazzy and Kilted). Up to 7 per empty
    // sequence, plus the rounding to 4, is padding (31 bytes here); more is not.
    let request = map_scorer_msgs::PruneMapRequest {
        mode: 3,
        clear_pins: true,
        ..Default::default()
    };
    let mut bytes = request.to_cdr();
    bytes.extend_from_slice(&[0; 8]);
    assert_eq!(
        map_scorer_msgs::PruneMapRequest::from_cdr(&bytes).unwrap(),
        request
    );
    bytes.extend_from_slice(&[0; 23]);
    assert_eq!(
        map_scorer_msgs::PruneMapRequest::from_cdr(&bytes).unwrap(),
        request
    );
    bytes.push(0);
    assert_eq!(
        map_scorer_msgs::PruneMapRequest::from_cdr(&bytes),
        Err(CdrError::TrailingBytes { count: 32 })
    );
    let pinned = map_scorer_msgs::PruneMapRequest {
        keep_ids: vec![1, 2],
        drop_ids: vec![3],
        accept_ids: vec![1 << 52],
        reject_ids: vec![(1 << 52) + 1],
        ..Default::default()
    };
    let mut bytes = pinned.to_cdr();
    bytes.extend_from_slice(&[0; 8]);
    assert_eq!(
        map_scorer_msgs::PruneMapRequest::from_cdr(&bytes),
        Err(CdrError::TrailingBytes { count: 8 }),
        "no empty sequence: no allowance beyond 3"
    );
}

#[test]
fn short_payloads_are_errors() {
    assert_eq!(
        geometry_msgs::Point::from_cdr(&[0, 1]),
        Err(CdrError::NoHeader { len: 2 })
    );
    let bytes = geometry_msgs::Point::default().to_cdr();
    let err = geometry_msgs::Point::from_cdr(&bytes[..bytes.len() - 1]).unwrap_err();
    assert!(
        matches!(
            err,
            CdrError::Truncated {
                what: "float64",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("float64"), "{err}");
}

#[test]
fn unknown_representation_is_an_error() {
    let mut bytes = geometry_msgs::Point::default().to_cdr();
    bytes[1] = 0x03; // PL_CDR_LE
    assert_eq!(
        geometry_msgs::Point::from_cdr(&bytes),
        Err(CdrError::UnknownRepresentation { id: 0x0003 })
    );
    bytes[0] = 0x00;
    bytes[1] = 0x07; // XCDR2 LE
    assert!(geometry_msgs::Point::from_cdr(&bytes).is_err());
}

#[test]
fn lengths_past_the_end_are_errors_not_allocations() {
    // A MarkerArray claiming 4 billion markers in 8 bytes.
    let bytes = [0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff];
    let err = map_scorer::msgs::visualization_msgs::MarkerArray::from_cdr(&bytes).unwrap_err();
    assert!(
        matches!(
            err,
            CdrError::LengthPastEnd {
                length: 4294967295,
                remaining: 0,
                ..
            }
        ),
        "{err}"
    );
    // A string claiming more bytes than there are.
    let mut bytes = header(0, 0, "map").to_cdr();
    bytes[12] = 200;
    let err = std_msgs::Header::from_cdr(&bytes).unwrap_err();
    assert!(
        matches!(
            err,
            CdrError::LengthPastEnd {
                what: "string length",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn invalid_utf8_and_missing_nul_are_errors() {
    let mut bytes = header(0, 0, "map").to_cdr();
    bytes[16] = 0xff;
    assert_eq!(
        std_msgs::Header::from_cdr(&bytes),
        Err(CdrError::InvalidUtf8 { offset: 16 })
    );
    let mut bytes = header(0, 0, "map").to_cdr();
    let last = bytes.len() - 1;
    bytes[last] = b'x';
    assert_eq!(
        std_msgs::Header::from_cdr(&bytes),
        Err(CdrError::MissingNul { offset: 16 })
    );
}

#[test]
fn bool_other_than_zero_or_one_is_an_error() {
    let mut bytes = std_srvs::TriggerResponse {
        success: true,
        message: String::new(),
    }
    .to_cdr();
    bytes[4] = 2;
    assert_eq!(
        std_srvs::TriggerResponse::from_cdr(&bytes),
        Err(CdrError::InvalidBool {
            offset: 4,
            value: 2
        })
    );
}

#[test]
fn decoding_as_the_wrong_type_is_an_error() {
    let odom = nav_msgs::Odometry::default().to_cdr();
    assert!(geometry_msgs::Point::from_cdr(&odom).is_err());
}

#[test]
fn zero_length_string_reads_as_empty() {
    // Some DDS vendors write an empty string as length 0 with no NUL.
    let bytes = [0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    assert_eq!(std_msgs::Header::from_cdr(&bytes).unwrap().frame_id, "");
}

/// What happened to one arbitrary value on its way through the codec.
struct Outcome {
    bytes: Vec<u8>,
    roundtrip_equal: bool,
    reencoded_equal: bool,
    rustdds_equal: bool,
    prefixes_all_fail: bool,
}

fn outcome<T: RosMessage>(seed: u64) -> Outcome {
    let value: T = arbitrary(seed);
    let bytes = value.to_cdr();
    let back = T::from_cdr(&bytes).expect("our own encoding decodes");
    let rustdds = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(&value).unwrap();
    Outcome {
        roundtrip_equal: to_canonical(&back) == to_canonical(&value),
        reencoded_equal: back.to_cdr() == bytes,
        rustdds_equal: rustdds == bytes[4..],
        prefixes_all_fail: (0..bytes.len()).all(|n| T::from_cdr(&bytes[..n]).is_err()),
        bytes,
    }
}

#[test]
fn every_type_round_trips_and_matches_rustdds_bytes() {
    struct Each;
    impl TypeVisitor for Each {
        fn visit<T: RosMessage>(&mut self) {
            let name = T::ROS_NAME;
            for seed in 0..40 {
                let o = outcome::<T>(seed);
                assert!(o.roundtrip_equal, "{name} seed {seed}: value changed");
                assert!(o.reencoded_equal, "{name} seed {seed}: bytes changed");
                assert!(
                    o.rustdds_equal,
                    "{name} seed {seed}: rustdds' CDR differs from ours"
                );
                assert!(
                    o.prefixes_all_fail,
                    "{name} seed {seed}: a cut payload decoded"
                );
                assert!(o.bytes.len() >= 5);
            }
        }
    }
    visit_all_types(&mut Each);
}

/// Decodes `bytes` as every type; the point is that none of it panics.
fn decode_as_every_type(bytes: &[u8]) {
    struct Decode<'a>(&'a [u8]);
    impl TypeVisitor for Decode<'_> {
        fn visit<T: RosMessage>(&mut self) {
            if let Ok(v) = T::from_cdr(self.0) {
                // Whatever decodes must encode back to a prefix-equivalent payload.
                let again = T::from_cdr(&v.to_cdr()).expect("re-encoded value decodes");
                assert_eq!(to_canonical(&again), to_canonical(&v));
            }
        }
    }
    visit_all_types(&mut Decode(bytes));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(body in proptest::collection::vec(any::<u8>(), 0..300), le in any::<bool>()) {
        let mut payload = vec![0, le as u8, 0, 0];
        payload.extend_from_slice(&body);
        decode_as_every_type(&payload);
        decode_as_every_type(&body);
    }

    #[test]
    fn corrupted_valid_payloads_never_panic(seed in any::<u64>(), flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8)) {
        struct Corrupt<'a>(u64, &'a [(usize, u8)]);
        impl TypeVisitor for Corrupt<'_> {
            fn visit<T: RosMessage>(&mut self) {
                let mut bytes = arbitrary::<T>(self.0).to_cdr();
                for (at, value) in self.1 {
                    let i = at % bytes.len();
                    bytes[i] = *value;
                }
                decode_as_every_type(&bytes);
            }
        }
        visit_all_types(&mut Corrupt(seed, &flips));
    }
}

#[test]
fn the_arbitrary_generator_is_deterministic_and_varied() {
    let a: map_scorer_msgs::ScoredMap = arbitrary(5);
    let b: map_scorer_msgs::ScoredMap = arbitrary(5);
    assert_eq!(to_canonical(&a), to_canonical(&b));
    let lengths: std::collections::BTreeSet<usize> = (0..40)
        .map(|s| arbitrary::<map_scorer_msgs::ScoredMap>(s).landmarks.len())
        .collect();
    assert!(lengths.len() >= 3, "sequence lengths vary: {lengths:?}");
    let mut rng = Rng::new(1);
    assert_ne!(rng.next(), rng.next());
}

/// A scan's stamp and matches with each coordinate as its bits.
type ScanBits = (i64, String, Vec<(u64, [u64; 3])>);

/// The scan `convert::decode_scan` reads from `payload` (its frame too), or its error, as
/// bits (NaN payloads and -0.0 compare as themselves).
fn scan_bits(scan: Result<map_scorer::convert::ScanIn, CdrError>) -> Result<ScanBits, CdrError> {
    scan.map(|s| {
        let matches = s.scan.matches.iter().map(|m| {
            let [x, y, z] = m.observed;
            (m.landmark_id, [x.to_bits(), y.to_bits(), z.to_bits()])
        });
        (s.scan.stamp, s.frame_id, matches.collect())
    })
}

/// `direct(p) == via_serde(p)` (the same value or the same error) for valid payloads of
/// 3,000 random messages of type `T` in either byte order, and for each of them truncated,
/// with bytes overwritten, and with bytes appended; both outcomes many times over.
fn reads_alike<T: RosMessage, V: PartialEq + std::fmt::Debug>(
    direct: impl Fn(&[u8]) -> Result<V, CdrError>,
    via_serde: impl Fn(&[u8]) -> Result<V, CdrError>,
) {
    let mut rng = Rng::new(7);
    let (mut accepted, mut refused) = (0, 0);
    for seed in 0..3000 {
        let msg: T = arbitrary(seed);
        let order = if seed % 2 == 0 {
            Endianness::Little
        } else {
            Endianness::Big
        };
        let valid = cdr::to_vec_with(&msg, order).unwrap();
        let mut payloads = vec![valid.clone()];
        payloads.push(valid[..rng.below(valid.len() as u64 + 1) as usize].to_vec());
        let mut flipped = valid.clone();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(flipped.len() as u64) as usize;
            flipped[at] = rng.next() as u8;
        }
        payloads.push(flipped);
        let mut longer = valid.clone();
        longer.extend((0..rng.below(12)).map(|_| rng.next() as u8));
        payloads.push(longer);
        for p in &payloads {
            let want = via_serde(p);
            assert_eq!(direct(p), want, "seed {seed}: {p:02x?}");
            if want.is_ok() {
                accepted += 1;
            } else {
                refused += 1;
            }
        }
    }
    assert!(
        accepted > 3000 && refused > 3000,
        "{accepted} accepted, {refused} refused"
    );
}

/// The direct walk of MatchedLandmarks (the replay's hot path) against the generated type
/// through serde (see `reads_alike`).
#[test]
fn the_direct_matched_landmarks_walk_reads_what_the_generated_type_reads() {
    use map_scorer::convert::{decode_scan, scan};
    reads_alike::<map_scorer_msgs::MatchedLandmarks, _>(
        |p| scan_bits(decode_scan(p)),
        |p| scan_bits(map_scorer_msgs::MatchedLandmarks::from_cdr(p).map(|m| scan(&m))),
    );
}

/// A decoded pose with every float as its bits, but a NaN yaw as NaN: the yaw is computed
/// (atan2 of products), and the sign and payload of a NaN that arithmetic makes are not
/// specified (x86 keeps the first NaN operand's, and the optimiser may order operands
/// differently at each call site: the debug profile's inlining did). A pose with a NaN yaw
/// is dropped by the core (counted non_finite) before anything reads it.
type PoseBits = (i64, [u64; 3], Option<Vec<u64>>, String);

fn pose_bits(pose: Result<map_scorer::convert::PoseIn, CdrError>) -> Result<PoseBits, CdrError> {
    pose.map(|p| {
        let q = p.pose;
        let covariance = q
            .covariance
            .map(|c| c.iter().map(|v| v.to_bits()).collect());
        let yaw = if q.yaw.is_nan() { f64::NAN } else { q.yaw };
        let xyy = [q.x.to_bits(), q.y.to_bits(), yaw.to_bits()];
        (q.stamp, xyy, covariance, p.frame_id)
    })
}

/// The direct walk of PoseWithCovarianceStamped, as the MatchedLandmarks one above.
#[test]
fn the_direct_pose_walk_reads_what_the_generated_type_reads() {
    use map_scorer::convert::{decode_pose, pose_with_covariance};
    use map_scorer::params::PoseType;
    reads_alike::<geometry_msgs::PoseWithCovarianceStamped, _>(
        |p| pose_bits(decode_pose(PoseType::PoseWithCovarianceStamped, p)),
        |p| {
            let m = geometry_msgs::PoseWithCovarianceStamped::from_cdr(p);
            pose_bits(m.map(|m| pose_with_covariance(&m)))
        },
    );
}
