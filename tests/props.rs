//! Property tests (proptest): round trips and metamorphic relations over
//! random inputs, each checked against a relation that holds whatever the
//! implementation does inside: CDR messages decode to what was encoded and
//! every cut-short encoding is an error; a database file decodes to its key
//! and payload and any single corrupted byte is refused; welding is blind
//! to how often a position is repeated in the file.

use aerograsp::mesh::{canonicalize, RawMesh, Units};
use aerograsp::recording::msgs::{Header, JointState, RosMessage, Time};
use proptest::prelude::*;

use crate::util::{db_of, subdivided_cube};

fn finite() -> impl Strategy<Value = f64> {
    prop::num::f64::NORMAL | prop::num::f64::ZERO | prop::num::f64::SUBNORMAL
}

fn joint_state() -> impl Strategy<Value = JointState> {
    (
        any::<i32>(),
        0u32..1_000_000_000,
        "\\PC{0,12}",
        prop::collection::vec("\\PC{0,8}", 0..6),
        prop::collection::vec(finite(), 0..6),
        prop::collection::vec(finite(), 0..6),
        prop::collection::vec(finite(), 0..6),
    )
        .prop_map(
            |(sec, nanosec, frame_id, name, position, velocity, effort)| JointState {
                header: Header {
                    stamp: Time { sec, nanosec },
                    frame_id,
                },
                name,
                position,
                velocity,
                effort,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn cdr_joint_states_round_trip_and_every_cut_is_an_error(m in joint_state()) {
        let bytes = m.encode();
        prop_assert_eq!(JointState::decode(&bytes).unwrap(), m.clone());
        for cut in 0..bytes.len() {
            prop_assert!(JointState::decode(&bytes[..cut]).is_err(), "a {}-byte prefix of {} decoded", cut, bytes.len());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn a_database_decodes_to_what_was_encoded_and_any_corrupt_byte_is_refused(
        half in 0.02f64..0.08,
        n in 1usize..4,
        res_mm in 4.0f64..9.0,
        at in any::<prop::sample::Index>(),
        flip in 1u8..=255,
    ) {
        let m = subdivided_cube(half, n);
        let (key, payload) = db_of(&m, res_mm * 1e-3);
        let bytes = aerograsp::grasp_db::encode(&key, &payload);
        let (k2, p2) = aerograsp::grasp_db::decode(&bytes).unwrap();
        prop_assert_eq!(k2, key);
        prop_assert_eq!(p2, payload);
        let mut bad = bytes.clone();
        let i = at.index(bad.len());
        bad[i] ^= flip;
        prop_assert!(aerograsp::grasp_db::decode(&bad).is_err(), "byte {} of {} flipped and accepted", i, bytes.len());
    }
}

/// Raw positions: `n` distinct points on a 1 mm lattice (exactly
/// representable differences, no two equal) and faces over them.
fn soup() -> impl Strategy<Value = (Vec<[f64; 3]>, Vec<[usize; 3]>)> {
    prop::collection::btree_set((0i32..40, 0i32..40, 0i32..40), 3..30).prop_flat_map(|set| {
        let pts: Vec<[f64; 3]> = set
            .into_iter()
            .map(|(x, y, z)| [x as f64 * 1e-3, y as f64 * 1e-3, z as f64 * 1e-3])
            .collect();
        let n = pts.len();
        let faces = prop::collection::vec(
            (0..n, 0..n, 0..n).prop_filter("three corners", |(a, b, c)| a != b && b != c && a != c),
            1..40,
        )
        .prop_map(|v| v.into_iter().map(|(a, b, c)| [a, b, c]).collect::<Vec<_>>());
        (Just(pts), faces)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn welding_is_blind_to_repeated_positions(
        (pts, faces) in soup(),
        copies in prop::collection::vec(1usize..4, 30),
        pick in prop::collection::vec(any::<prop::sample::Index>(), 120),
    ) {
        let plain = RawMesh {
            positions: pts.clone(),
            faces: faces.iter().map(|f| f.map(|i| i as u64)).collect(),
        };
        // Every position written copies[i] times; each face corner refers to
        // one of its copies, chosen at random.
        let mut positions = Vec::new();
        let mut first = Vec::new();
        for (i, p) in pts.iter().enumerate() {
            first.push(positions.len());
            for _ in 0..copies[i % copies.len()] {
                positions.push(*p);
            }
        }
        let mut k = 0;
        let repeated = RawMesh {
            positions,
            faces: faces
                .iter()
                .map(|f| {
                    f.map(|i| {
                        let c = copies[i % copies.len()];
                        k += 1;
                        (first[i] + pick[k % pick.len()].index(c)) as u64
                    })
                })
                .collect(),
        };
        let a = canonicalize(plain, Units::Metres);
        let b = canonicalize(repeated, Units::Metres);
        match (a, b) {
            (Ok((ma, _)), Ok((mb, _))) => {
                prop_assert_eq!(&ma.faces, &mb.faces);
                prop_assert_eq!(&ma.vertices, &mb.vertices);
                // Welded: no two vertices at one position.
                let mut seen = std::collections::HashSet::new();
                for v in &ma.vertices {
                    prop_assert!(seen.insert([v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]));
                }
            }
            (Err(ea), Err(eb)) => prop_assert_eq!(ea.to_string(), eb.to_string()),
            (a, b) => prop_assert!(false, "one welded and one did not: {:?} / {:?}", a.is_ok(), b.is_ok()),
        }
    }
}
