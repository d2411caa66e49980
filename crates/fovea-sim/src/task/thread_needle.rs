//! The thread-needle task (SPEC §2): placement of the needle, the slotted block and the
//! distractors; the five reward stages; the threading test.
//!
//! Frames: world frame for placement; the *block frame* has its origin on the table at the
//! block's centre, x across the wall (the direction the needle travels), z up.

use super::{Headlight, Layout, LightSetting, ObjectPose, Task, Variant};
use crate::geometry::{self, Mat3, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Half extents of the needle box (10 × 2 × 2 cm), metres.
pub const NEEDLE_HALF_SIZE_M: [f64; 3] = [0.05, 0.01, 0.01];
/// Needle placement range on the table, world x and y, metres.
pub const NEEDLE_X_RANGE_M: (f64, f64) = (0.15, 0.20);
/// See [`NEEDLE_X_RANGE_M`].
pub const NEEDLE_Y_RANGE_M: (f64, f64) = (-0.025, 0.10);
/// Block placement range, world x and y, metres.
pub const BLOCK_X_RANGE_M: (f64, f64) = (-0.025, 0.025);
/// See [`BLOCK_X_RANGE_M`].
pub const BLOCK_Y_RANGE_M: (f64, f64) = (-0.025, 0.10);

/// The slot through the block, in the block frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slot {
    /// Half width across the slot (block y), metres.
    pub half_width_m: f64,
    /// Lower and upper edge (block z), metres.
    pub z_range_m: (f64, f64),
}

/// The slot of `assets/tasks/thread_needle.xml`: 3 cm wide, z 0.035..0.065.
pub const SLOT: Slot = Slot { half_width_m: 0.015, z_range_m: (0.035, 0.065) };

/// Placement rule of one distractor object.
struct DistractorSpec {
    name: &'static str,
    /// Height of the object's centre when it rests on the table.
    rest_z_m: f64,
}

/// The "distractors" variant (SPEC §2): yellow box, magenta cylinder, cyan ellipsoid.
const DISTRACTORS: [DistractorSpec; 3] = [
    DistractorSpec { name: "distractor/box", rest_z_m: 0.015 },
    DistractorSpec { name: "distractor/cylinder", rest_z_m: 0.02 },
    DistractorSpec { name: "distractor/ellipsoid", rest_z_m: 0.015 },
];
const DISTRACTOR_X_RANGE_M: (f64, f64) = (0.15, 0.30);
const DISTRACTOR_Y_RANGE_M: (f64, f64) = (-0.075, 0.15);
/// Minimum centre distance of a distractor from the needle and from each other.
pub const DISTRACTOR_MIN_DIST_M: f64 = 0.10;

const ADVERSE: DistractorSpec = DistractorSpec { name: "distractor/adverse", rest_z_m: 0.012 };
const ADVERSE_X_RANGE_M: (f64, f64) = (0.15, 0.25);
const ADVERSE_Y_RANGE_M: (f64, f64) = (-0.075, 0.15);
/// Minimum centre distance of the adverse distractor from the needle.
pub const ADVERSE_MIN_DIST_M: f64 = 0.08;

/// Names of the scene's lights (assets/scene.xml) that the `lighting` variant changes.
const LIGHT_NAMES: [&str; 3] = ["key", "fill", "back"];

/// Random-number streams: one per concern, so that the needle and block of a seed are the same
/// in every variant, and the variants only add their own draws.
const STREAM_OBJECTS: u64 = 0;
const STREAM_DISTRACTORS: u64 = 1;
const STREAM_LIGHTS: u64 = 2;

fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    rng.gen_range(lo..hi)
}

fn dist_xy(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Samples a reset layout (SPEC §2). Deterministic: a pure function of `(variant, seed)`.
pub fn sample_layout(variant: Variant, seed: u64) -> Layout {
    let mut rng = rng_for(seed, STREAM_OBJECTS);
    let needle =
        [uniform(&mut rng, NEEDLE_X_RANGE_M), uniform(&mut rng, NEEDLE_Y_RANGE_M), NEEDLE_HALF_SIZE_M[2]];
    let block = [uniform(&mut rng, BLOCK_X_RANGE_M), uniform(&mut rng, BLOCK_Y_RANGE_M), 0.0];
    let identity = [1.0, 0.0, 0.0, 0.0];
    let mut objects = vec![
        ObjectPose { name: "needle".into(), pos: needle, quat: identity },
        ObjectPose { name: "block".into(), pos: block, quat: identity },
    ];
    let mut rng = rng_for(seed, STREAM_DISTRACTORS);
    match variant {
        Variant::Distractors => {
            // Rejection sampling; the whole set restarts if one object finds no place, so the
            // result never depends on an arbitrary retry budget being hit mid-way.
            'restart: loop {
                let mut placed: Vec<ObjectPose> = Vec::new();
                for spec in &DISTRACTORS {
                    let pose = (0..1000).find_map(|_| {
                        let p = [
                            uniform(&mut rng, DISTRACTOR_X_RANGE_M),
                            uniform(&mut rng, DISTRACTOR_Y_RANGE_M),
                            spec.rest_z_m,
                        ];
                        let yaw = uniform(&mut rng, (-std::f64::consts::PI, std::f64::consts::PI));
                        let free = dist_xy(p, needle) >= DISTRACTOR_MIN_DIST_M
                            && placed.iter().all(|o| dist_xy(p, o.pos) >= DISTRACTOR_MIN_DIST_M);
                        free.then(|| ObjectPose {
                            name: spec.name.into(),
                            pos: p,
                            quat: geometry::yaw_quat(yaw),
                        })
                    });
                    match pose {
                        Some(p) => placed.push(p),
                        None => continue 'restart,
                    }
                }
                objects.extend(placed);
                break;
            }
        }
        Variant::Adverse => loop {
            let p = [
                uniform(&mut rng, ADVERSE_X_RANGE_M),
                uniform(&mut rng, ADVERSE_Y_RANGE_M),
                ADVERSE.rest_z_m,
            ];
            let yaw = uniform(&mut rng, (-std::f64::consts::PI, std::f64::consts::PI));
            if dist_xy(p, needle) >= ADVERSE_MIN_DIST_M {
                objects.push(ObjectPose { name: ADVERSE.name.into(), pos: p, quat: geometry::yaw_quat(yaw) });
                break;
            }
        },
        Variant::InDistribution | Variant::Lighting => {}
    }
    let (lights, headlight) =
        if variant == Variant::Lighting { sample_lights(seed) } else { (Vec::new(), None) };
    Layout { task: Task::ThreadNeedle, variant, seed, objects, lights, headlight }
}

/// Random lights: each shines from a random azimuth, 25–80° above the horizon, with a random
/// intensity and a mild colour tint; the headlight gets a random intensity too, so that the
/// scene ranges from dim to bright.
fn sample_lights(seed: u64) -> (Vec<LightSetting>, Option<Headlight>) {
    let mut rng = rng_for(seed, STREAM_LIGHTS);
    let lights = LIGHT_NAMES
        .iter()
        .map(|name| {
            let azimuth = uniform(&mut rng, (-std::f64::consts::PI, std::f64::consts::PI));
            let elevation = uniform(&mut rng, (25f64.to_radians(), 80f64.to_radians()));
            let dir = [-elevation.cos() * azimuth.cos(), -elevation.cos() * azimuth.sin(), -elevation.sin()];
            let intensity = uniform(&mut rng, (0.05, 0.9)) as f32;
            let mut diffuse = [0.0f32; 3];
            for c in &mut diffuse {
                *c = intensity * uniform(&mut rng, (0.8, 1.2)) as f32;
            }
            LightSetting { name: (*name).into(), dir, diffuse }
        })
        .collect();
    let headlight = Headlight {
        ambient: uniform(&mut rng, (0.1, 0.5)) as f32,
        diffuse: uniform(&mut rng, (0.05, 0.5)) as f32,
    };
    (lights, Some(headlight))
}

/// Which contacts the needle has, read from MuJoCo's contact list.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NeedleContacts {
    /// The needle touches the table.
    pub table: bool,
    /// The needle touches any part of the slotted block.
    pub block: bool,
    /// The needle touches any part of the right gripper (fingers or gripper body).
    pub right_any: bool,
    /// The needle touches the right gripper's two fingers (index 0: left finger, 1: right).
    pub right_fingers: [bool; 2],
    /// The needle touches any part of the left gripper.
    pub left_any: bool,
    /// The needle touches the left gripper's two fingers.
    pub left_fingers: [bool; 2],
}

/// The reward stage, 0..=5 (SPEC §2; later stages override earlier ones):
/// 1 the needle touches the right gripper; 2 the right gripper holds it off the table;
/// 3 it touches the block, off the table; 4 it has been threaded (latched);
/// 5 after threading, the left gripper alone holds it, off the table and clear of the block.
pub fn reward_stage(c: &NeedleContacts, threaded: bool) -> u8 {
    let off_table = !c.table;
    let right_holds = c.right_fingers[0] && c.right_fingers[1];
    let left_holds = c.left_fingers[0] && c.left_fingers[1];
    let mut reward = 0;
    if c.right_any {
        reward = 1;
    }
    if right_holds && off_table {
        reward = 2;
    }
    if c.block && off_table {
        reward = 3;
    }
    if threaded {
        reward = 4;
        if left_holds && !c.right_any && off_table && !c.block {
            reward = 5;
        }
    }
    reward
}

/// Whether the needle's axis passes through the slot: the segment between its two end points
/// crosses the block's mid-plane (block x = 0) inside the slot's opening.
///
/// `needle_pos`/`needle_mat` and `block_pos`/`block_mat` are world poses of the two bodies.
pub fn needle_in_slot(needle_pos: Vec3, needle_mat: &Mat3, block_pos: Vec3, block_mat: &Mat3) -> bool {
    let half = geometry::mat_mul_vec(needle_mat, [NEEDLE_HALF_SIZE_M[0], 0.0, 0.0]);
    let a = geometry::world_to_local(block_pos, block_mat, geometry::add_scaled(needle_pos, 1.0, half));
    let b = geometry::world_to_local(block_pos, block_mat, geometry::add_scaled(needle_pos, -1.0, half));
    segment_crosses_slot(a, b, &SLOT)
}

/// The pure test behind [`needle_in_slot`], on end points given in the block frame.
pub fn segment_crosses_slot(a: Vec3, b: Vec3, slot: &Slot) -> bool {
    if (a[0] > 0.0) == (b[0] > 0.0) {
        return false;
    }
    let t = a[0] / (a[0] - b[0]);
    let y = a[1] + t * (b[1] - a[1]);
    let z = a[2] + t * (b[2] - a[2]);
    y.abs() < slot.half_width_m && z > slot.z_range_m.0 && z < slot.z_range_m.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_stages_on_hand_made_contact_sets() {
        let none = NeedleContacts::default();
        assert_eq!(reward_stage(&none, false), 0);
        let touch = NeedleContacts { right_any: true, right_fingers: [true, false], table: true, ..none };
        assert_eq!(reward_stage(&touch, false), 1);
        let lifted = NeedleContacts { right_any: true, right_fingers: [true, true], ..none };
        assert_eq!(reward_stage(&lifted, false), 2);
        // Held but still on the table is only a touch.
        assert_eq!(reward_stage(&NeedleContacts { table: true, ..lifted }, false), 1);
        assert_eq!(reward_stage(&NeedleContacts { block: true, ..lifted }, false), 3);
        assert_eq!(reward_stage(&lifted, true), 4);
        let handed = NeedleContacts { left_any: true, left_fingers: [true, true], ..none };
        assert_eq!(reward_stage(&handed, true), 5);
        // Without threading first, a left-hand hold is worth nothing.
        assert_eq!(reward_stage(&handed, false), 0);
        // Both hands on it: not yet handed over.
        assert_eq!(reward_stage(&NeedleContacts { right_any: true, ..handed }, true), 4);
        assert_eq!(reward_stage(&NeedleContacts { block: true, ..handed }, true), 4);
    }

    #[test]
    fn slot_crossing_by_hand() {
        let s = SLOT;
        // Straight through the middle of the opening.
        assert!(segment_crosses_slot([0.05, 0.0, 0.05], [-0.05, 0.0, 0.05], &s));
        // Same line, but entirely on one side.
        assert!(!segment_crosses_slot([0.15, 0.0, 0.05], [0.05, 0.0, 0.05], &s));
        // Crossing above the slot (z 0.07 > 0.065) or beside it (|y| 0.02 > 0.015).
        assert!(!segment_crosses_slot([0.05, 0.0, 0.07], [-0.05, 0.0, 0.07], &s));
        assert!(!segment_crosses_slot([0.05, 0.02, 0.05], [-0.05, 0.02, 0.05], &s));
        // Slanted: from (0.05, 0, 0.03) to (-0.05, 0, 0.07) crosses x = 0 at z = 0.05.
        assert!(segment_crosses_slot([0.05, 0.0, 0.03], [-0.05, 0.0, 0.07], &s));
    }

    #[test]
    fn layouts_respect_ranges_and_distances_over_many_seeds() {
        for seed in 0..500 {
            for variant in Variant::ALL {
                let l = sample_layout(variant, seed);
                let needle = l.object("needle").unwrap().pos;
                let block = l.object("block").unwrap().pos;
                assert!((NEEDLE_X_RANGE_M.0..NEEDLE_X_RANGE_M.1).contains(&needle[0]));
                assert!((NEEDLE_Y_RANGE_M.0..NEEDLE_Y_RANGE_M.1).contains(&needle[1]));
                assert!((BLOCK_X_RANGE_M.0..BLOCK_X_RANGE_M.1).contains(&block[0]));
                assert!((BLOCK_Y_RANGE_M.0..BLOCK_Y_RANGE_M.1).contains(&block[1]));
                let extra: Vec<_> = l.objects.iter().filter(|o| o.name.starts_with("distractor/")).collect();
                match variant {
                    Variant::Distractors => {
                        assert_eq!(extra.len(), 3);
                        for (i, o) in extra.iter().enumerate() {
                            assert!((DISTRACTOR_X_RANGE_M.0..DISTRACTOR_X_RANGE_M.1).contains(&o.pos[0]));
                            assert!((DISTRACTOR_Y_RANGE_M.0..DISTRACTOR_Y_RANGE_M.1).contains(&o.pos[1]));
                            assert!(dist_xy(o.pos, needle) >= DISTRACTOR_MIN_DIST_M);
                            for other in &extra[i + 1..] {
                                assert!(dist_xy(o.pos, other.pos) >= DISTRACTOR_MIN_DIST_M);
                            }
                        }
                    }
                    Variant::Adverse => {
                        assert_eq!(extra.len(), 1);
                        let o = extra[0];
                        assert!((ADVERSE_X_RANGE_M.0..ADVERSE_X_RANGE_M.1).contains(&o.pos[0]));
                        assert!((ADVERSE_Y_RANGE_M.0..ADVERSE_Y_RANGE_M.1).contains(&o.pos[1]));
                        assert!(dist_xy(o.pos, needle) >= ADVERSE_MIN_DIST_M);
                    }
                    _ => assert!(extra.is_empty()),
                }
                assert_eq!(l.lights.len(), if variant == Variant::Lighting { 3 } else { 0 });
            }
        }
    }

    #[test]
    fn layouts_are_deterministic_and_seed_dependent() {
        for variant in Variant::ALL {
            assert_eq!(sample_layout(variant, 11), sample_layout(variant, 11));
            assert_ne!(sample_layout(variant, 11), sample_layout(variant, 12));
        }
        // The needle and block of a seed do not depend on the variant.
        let a = sample_layout(Variant::InDistribution, 5);
        let b = sample_layout(Variant::Distractors, 5);
        assert_eq!(a.objects[..2], b.objects[..2]);
    }
}
