//! The peg-insertion task of AV-ALOHA (docs/av-aloha.md §5.3, §6): the left gripper lifts the
//! socket, the right the peg, and the peg goes into the socket in the air until it reaches the
//! sensor "pin" at the socket's centre. Placement of the peg, the socket, the distractors and
//! the adverse object; the paper's light randomisation; the four reward stages.
//!
//! Frames: world frame for placement. Both bodies' origins are their centres: the peg's long
//! axis and the socket's bore run along body x.

pub mod expert;

use super::placement::{
    self, draw_xy, layout_with_variant, rng_for, upright, PlacementBox, VariantBoxes, STREAM_OBJECTS,
};
use super::plan::ExpertPlan;
use super::reward::{staged_reward, Fact, Fact::*, GeomRule, GeomRule::*, LEFT_GRIPPER, RIGHT_GRIPPER};
use super::{Contacts, Layout, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The prompt stored as each episode's task (G's PROMPTS).
pub const PROMPT: &str = "insert peg into socket";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 4;

/// Half extents of the peg (12 × 2 × 2 cm), metres.
pub const PEG_HALF_SIZE_M: [f64; 3] = [0.06, 0.01, 0.01];
/// Half length of the socket's bore along x, metres.
pub const SOCKET_HALF_LENGTH_M: f64 = 0.06;
/// Half outer width of the socket (its side plates' outer faces), metres.
pub const SOCKET_HALF_WIDTH_M: f64 = 0.022;
/// Half length of the pin along the bore (G's; the peg must enter 4 cm to touch it), metres.
pub const PIN_HALF_LENGTH_M: f64 = 0.02;

/// Peg placement range, world x and y, metres (z [`PEG_Z_M`], yaw 0).
pub const PEG_X_RANGE_M: (f64, f64) = (0.10, 0.20);
/// See [`PEG_X_RANGE_M`].
pub const PEG_Y_RANGE_M: (f64, f64) = (-0.10, 0.10);
/// Height of the peg's origin at reset: it rests on the table.
pub const PEG_Z_M: f64 = 0.01;
/// Socket placement range, world x and y, metres (z [`SOCKET_Z_M`], yaw 0).
pub const SOCKET_X_RANGE_M: (f64, f64) = (-0.20, -0.10);
/// See [`SOCKET_X_RANGE_M`].
pub const SOCKET_Y_RANGE_M: (f64, f64) = (-0.10, 0.10);
/// Height of the socket's origin at reset (the original's 0.021: its bottom plate 1 mm into
/// the table, which pushes it up as the episode starts).
pub const SOCKET_Z_M: f64 = 0.021;

/// Where the distractors and the adverse object go: 8 cm from the peg, the socket and each
/// other.
pub const DISTRACTOR_BOX: PlacementBox =
    PlacementBox { x_m: (-0.2, 0.2), y_m: (-0.1, 0.1), min_dist_m: 0.08 };

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "peg-insertion",
    mjcf_file: "tasks/peg_insertion.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // F's evaluation: 100 steps at 8.333 Hz.
    episode_duration_s: 12.0,
    state_bodies: &["peg", "hole"],
    optional_bodies: &placement::OPTIONAL_OBJECTS,
    sensor_pairs: &[("peg", "pin")],
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct PegInsertion;

impl TaskDef for PegInsertion {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`.
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let peg = draw_xy(&mut rng, PEG_X_RANGE_M, PEG_Y_RANGE_M, PEG_Z_M);
        let socket = draw_xy(&mut rng, SOCKET_X_RANGE_M, SOCKET_Y_RANGE_M, SOCKET_Z_M);
        let objects = vec![upright("peg", peg), upright("hole", socket)];
        // Distances in 3-D, the placements' z included, as the original compares them.
        let boxes = VariantBoxes::shared(DISTRACTOR_BOX);
        layout_with_variant(Task::PEG_INSERTION, variant, seed, objects, &[peg, socket], &boxes)
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8 {
        staged_reward(&STAGES, contacts, *latches)
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Geom groups of the reward (bits of [`Contacts`]), by the original's name rules.
const PEG: u32 = 0;
const SOCKET: u32 = 1;
const TABLE: u32 = 2;
/// See [`PEG`]: the socket's `hole-*` plates.
const GEOM_RULES: [GeomRule; 3] = [Named("peg", PEG), Named("table", TABLE), Prefixed("hole-", SOCKET)];

/// The reward, 0..=4, as the original computes it: 1 the left gripper touches the socket and
/// the right the peg; 2 … with both off the table; 3 the peg touches the socket, both off the
/// table; 4 the peg touches the pin.
const STAGES: [&[Fact]; 4] = [
    &[Touch(SOCKET, LEFT_GRIPPER), Touch(PEG, RIGHT_GRIPPER)],
    &[Touch(SOCKET, LEFT_GRIPPER), Touch(PEG, RIGHT_GRIPPER), Apart(PEG, TABLE), Apart(SOCKET, TABLE)],
    &[Touch(PEG, SOCKET), Apart(PEG, TABLE), Apart(SOCKET, TABLE)],
    &[Overlap(0)],
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;
    use crate::task::reward::{reward_of, GRIPPERS};

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let r = |touching: &[(&str, &str)], pin: &[usize]| reward_of(&PegInsertion, touching, pin, &mut 0);
        let held = [("peg", GRIPPERS.0), ("hole-1", GRIPPERS.1)];
        let (peg_table, socket_table, peg_socket) =
            (("peg", "table"), ("hole-2", "table"), ("peg", "hole-3"));
        assert_eq!(r(&[], &[]), 0);
        assert_eq!(r(&[held[0], held[1], peg_table], &[]), 1);
        assert_eq!(r(&held, &[]), 2);
        assert_eq!(r(&[held[0], held[1], socket_table], &[]), 1, "the socket on the table");
        assert_eq!(r(&[("hole-1", GRIPPERS.0), ("peg", GRIPPERS.1)], &[]), 0, "each hand its own object");
        assert_eq!(r(&[peg_socket], &[]), 3, "no grip needed, off the table");
        assert_eq!(r(&[peg_socket, socket_table], &[]), 0);
        assert_eq!(r(&[peg_table], &[0]), 4, "the pin alone decides");
    }

    #[test]
    fn layouts_respect_ranges_and_distances() {
        for seed in 0..300 {
            for variant in TaskVariant::ALL {
                let l = PegInsertion.sample_layout(variant, seed);
                let peg = l.object("peg").unwrap().pos;
                let socket = l.object("hole").unwrap().pos;
                assert!((0.10..0.20).contains(&peg[0]) && (-0.10..0.10).contains(&peg[1]) && peg[2] == 0.01);
                assert!((-0.20..-0.10).contains(&socket[0]) && (-0.10..0.10).contains(&socket[1]));
                assert_eq!(socket[2], 0.021);
                for o in &l.objects[2..] {
                    assert!(dist(o.pos, peg) > 0.08 && dist(o.pos, socket) > 0.08, "{variant} {seed}");
                }
            }
        }
        assert_eq!(
            PegInsertion.sample_layout(TaskVariant::Adverse, 5),
            PegInsertion.sample_layout(TaskVariant::Adverse, 5)
        );
    }
}
